"""World.tick's bookkeeping in C (gambol/sim/_simtick.c) against its Python reference, bit for bit; and the
memos of a streaming layer (gambol/sim/layers.py) staying right across releases, lapses and takeovers."""

from __future__ import annotations

import math
import os
import re
import shutil

import numpy as np
import pytest

from gambol.sim import simtick
from gambol.sim.commands import BoundsError
from gambol.sim.world import World

needs_c = pytest.mark.skipif(not simtick.available(), reason=f"C kernel not in use: {simtick.why_not()}")


def test_the_extension_is_built_where_a_compiler_is() -> None:
    if os.environ.get(simtick.DISABLE_ENV, "") not in ("", "0"):
        pytest.skip(f"{simtick.DISABLE_ENV} is set")
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler here: the Python path is expected")
    assert simtick.available(), f"a C compiler is here but the C tick kernel is not usable: {simtick.why_not()}"
    assert World("flat").tick_path == "c"


def _worlds(monkeypatch: pytest.MonkeyPatch, **kw) -> tuple[World, World]:
    c = World("flat", **kw)
    monkeypatch.setenv(simtick.DISABLE_ENV, "1")
    py = World("flat", **kw)
    monkeypatch.delenv(simtick.DISABLE_ENV)
    assert c.tick_path == "c" and c._kernel is not None
    assert py.tick_path == "python" and py._kernel is None and py._within is None
    return c, py


def _fingerprint(w: World) -> bytes:
    d = w.data
    return b"".join((d.qpos.tobytes(), d.qvel.tobytes(), d.xpos.tobytes(), d.qfrc_applied.tobytes(),
                     d.ctrl.tobytes(), w.model.actuator_gainprm.tobytes(), w.model.actuator_biasprm.tobytes(),
                     w._armed_mask.tobytes()))


