"""Core parity: through the binding, the cases of the Rust unit tests of ``arena-core`` give the
same state vectors, rewards, Cr values, k_t, probabilities and draws (it is the same code; these
tests pin the wrappers: argument order, units, dtypes, defaults)."""

from __future__ import annotations

import math
from pathlib import Path

import arena_agent as aa
import numpy as np
import pytest
from harness import endpoint, free_port, replay, rust_agent

E = math.e


def crafted_scan() -> np.ndarray:
    """state.rs `crafted_scan`."""
    scan = np.full(360, 3.5, dtype=np.float32)
    scan[300] = 1.75  # right
    scan[0] = 0.7  # centre
    scan[60] = 0.35  # left
    scan[180] = 0.12  # behind: ignored
    return scan


def test_hand_computed_state() -> None:
    poses = np.array([[2.0, 0.5, -3.0 * math.pi / 2.0], [0.5, 0.5, 0.25 * math.pi]])
    s = aa.build_state(aa.StateConfig(), 0.125, crafted_scan(), poses, 1)
    assert s.dtype == np.float32 and s.shape == (11,)
    expected = [0.5, 0.5, 0.2, 0.1, 0.2, 0.2, 0.25, 0.8, 0.2, 0.5, 1.5 / 3.5]
    assert np.all(np.abs(s - np.float32(expected)) < 1e-6), s
    # Lists of triples work too, and give the same bits.
    assert np.array_equal(aa.build_state(aa.StateConfig(), 0.125, list(crafted_scan()),
                                         [tuple(p) for p in poses], 1), s)


def test_theta_pi_and_empty_scan() -> None:
    poses = [(1.0, 1.0, -math.pi), (2.0, 1.0, math.pi)]
    s = aa.build_state(aa.StateConfig(), 0.0, np.zeros(0, np.float32), poses, 0)
    assert s[6] == 1.0 and s[9] == 1.0
    assert list(s[1:4]) == [1.0, 1.0, 1.0]


def test_received_order_and_nearest_other() -> None:
    poses = [(2.0, 2.0, 0.0), (0.5, 0.5, 0.0), (1.0, 0.5, 0.0)]
    assert aa.nearest_other(poses, 1) == 2
    assert aa.nearest_other(poses, 0) == 2
    assert aa.nearest_other(poses[:1], 0) is None
    s = aa.build_state(aa.StateConfig(order="received"), 0.25, np.zeros(0, np.float32), poses, 2)
    assert s[4] == np.float32(0.8) and s[7] == np.float32(0.2)
    with pytest.raises(ValueError, match="at least two poses"):
        aa.build_state(aa.StateConfig(), 0.0, [], [(0.0, 0.0, 0.0)], 0)
    with pytest.raises(ValueError, match="out of range"):
        aa.build_state(aa.StateConfig(), 0.0, [], [(0.0, 0.0, 0.0)] * 2, 2)
    with pytest.raises(ValueError, match="unknown pose order"):
        aa.StateConfig(order="selffirst")


def test_zones() -> None:
    scan = np.full(360, 3.5, dtype=np.float32)
    scan[180], scan[71], scan[289] = 0.12, 0.13, 0.14  # outside the frontal zone
    scan[290], scan[336], scan[337], scan[23], scan[24], scan[70] = 1.0, 0.9, 0.8, 0.7, 0.6, 0.65
    f = lambda v: float(np.float32(v))  # noqa: E731
    assert aa.zone_minima(scan) == (f(0.9), f(0.7), f(0.6))
    assert aa.frontal_min_m(scan) == f(0.6)
    assert aa.frontal_min_m(np.zeros(0, np.float32)) == math.inf


def test_reward_thresholds() -> None:
    c = aa.RewardConfig()
    for d, r in [(0.0, -1.0), (0.12, -1.0), (0.224_999, -1.0), (0.225, -0.2), (0.3, -0.2),
                 (0.449_999, -0.2), (0.45, 1.0), (3.5, 1.0), (math.inf, 1.0), (math.nan, 1.0)]:
        assert c.reward(d) == r, d
    scan = np.full(360, 3.5, dtype=np.float32)
    assert c.reward_for_scan(scan) == 1.0
    scan[180] = 0.12
    assert c.reward_for_scan(scan) == 1.0
    scan[300] = 0.4
    assert c.reward_for_scan(scan) == -0.2
    scan[70] = 0.2
    assert c.reward_for_scan(scan) == -1.0


