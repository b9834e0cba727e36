"""Every Zenoh key of the protocol, built by ``arena_protocol::keys`` (never by hand)."""

from arena_agent._native import key_agent_token as agent_token
from arena_agent._native import key_cmd_vel as cmd_vel
from arena_agent._native import key_control as control
from arena_agent._native import key_obs as obs
from arena_agent._native import key_server_token as server_token
from arena_agent._native import key_status as status
from arena_agent._native import key_telemetry as telemetry
from arena_agent._native import key_truth as truth
from arena_agent._native import (
    robot_of,
    validate_prefix,
)

__all__ = [
    "agent_token",
    "cmd_vel",
    "control",
    "obs",
    "robot_of",
    "server_token",
    "status",
    "telemetry",
    "truth",
    "validate_prefix",
]