@needs_c
def test_c_and_python_paths_give_the_same_trajectory_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Streaming targets that drive joints past their limits (springs arm and disarm), a push, a lapse, a release
    and a reset: every tick both Worlds hold the same bytes (state, spring torques, gains, armed set)."""
    c, py = _worlds(monkeypatch)
    names = c.joint_names
    lo, hi = c.joints.lo, c.joints.hi
    rng = np.random.default_rng(3)
    armed_ticks, armed_sets = 0, set()
    for t in range(400):
        # every 40 ticks a new goal: inside the range, or past one limit (the limit springs must catch it)
        if t % 40 == 0:
            goal = np.where(rng.random(len(names)) < 0.3, np.where(rng.random(len(names)) < 0.5, lo, hi) +
                            np.sign(rng.random(len(names)) - 0.5) * 0.3, 0.5 * (lo + hi))
            goal = np.clip(goal, -6.0, 6.0)
        wiggle = 0.02 * math.sin(0.1 * t)
        for w in (c, py):
            if t < 300 and t % 50 != 49:            # a gap of one tick: nothing changes, expiry 0.05 s holds
                w.set_targets("reactive", names, goal + wiggle, expiry=0.05, blend=0.05 if t % 40 == 0 else 0.0)
            if t == 120:
                w.push("Torso", [150.0, 80.0, 0.0], 0.2)
            if t == 200:
                w.release("reactive", names[:7], blend=0.1)
            if t == 330:
                w.reset()
            w.tick()
        assert _fingerprint(c) == _fingerprint(py), f"tick {t}: the C and Python paths differ"
        assert c._max_excess == py._max_excess
        if c._armed:
            armed_ticks += 1
            armed_sets.add(c._armed_mask.tobytes())
        assert c.drain_events() == py.drain_events()
    # the test drove the springs: they armed on many ticks, with several different sets of joints
    assert armed_ticks > 50 and len(armed_sets) > 3
    assert c._max_excess > 0.0


@needs_c
def test_arm_mask_matches_the_python_reference_on_random_states(monkeypatch: pytest.MonkeyPatch) -> None:
    c, py = _worlds(monkeypatch)
    rng = np.random.default_rng(7)
    jt = c.joints
    changed = 0
    for _ in range(300):
        q = rng.uniform(jt.lo - 0.3, jt.hi + 0.3)
        dq = rng.normal(0.0, 3.0, len(q)) * (rng.random(len(q)) < 0.5)
        for w in (c, py):
            w.data.qpos[jt.qadr] = q
            w.data.qvel[jt.dadr] = dq
            w._arm_limit_springs()
        assert c._armed_mask.tobytes() == py._armed_mask.tobytes()
        assert [e[:5] for e in c._armed] == [e[:5] for e in py._armed]
        changed += int(c._armed_mask.any())
    assert changed > 200


@needs_c
def test_stability_check_answers_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    for bad in ("nan", "inf", "fast", "fine"):
        c, py = _worlds(monkeypatch, max_speed=50.0)
        for w in (c, py):
            w.tick()
            if bad == "nan":
                w.data.qvel[3] = np.nan
            elif bad == "inf":
                w.data.qvel[0] = np.inf
            elif bad == "fast":
                w.data.qvel[7] = 60.0
            assert w._kernel is None or w._kernel.stable(w._bad_count, w._max_speed2) == \
                {"nan": -2, "inf": -2, "fast": -3, "fine": -1}[bad]
        assert c._check_stability() == py._check_stability() == (bad == "fine")
        assert c.drain_events() == py.drain_events()
        assert c.halt_reason == py.halt_reason


@needs_c
def test_within_agrees_with_numpy() -> None:
    rng = np.random.default_rng(1)
    lo, hi = -2 * math.pi, 2 * math.pi
    for _ in range(500):
        a = rng.uniform(-7, 7, rng.integers(0, 40))
        if len(a) and rng.random() < 0.3:
            a[rng.integers(len(a))] = rng.choice([np.nan, np.inf, -np.inf, lo, hi, np.nextafter(hi, 10)])
        assert simtick.within(a, lo, hi) == bool(np.all((a >= lo) & (a <= hi)))
    assert simtick.within(np.arange(10.0)[::2], 0.0, 100.0) is False     # not contiguous: the caller's numpy path


@pytest.mark.parametrize("path", ["c", "python"])
def test_bad_targets_give_the_same_errors_on_both_paths(monkeypatch: pytest.MonkeyPatch, path: str) -> None:
    if path == "python":
        monkeypatch.setenv(simtick.DISABLE_ENV, "1")
    elif not simtick.available():
        pytest.skip(simtick.why_not())
    w = World("flat")
    names = w.joint_names
    q = np.zeros(len(names))
    for value, text in ((7.0, "is outside [-6.28319, 6.28319] rad"), (np.nan, "is not finite"),
                        (-np.inf, "is not finite")):
        q[4] = value
        with pytest.raises(BoundsError, match=rf"targets\.q\[{names[4]}\] = .* {re.escape(text)}"):
            w.set_targets("reactive", names, q)
    strided = np.zeros(2 * len(names))[::2]
    strided[2] = 6.5
    with pytest.raises(BoundsError, match=rf"targets\.q\[{names[2]}\]"):
        w.set_targets("reactive", names, strided)
    strided[2] = 0.1
    w.set_targets("reactive", names, strided)
    w.tick()
    assert w.layer_stack.applied.q[2] == 0.1


# ---- the streaming memos of LayerStack ------------------------------------------------------------------
def _stream(w: World, layer: str, joints: list[str], q: float, expiry: float = 0.5) -> None:
    w.set_targets(layer, joints, np.full(len(joints), q), expiry=expiry)


def test_a_stream_that_was_released_goes_live_again() -> None:
    w = World("flat")
    names = w.joint_names
    ri = w.layers.index("reactive")
    for k in range(5):
        _stream(w, "reactive", names, 0.01 * k)
        w.tick()
    w.release("reactive")
    w.tick()
    assert (w.layer_stack.owner != ri).all()
    for k in range(3):
        _stream(w, "reactive", names, 0.1 + 0.01 * k)
        w.tick()
    assert (w.layer_stack.owner == ri).all()
    assert np.all(w.layer_stack.applied.q == 0.1 + 0.01 * 2)


def test_a_stream_that_lapsed_goes_live_again() -> None:
    w = World("flat")
    names = w.joint_names
    ri = w.layers.index("reactive")
    for k in range(5):
        _stream(w, "reactive", names, 0.01 * k, expiry=0.03)
        w.tick()
    for _ in range(6):
        w.tick()
    assert (w.layer_stack.owner != ri).all()           # lapsed
    for k in range(3):
        _stream(w, "reactive", names, 0.2 + 0.01 * k, expiry=0.03)
        w.tick()
    assert (w.layer_stack.owner == ri).all()
    assert np.all(w.layer_stack.applied.q == 0.2 + 0.01 * 2)


def test_a_streaming_layer_does_not_write_joints_a_higher_layer_took() -> None:
    w = World("flat")
    names = w.joint_names
    low, high = w.layers.index("reactive"), w.layers.index("interactive")
    assert high > low
    for k in range(5):
        _stream(w, "reactive", names, 0.01 * k)
        w.tick()
    taken = names[3:6]
    w.set_targets("interactive", taken, np.full(3, -0.3), expiry=0.5)
    for k in range(5):
        _stream(w, "reactive", names, 0.1 + 0.01 * k)
        w.tick()
    ap = w.layer_stack.applied.q
    own = w.layer_stack.owner
    assert (own[3:6] == high).all() and (np.delete(own, [3, 4, 5]) == low).all()
    assert np.all(ap[3:6] == -0.3) and np.all(np.delete(ap, [3, 4, 5]) == 0.1 + 0.01 * 4)
    w.release("interactive", taken)                       # back to the stream, blending over the handback time
    for _ in range(40):
        _stream(w, "reactive", names, 0.2)
        w.tick()
    assert (w.layer_stack.owner == low).all() and np.allclose(w.layer_stack.applied.q, 0.2)


def test_a_stream_with_a_new_pose_name_records_it() -> None:
    w = World("flat")
    names = w.joint_names
    w.set_targets("reactive", names, np.zeros(len(names)), pose="a", expiry=0.5)
    w.tick()
    w.set_targets("reactive", names, np.full(len(names), 0.01), pose="b", expiry=0.5)
    w.tick()
    assert w.layer_stack.owner_pose(0) == "b"
    w.set_targets("reactive", names, np.full(len(names), 0.02), pose="a", expiry=0.5)
    w.tick()
    assert w.layer_stack.owner_pose(5) == "a"


# ---- the streaming fast path (gambol/sim/_simtick.c's Rows) against the Python reference -------------------
class _CountingRows:
    """Delegates to a LayerStack's _simtick.Rows and counts what it did (the fast path must run, not only exist)."""

    def __init__(self, rows, counts: dict) -> None:
        self.rows, self.counts = rows, counts

    def set(self, row, q, expire_at):
        changed = self.rows.set(row, q, expire_at)
        self.counts["set_new" if changed else "set_renew"] += 1
        return changed

    def apply(self, row):
        self.counts["apply"] += 1
        return self.rows.apply(row)

    def bind_ctrl(self, ctrl):
        return self.rows.bind_ctrl(ctrl)