def cr(metric: str, d: tuple[float, float]) -> float:
    return aa.AnticipationConfig(metric=metric).cr((1.0, 1.0), (1.0 + d[0], 1.0 + d[1]))


def test_cr_thresholds_per_metric() -> None:
    m = "euclidean"
    assert [cr(m, d) for d in [(0, 0), (0.2249, 0), (0.2251, 0), (0, 0.4499), (0, 0.4501),
                               (0.3, 0.3)]] == [-0.2, -0.2, 0.0, 0.0, 0.2, 0.0]
    m = "manhattan"
    assert [cr(m, d) for d in [(0.1, 0.12), (0.1, 0.13), (0.2, -0.24), (-0.2, 0.26),
                               (0.3, 0.3)]] == [-0.2, 0.0, 0.0, 0.2, 0.2]
    c = aa.AnticipationConfig(metric=m)
    assert c.cr((0, 0), (0.225, 0)) == 0.0 and c.cr((0, 0), (0.0, -0.45)) == 0.2
    assert c.cr((0, 0), (0.125, 0.0625)) == -0.2 and c.cr((0, 0), (0.25, 0.125)) == 0.0
    m = "squared_euclidean"
    assert [cr(m, d) for d in [(0.3, 0), (0.474, 0), (0.475, 0), (0, 0.670), (0, 0.671),
                               (0.5, 0.5)]] == [-0.2, -0.2, 0.0, 0.0, 0.2, 0.2]
    assert aa.AnticipationConfig(metric=m).cr((0, 0), (0.0, 0.5)) == 0.0
    k = aa.AnticipationConfig(k=0.5)
    assert k.cr_from_prediction(np.float32([1.0, 1.0, 1.1, 1.0])) == -0.2
    assert k.cr_from_prediction([1.0, 1.0, 2.0, 2.0]) == 0.2
    assert k.weighted(-0.2) == -0.1
    assert k.cr((math.nan, 0.0), (0.0, 0.0)) == 0.2
    assert aa.metric_distance("manhattan", (0, 0), (0.1, -0.2)) == abs(0 - 0.1) + abs(0 + 0.2)
    assert aa.metric_distance("squared_euclidean", (0, 0), (0.5, 0.5)) == 0.5
    with pytest.raises(ValueError, match="unknown metric"):
        aa.AnticipationConfig(metric="Euclidean")


def test_kt_schedule() -> None:
    for step, period, want in [(0, 10_000, 1.0), (9_999, 10_000, 1.0), (10_000, 10_000, 2.0),
                               (25_000, 10_000, 3.0), (99_999, 10_000, 10.0), (123_456, 0, 1.0)]:
        assert aa.k_t(step, period) == want
    assert aa.BoltzmannPolicy().k_t(20_000) == 3.0


def test_action_set_and_turn_rate() -> None:
    assert [aa.action_angular_radps(i) for i in range(4)] == [-0.15, 0.0, 0.15, None]
    assert aa.TURN_RADPS == 0.15
    assert [aa.action_angular_radps(i, 0.5) for i in range(4)] == [-0.5, 0.0, 0.5, None]


def test_avoid_turns_towards_the_open_side() -> None:
    """policy.rs `avoid_turns_towards_the_open_side`, and the same zones as the Rust agent."""
    from arena_agent.scripted import Avoid

    p = Avoid()
    assert p.turn_radps_for((0.3, 1.0, 2.0)) == 0.15
    assert p.turn_radps_for((2.0, 1.0, 0.3)) == -0.15
    assert p.turn_radps_for((2.0, 3.0, 1.6)) == 0.0
    # crafted_scan: right 1.75, centre 0.7, left 0.35 -> more room on the right: turn right.
    assert Avoid(turn_radps=0.5).turn_radps_for(aa.zone_minima(crafted_scan())) == -0.5


def close(a, b) -> None:
    assert len(a) == len(b) and all(abs(x - y) < 1e-12 for x, y in zip(a, b, strict=True)), (a, b)


