"""Every Zenoh key of the protocol, built by ``arena_protocol::keys`` (never by hand)."""

from arena_agent._native import (
    key_agent_token as agent_token,
    key_cmd_vel as cmd_vel,
    key_control as control,
    key_obs as obs,
    key_server_token as server_token,
    key_status as status,
    key_telemetry as telemetry,
    key_truth as truth,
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