def _stack_bytes(w: World) -> bytes:
    ls = w.layer_stack
    ap = ls.applied
    return b"".join((ap.q.tobytes(), ap.ks.tobytes(), ap.kd.tobytes(), ap.tau.tobytes(), ls.q.tobytes(),
                     ls.ks.tobytes(), ls.expire.tobytes(), ls.live.tobytes(), ls.owner.tobytes(),
                     ls.pose_id.tobytes(), np.float64(ls.next_expiry).tobytes(), ls.blending.tobytes()))


@needs_c
def test_the_streaming_fast_path_matches_the_python_path_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """A layer streaming full rows (the C path in set and update) through renewals, a higher layer taking and
    giving back joints, blends, a lapse, a release, new pose names and gains, a subset stream, signed zeros, a
    push and a reset: every tick both Worlds hold the same bytes (physics, ctrl, gains, every LayerStack table)
    and emit the same events; and the C path did most of the streaming."""
    c, py = _worlds(monkeypatch)
    assert py.layer_stack._rows_c is None
    counts = {"set_new": 0, "set_renew": 0, "apply": 0}
    names = c.joint_names
    n = len(names)
    base = c.poses.get("Stand")
    q0 = dict(zip(base.joints, base.q_rad, strict=True))
    qstand = np.array([q0.get(j, 0.0) for j in names])
    assert (qstand == 0.0).any()          # signed zeros below need zero entries
    last = qstand.copy()
    for t in range(420):
        if not isinstance(c.layer_stack._rows_c, _CountingRows):     # a reset makes a new LayerStack
            c.layer_stack._rows_c = _CountingRows(c.layer_stack._rows_c, counts)
        q = qstand + 0.02 * math.sin(0.07 * t)
        kw: dict = {"expiry": 0.05}
        stream = True
        if t % 10 == 5:
            q = last.copy()                                  # the same values again: a renewal
        if 130 <= t < 134:
            kw["blend"] = 0.05                               # a blended stream (the Python path)
        if 134 <= t < 140:
            q = qstand.copy() if t % 2 else np.where(qstand == 0.0, -0.0, qstand)   # signed zeros mid-blend
        if 140 <= t < 143:
            q = np.where(qstand == 0.0, -0.0, qstand)
        if 160 <= t < 170:
            stream = False                                   # the stream lapses (expiry 0.05 s)
        if t >= 200:
            kw["pose"] = "a" if t < 210 else "b"
        if 220 <= t < 230:
            kw["pose_gain"] = 1.2
        if 240 <= t < 245:
            kw["ks"] = np.where(np.arange(n) % 3 == 0, np.nan, 300.0)
        for w in (c, py):
            if 60 <= t < 100:
                w.set_targets("interactive", names[3:6], qstand[3:6] - 0.2, expiry=0.5)
            if t == 100:
                w.release("interactive", names[3:6], blend=0.1)
            if t == 260:
                w.release("reactive")
            if stream and t != 260 and not (320 <= t < 330):
                w.set_targets("reactive", names, q, **kw)
            if 320 <= t < 330:
                w.set_targets("reactive", names[:9], q[:9], expiry=0.05)    # a subset: the Python path
            if t == 280:
                w.push("Torso", [120.0, -60.0, 0.0], 0.15)
            if t == 300:
                w.reset()
            w.tick()
        last = q
        assert _fingerprint(c) == _fingerprint(py), f"tick {t}: the physics / actuators differ"
        assert _stack_bytes(c) == _stack_bytes(py), f"tick {t}: the layer stacks differ"
        assert c.drain_events() == py.drain_events(), f"tick {t}"
    # the C path carried most of the stream: new values, renewals and applied rows
    assert counts["set_new"] > 200 and counts["set_renew"] > 20 and counts["apply"] > 200, counts