def test_boltzmann_probabilities() -> None:
    z = 1 + E + E * E
    close(aa.boltzmann_probabilities(np.float32([0, 1, 2]), 1.0), [1 / z, E / z, E * E / z])
    z3 = 1 + E**3 + E**6
    close(aa.boltzmann_probabilities([0.0, 1.0, 2.0], 3.0), [1 / z3, E**3 / z3, E**6 / z3])
    assert abs(aa.boltzmann_probabilities([0.0, 1.0, 2.0], 1.0)[2] - 0.6652) < 1e-4
    close(aa.boltzmann_probabilities([5.0, 5.0], 7.0), [0.5, 0.5])
    p = aa.boltzmann_probabilities([1000.0, 999.0, -1000.0], 10.0)
    assert all(math.isfinite(x) for x in p) and abs(sum(p) - 1) < 1e-12 and p[0] > 0.99
    close(aa.boltzmann_probabilities([math.nan, 0.0], 1.0), [0.0, 1.0])
    close(aa.boltzmann_probabilities([math.inf, 0.0, math.inf], 1.0), [0.5, 0.0, 0.5])
    close(aa.boltzmann_probabilities([math.nan, -math.inf], 1.0), [0.5, 0.5])
    assert aa.boltzmann_probabilities([], 1.0) == []


def test_sampling_is_seeded_and_respects_zeros() -> None:
    probs = [0.2, 0.0, 0.8]

    def draw(seed: int) -> list[int]:
        rng = aa.Rng(seed)
        return [aa.sample_action(probs, rng) for _ in range(1000)]

    assert draw(1) == draw(1) and draw(1) != draw(2)
    assert 1 not in draw(3)
    rng = aa.Rng(0)
    assert aa.sample_action([0.0, 0.0, 1.0, 0.0], rng) == 2
    assert aa.sample_action([0.0, 0.0], rng) == 0
    a, b = aa.Rng(9), aa.Rng(9)
    c1 = aa.BoltzmannPolicy().choose([0.1, 0.5, -0.2], 10_000, a)
    c2 = aa.BoltzmannPolicy().choose([0.1, 0.5, -0.2], 10_000, b)
    assert (c1.action, c1.probabilities, c1.k_t) == (c2.action, c2.probabilities, 2.0)
    assert aa.action_angular_radps(0) == -0.15 and aa.action_angular_radps(2) == 0.15
    assert aa.action_angular_radps(3) is None and aa.N_ACTIONS == 3


def test_derive_seed_is_the_core_function() -> None:
    """The values pinned in `core/src/seed.rs` (`golden_values`), through the binding."""
    assert aa.derive_seed(0, "agent", 0) == 0xC833_12CB_7BD8_1B65
    assert aa.derive_seed(0, "agent", 1) == 0x1B25_59AB_C702_CD15
    assert aa.derive_seed(42, "policy", 0) == 0xFCD3_D134_45AF_C5FD
    assert aa.derive_seed(2**64 - 1, "lstm_batches", 0) == 0x0DB3_DE97_D188_8B77
    assert aa.derive_seed(5, "episode", 1) == 0x22E2_7A18_983E_3124
    assert aa.SEED_PURPOSES == [
        "world", "agent", "lstm", "dqn_weights", "policy", "lstm_weights", "lstm_batches",
        "episode",
    ]
    seeds = {aa.derive_seed(7, p, i) for p in aa.SEED_PURPOSES for i in range(16)}
    assert len(seeds) == 8 * 16
    with pytest.raises(ValueError, match="unknown seed purpose"):
        aa.derive_seed(0, "weights", 0)
    with pytest.raises(OverflowError):
        aa.derive_seed(-1, "agent", 0)
    with pytest.raises(OverflowError):
        aa.derive_seed(0, "agent", 2**64)


def test_sampling_frequencies() -> None:
    probs = aa.boltzmann_probabilities([0.0, 1.0, 2.0], 1.0)
    rng = aa.Rng(42)
    n = 50_000
    counts = np.bincount([aa.sample_action(probs, rng) for _ in range(n)], minlength=3)
    for c, p in zip(counts, probs, strict=True):
        assert abs(c / n - p) < 5 * math.sqrt(p * (1 - p) / n)


def test_replay_buffer() -> None:
    b = aa.ReplayBuffer(3)
    s = lambda v: np.full(11, v, np.float32)  # noqa: E731
    for i in range(5):
        b.push(s(i), i % 3, 1.0, 0.2, s(-i))
    assert len(b) == 3 and b.capacity == 3
    states, actions, rewards, crs, nexts = b.sample(64, aa.Rng(5))
    assert set(states[:, 0]) <= {2.0, 3.0, 4.0}
    assert states.shape == (64, 11) and nexts.shape == (64, 11) and actions.dtype == np.int64
    assert rewards.dtype == np.float32 and np.all(crs == np.float32(0.2))
    assert np.array_equal(nexts[:, 0], -states[:, 0])
    again = b.sample(64, aa.Rng(5))
    assert all(np.array_equal(x, y) for x, y in zip(again, (states, actions, rewards, crs, nexts),
                                                    strict=True))
    b.clear()
    assert len(b) == 0 and len(b.sample(4, aa.Rng(0))[0]) == 0
    with pytest.raises(ValueError):
        aa.ReplayBuffer(0)
    with pytest.raises(ValueError):
        b.push(s(0), 3, 0.0, 0.0, s(0))


def test_history_rows_windows_and_files(tmp_path: Path) -> None:
    me, other = (0.5, 0.5, 0.25 * math.pi), (2.0, 2.0, -0.75 * math.pi + 2 * math.pi)
    row = aa.HistoryRow(0, 0.25, 0.0, me, other)
    assert row.features.dtype == np.float32
    assert row.features[7] == np.float32(-0.75 * math.pi)  # headings wrapped
    assert list(row.target()) == list(np.float32([0.5, 0.5, 2.0, 2.0]))
    h = aa.RollingHistory(3)
    assert h.window() is None
    for t in range(4):
        h.push(aa.HistoryRow.from_features(t, np.full(8, t, np.float32)))
    assert h.is_full() and list(h.window()[:, 0]) == [1.0, 2.0, 3.0]
    h.push(aa.HistoryRow.from_features(5, np.zeros(8, np.float32)))  # a gap
    assert len(h) == 1
    path = tmp_path / "h.csv"
    w = aa.HistoryWriter(path)
    ticks = [0, 1, 2, 3, 5, 6, 7]
    for t in ticks:
        w.write_row(aa.HistoryRow(t, 0.1 * t, 0.15, (0.1 * t, 1.0, 0.0), other))
    with pytest.raises(ValueError, match="must increase"):
        w.write_row(aa.HistoryRow(7, 0.0, 0.0, me, other))
    assert w.finish() == len(ticks)
    assert path.read_text().splitlines()[0] == aa.HISTORY_HEADER
    got_ticks, features, torn = aa.read_history(path)
    assert list(got_ticks) == ticks and features.shape == (7, 8) and torn == 0
    inputs, targets, _ = aa.load_windows([path, path], 2)
    # Windows of 2 + target never across the gap 3 → 5: starts 0, 1 and 4 (ticks 5, 6 → 7).
    assert inputs.shape == (6, 2, 8) and targets.shape == (6, 4)
    assert targets[2][0] == np.float32(0.1 * 7)
    with pytest.raises(OSError):
        aa.read_history(tmp_path / "missing.csv")