@pytest.mark.parametrize("dt", [0.01, 0.002, 0.005, 0.02, 0.0333, 0.1, 1.0, 0.0025, 0.007])
def test_the_cheap_sim_time_is_round_to_the_bit(dt: float) -> None:
    """World.time's tc * N / 1e9 (below the limit) is the float round(tc * dt, 9) was, on every tick sampled."""
    from gambol.sim.world import exact_time_steps

    n, limit = exact_time_steps(dt)
    assert n > 0 and limit > 10 ** 5
    rng = np.random.default_rng(int(dt * 1e6))
    ticks = list(range(20000)) + [int(t) for t in rng.integers(0, limit, 20000)] + list(range(limit - 500, limit))
    assert all(tc * n / 1e9 == round(tc * dt, 9) for tc in ticks)


def test_sim_time_falls_back_to_round_where_it_is_not_exact() -> None:
    from gambol.sim.world import exact_time_steps

    assert exact_time_steps(1 / 60) == (0, 0)
    w = World("flat", physics_dt=1 / 600, control_dt=1 / 60)
    assert w._exact_ticks == 0
    for _ in range(7):
        w.tick()
    assert w.time == round(7 * (1 / 60), 9)
    w = World("flat")
    for _ in range(7):
        w.tick()
    assert w.time == round(7 * 0.01, 9) and w._exact_ticks > 10 ** 7