def test_anticipation_variants_config() -> None:
    c = aa.AnticipationConfig()
    assert (c.source, c.credit) == ("lstm", "previous_action")
    c = aa.AnticipationConfig(source="hindsight", credit="chosen_action", metric="manhattan")
    assert (c.source, c.credit, c.metric) == ("hindsight", "chosen_action", "manhattan")
    assert '"source":"hindsight"' in c.to_json() and '"credit":"chosen_action"' in c.to_json()
    with pytest.raises(ValueError, match="hindsight"):
        aa.AnticipationConfig(source="oracle")
    with pytest.raises(ValueError, match="chosen_action"):
        aa.AnticipationConfig(credit="chosen")
    with pytest.raises(ValueError, match="must not exceed"):
        aa.AnticipationConfig(danger_threshold=0.5)
    with pytest.raises(ValueError, match="danger_cr must be finite"):
        aa.AnticipationConfig(danger_cr=math.nan)
    assert (aa.CR_SOURCES, aa.CR_CREDITS, aa.LSTM_INPUTS) == (
        ["lstm", "hindsight", "present", "constant_velocity"], ["previous_action", "chosen_action"],
        ["observed", "action"])
    # The hindsight Cr of a row: from its (self x, y, other x, y) as float32.
    row = aa.HistoryRow(3, 0.25, 0.0, (1.0, 1.0, 0.0), (1.1, 1.0, 0.0))
    assert aa.AnticipationConfig().cr_from_row(row) == -0.2
    far = aa.HistoryRow(3, 0.25, 0.0, (1.0, 1.0, 0.0), (2.0, 2.0, 0.0))
    assert aa.AnticipationConfig().cr_from_row(far) == 0.2


def drive_ledger(source: str, credit: str, before, after) -> list[tuple[int, int, float]]:
    """As the Rust ledger test: at tick t the transition formed is t - 1 (none at 0), the Cr
    before the action before[t], after it after[t]; (tick, transition, Cr) of each stored."""
    ledger = aa.CrLedger(source, credit)
    out = []
    for t in range(5):
        formed = t - 1 if t > 0 else None
        cr_now = before[t] if ledger.cr_before_action() else None
        settled = ledger.settle(cr_now, formed)
        if settled is not None:
            out.append((t, settled[0], settled[1]))
        ledger.after_action(after[t])
    return out


def test_cr_ledger_credits_each_combination() -> None:
    before = [0.1, 0.2, 0.3, 0.4, 0.5]
    after = [-1.0, None, -3.0, -4.0, -5.0]
    partial = [0.1, 0.2, None, 0.4, 0.5]
    assert drive_ledger("lstm", "previous_action", partial, after) == [
        (1, 0, 0.2), (2, 1, 0.0), (3, 2, 0.4), (4, 3, 0.5)]
    assert drive_ledger("hindsight", "previous_action", before, after) == [
        (2, 0, 0.3), (3, 1, 0.4), (4, 2, 0.5)]
    assert drive_ledger("lstm", "chosen_action", before, after) == [
        (1, 0, -1.0), (2, 1, 0.0), (3, 2, -3.0), (4, 3, -4.0)]
    assert drive_ledger("hindsight", "chosen_action", before, after) == [
        (1, 0, 0.2), (2, 1, 0.3), (3, 2, 0.4), (4, 3, 0.5)]
    ledger = aa.CrLedger("hindsight", "previous_action")
    assert ledger.settle(0.2, ("s", 0)) is None and ledger.holds()
    assert (ledger.source, ledger.credit) == ("hindsight", "previous_action")
    assert aa.CrLedger("lstm", "chosen_action").cr_after_action()
    with pytest.raises(ValueError):
        aa.CrLedger("lstm", "next_action")


def test_action_conditioning(tmp_path: Path) -> None:
    # Distinct (v, omega) per tick: v = 0.01 t, omega = -0.001 t (a gap after tick 24).
    ticks = [*range(25), *range(30, 52)]
    path = tmp_path / "history.csv"
    w = aa.HistoryWriter(path)
    for t in ticks:
        w.write_row(aa.HistoryRow(t, 0.01 * t, -0.001 * t, (0.5 + 0.01 * t, 0.7, 0.1),
                                  (2.0, 1.0, -0.2)))
    w.finish()
    observed, t_obs, _ = aa.load_windows([path], 20)
    action, t_act, _ = aa.load_windows([path], 20, "action")
    assert observed.shape == action.shape == (5 + 2, 20, 8)
    assert np.array_equal(t_obs, t_act)
    assert np.array_equal(observed[:, :, 2:], action[:, :, 2:])
    # Row j of a window takes row j + 1's (v, omega); the last row the target row's.
    assert np.array_equal(action[:, :-1, :2], observed[:, 1:, :2])
    assert action[0, -1, 0] == np.float32(0.01 * 20) and action[-1, -1, 1] == np.float32(-0.001 * 51)
    with pytest.raises(ValueError, match="observed"):
        aa.load_windows([path], 20, "commanded")
    window = observed[0]
    online = aa.condition_on_action(window, 0.25, -0.15)
    assert online.dtype == np.float32 and online.shape == (20, 8)
    assert np.array_equal(online[:-1, :2], window[1:, :2])
    assert np.array_equal(online[:, 2:], window[:, 2:])
    assert tuple(online[-1, :2]) == (np.float32(0.25), np.float32(-0.15))
    assert np.array_equal(window, observed[0]), "the input is not modified"
    # With the target row's velocity, online conditioning is the training conditioning.
    _, features, _ = aa.read_history(path)
    v, om = features[20, 0], features[20, 1]
    assert np.array_equal(aa.condition_on_action(window, float(v), float(om)), action[0])


def test_identification_example() -> None:
    """lib.rs's example: bootstrap from the scan, then tracking by odometry."""
    me = aa.SelfIdentifier()
    mine, other = (0.6, 0.8, 0.3), (1.9, 1.7, -2.0)
    scan = aa.expected_scan(mine, [other], 360)
    assert scan.dtype == np.float32 and scan.shape == (360,)
    ident = me.identify((0.0, 0.0, 0.0), scan, [other, mine])  # anonymous and shuffled
    assert (ident.self_index, ident.method) == (1, "bootstrap")
    assert ident.self_pose == mine
    # 0.1 m forward in the odom frame = 0.1 m along the heading in the arena.
    moved = (0.6 + 0.1 * math.cos(0.3), 0.8 + 0.1 * math.sin(0.3), 0.3)
    assert me.predict((0.1, 0.0, 0.0)) == pytest.approx(moved)
    nxt = me.identify((0.1, 0.0, 0.0), aa.expected_scan(moved, [other]), [moved, other])
    assert (nxt.self_index, nxt.method) == (0, "tracking")
    assert me.stats() == {"calls": 2, "bootstraps": 1, "checked": 0, "correct": 0}
    with pytest.raises(ValueError, match="empty"):
        me.identify((0.0, 0.0, 0.0), scan, [])


def test_same_draws_as_the_rust_agent(live_run, procs, tmp_path: Path) -> None:
    """The Rust `RandomTurns` draws `random_range(0..3)` from
    `ChaCha8Rng::seed_from_u64(derive_seed(seed, Policy, 0))`: the binding's `derive_seed` and
    `Rng` give the same actions, seen in the commands a real `arena-agent` sends."""
    ep = endpoint(free_port())
    agent = rust_agent(1, ep, tmp_path / "agent.log", "--policy", "random", "--seed", "11")
    procs.append(agent)
    replies = replay(agent, ep, 1, live_run.observations[:60])
    rng = aa.Rng(aa.derive_seed(11, "policy", 0))
    expected = [aa.ACTIONS_RADPS[rng.random_range(3)] for _ in replies]
    assert [r.cmd["twist"]["angular"]["z"] for r in replies] == expected


def test_model_free_cr_sources_match_the_rust_core() -> None:
    """present and constant_velocity through the native module, on the scenario of
    core/src/anticipation.rs's model_free_sources test: 0.5 m apart now, closing 0.2 m per tick
    on each side (0.1 m apart next tick)."""
    before = aa.HistoryRow(4, 0.0, 0.0, (0.8, 1.0, 0.0), (1.7, 1.0, 0.0))
    now = aa.HistoryRow(5, 0.0, 0.0, (1.0, 1.0, 0.0), (1.5, 1.0, 0.0))
    present = aa.AnticipationConfig(source="present")
    assert present.cr_model_free(now, before) == 0.2
    cv = aa.AnticipationConfig(source="constant_velocity")
    assert cv.cr_model_free(now, before) == -0.2
    assert cv.cr_model_free(now) is None
    gap = aa.HistoryRow(3, 0.0, 0.0, (0.8, 1.0, 0.0), (1.7, 1.0, 0.0))
    assert cv.cr_model_free(now, gap) is None
    assert aa.AnticipationConfig(source="lstm").cr_model_free(now, before) is None
    with pytest.raises(ValueError, match="previous_action"):
        aa.AnticipationConfig(source="present", credit="chosen_action")
