"""The fast paths added for speed give the same results as the straightforward code they stand in for,
and the spin policy spins only when it pays off (docs/performance.md)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import msgpack
import mujoco
import numpy as np
import pytest

from gambol import codec
from gambol.bus import Bus
from gambol.node import Spin, spin_setting
from gambol.sim.contacts import body_pair_contacts, normal_forces, support_points
from gambol.sim.world import World

VECTORS = Path(__file__).resolve().parents[1] / "messages" / "vectors"


@pytest.fixture(scope="module")
def fallen_world() -> World:
    """A humanoid pushed over: many contacts on several body pairs, some with more than one point."""
    w = World("flat")
    w.push("Torso", [450.0, 150.0, 0.0], 0.3)
    for _ in range(150):
        w.tick()
    return w


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.tobytes() == b.tobytes()
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_fast_decode_matches_full_checks(fallen_world: World) -> None:
    st = fallen_world.state()
    st["barrier"] = {"hold": {"targets": 3}}
    payloads = [p.read_bytes() for p in sorted(VECTORS.glob("*.msgpack"))]
    payloads.append(codec.encode("State", 7, 1.5, "sim", st))
    decoded = 0
    for payload in payloads:
        try:
            fast = codec.decode("t", payload)
        except codec.DecodeError as exc:
            try:
                obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
            except Exception:
                continue  # not msgpack at all: both paths share that check
            with pytest.raises(codec.DecodeError) as full:
                codec._decode_checked("t", obj)
            assert full.value.field == exc.field
            continue
        full = codec._decode_checked("t", msgpack.unpackb(payload, raw=False, strict_map_key=True))
        assert _same(fast, full)
        decoded += 1
    assert decoded >= 11


def test_fast_decode_falls_back_on_odd_input() -> None:
    base = {"kind": "Ack", "seq": 1, "stamp": 0, "source": "x", "tick": 2, "published": {"targets": 1}}
    assert codec.decode("t", msgpack.packb(base))["stamp"] == 0.0            # int stamp becomes a float
    for field, bad in (("seq", True), ("tick", 1.5), ("published", [1]), ("extra", 1)):
        with pytest.raises(codec.DecodeError) as err:
            codec.decode("t", msgpack.packb({**base, field: bad}, strict_types=False))
        assert err.value.field == field
    with pytest.raises(codec.DecodeError) as err:
        codec.decode("t", msgpack.packb({**base, "kind": ["Ack"]}))
    assert err.value.field == "kind"


def _reference_pairs(model: mujoco.MjModel, data: mujoco.MjData) -> dict:
    """body_pair_contacts written plainly in numpy (what it computed before it was made faster)."""
    n = data.ncon
    con = data.contact
    adr = con.efc_address[:n]
    valid = adr >= 0
    start = np.where(valid, adr, 0)
    dim = con.dim[:n]
    count = np.where(dim > 1, 2 * (dim - 1), 1)
    csum = np.concatenate(([0.0], np.cumsum(data.efc_force)))
    forces = np.maximum(np.where(valid, csum[start + count] - csum[start], 0.0), 0.0)
    weights = np.maximum(forces, 1e-9)
    rows: dict[tuple[int, int], list[int]] = {}
    for i, (b1, b2) in enumerate(model.geom_bodyid[con.geom[:n]].tolist()):
        rows.setdefault((min(b1, b2), max(b1, b2)), []).append(i)
    return {k: (float(forces[r].sum()), (con.pos[:n][r] * weights[r][:, None]).sum(axis=0) / weights[r].sum(), len(r))
            for k, r in rows.items()}


def test_contact_pairs_match_the_numpy_reference_bit_for_bit(fallen_world: World) -> None:
    m, d = fallen_world.model, fallen_world.data
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    rng = np.random.default_rng(0)
    saved = d.efc_force.copy()
    try:
        for trial in range(20):
            if trial:  # random forces exercise the sums (zero and negative rows included)
                d.efc_force[:] = rng.exponential(80.0, d.nefc) * rng.choice([1.0, -1.0, 1e-12], d.nefc)
            got, want = body_pair_contacts(m, d), _reference_pairs(m, d)
            assert list(got) == list(want) and len(got) >= 2
            for key, (force, pos, count) in want.items():
                assert got[key].force == force and got[key].pos.tobytes() == pos.tobytes()
                assert got[key].count == count
            assert len(normal_forces(m, d)) == d.ncon
    finally:
        d.efc_force[:] = saved
    pts = support_points(m, d, fallen_world._char_mask)
    assert pts.shape[1] == 2 and len(pts) <= d.ncon


def test_one_call_per_tick_steps_exactly_like_the_substep_loop() -> None:
    pushes = [{"t": 0.05, "body": "Torso", "force": [300.0, 0.0, 0.0], "duration": 0.1}]
    fast, loop = World("flat", pushes=pushes), World("flat", pushes=pushes)
    loop._substep_hooks_idle = lambda: False  # force the per-substep path
    for k in range(120):
        for w in (fast, loop):
            if k == 60:
                w.modifiers.apply("gravity", "", {"scale": 0.5})
            w.tick()
        assert fast.data.qpos.tobytes() == loop.data.qpos.tobytes(), k
        assert fast.data.qvel.tobytes() == loop.data.qvel.tobytes(), k


def test_spin_setting_reads_config_then_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GAMBOL_SPIN_US", raising=False)
    assert spin_setting({}, 300.0) == 300.0
    monkeypatch.setenv("GAMBOL_SPIN_US", "50")
    assert spin_setting({}, 300.0) == 50.0
    assert spin_setting({"spin_us": 0}, 300.0) == 0.0
    with pytest.raises(ValueError, match="spin_us"):
        spin_setting({"spin_us": "fast"}, 300.0)
    monkeypatch.setenv("GAMBOL_SPIN_US", "-1")
    with pytest.raises(ValueError, match="GAMBOL_SPIN_US"):
        spin_setting({}, 300.0)


class _Counters:
    spins = 0
    spin_hits = 0


def _windows(spin: Spin, bus: _Counters, outcomes: list[tuple[int, int]], delays: list[int]) -> list[float]:
    """Drive ``spin`` through windows: each with (spins, hits) and the thread's run-queue delay (ns) at its end
    (the thread is on a CPU all the time otherwise)."""
    budgets = []
    for (spins, hits), delay in zip(outcomes, delays, strict=True):
        bus.spins += spins
        bus.spin_hits += hits
        spin._schedstat = lambda d=delay: (int(spin.now * 1e9), d)  # type: ignore[method-assign]
        spin.now += spin.window_s
        budgets.append(spin.us(bus))  # type: ignore[arg-type]
    return budgets


class _FakeClockSpin(Spin):
    def __init__(self, budget_us: float) -> None:
        self.now = 0.0
        super().__init__(budget_us, clock=lambda: self.now)


def test_spin_pauses_when_the_cpu_is_contended_and_when_it_does_not_pay() -> None:
    bus = _Counters()
    spin = _FakeClockSpin(300.0)
    assert spin.us(bus) == 300.0  # type: ignore[arg-type]  # first window: spins before anything is measured
    # quiet machine, spins catch their messages: stays on
    assert _windows(spin, bus, [(10, 9)] * 3, [0, 1000, 2000]) == [300.0] * 3
    # waiting 29 % of the time (the graph's own I/O threads on a 2-CPU machine): spinning goes on
    assert _windows(spin, bus, [(10, 9)], [2000 + 10**8]) == [300.0]
    assert spin.windows_contended == 0
    # the thread waited on the run queue for far more than half the window: pause
    assert _windows(spin, bus, [(10, 9)], [10**9]) == [0.0]
    assert spin.windows_contended == 1
    # quiet again: back on; then spins that miss their message (a node fed at 100 Hz) pause it, and it is
    # tried again after 1, then 2 windows; spins that pay keep it on
    outcomes = [(0, 0), (10, 0), (0, 0), (10, 0), (0, 0), (0, 0), (10, 10)]
    assert _windows(spin, bus, outcomes, [10**9] * 7) == [300.0, 0.0, 300.0, 0.0, 0.0, 300.0, 300.0]
    assert spin.windows_useless == 3
    assert Spin(0.0).us(bus) == 0.0  # type: ignore[arg-type]


def test_spin_rebase_forgets_the_waits_before_the_ticks() -> None:
    """Spins that missed while the sim was still configuring do not switch spinning off once ticks begin."""
    bus = _Counters()
    spin = _FakeClockSpin(300.0)
    spin._schedstat = lambda: (int(spin.now * 1e9), 0)  # type: ignore[method-assign]
    assert spin.us(bus) == 300.0  # type: ignore[arg-type]
    bus.spins += 40                # waiting for the first state: every spin missed
    spin.now += 0.1
    spin.rebase(bus)  # type: ignore[arg-type]
    bus.spins += 10
    bus.spin_hits += 9             # ticking: the spins catch the states
    spin.now += spin.window_s
    assert spin.us(bus) == 300.0 and spin.windows_useless == 0  # type: ignore[arg-type]
    fresh = _FakeClockSpin(300.0)  # without the rebase the same history pauses it
    fresh._schedstat = lambda: (int(fresh.now * 1e9), 0)  # type: ignore[method-assign]
    fresh.us(bus)  # type: ignore[arg-type]
    bus.spins += 40
    fresh.now += fresh.window_s
    assert fresh.us(bus) == 0.0 and fresh.windows_useless == 1  # type: ignore[arg-type]


def test_poll_spin_catches_a_message_and_respects_the_timeout(short_tmp: Path) -> None:
    a = Bus("a", f"ipc://{short_tmp}/a.pub")
    b = Bus("b", None, {"x": [f"ipc://{short_tmp}/a.pub"]})
    try:
        assert not a.wait_subscribers({"x": 1}, 10)
        t0 = time.perf_counter()
        assert b.poll(30, spin_us=5000) == []  # nothing comes: spins, then blocks, all within the timeout
        assert 0.025 < time.perf_counter() - t0 < 1.0
        assert b.spins == 1 and b.spin_hits == 0
        later = threading.Timer(0.02, lambda: a.publish("x", "Ping", 0.0, {"n": 1}))
        later.start()
        got = b.poll(5000, spin_us=2_000_000)  # sent while this spins: caught without blocking
        later.join()
        assert [m["n"] for _, m in got] == [1]
        assert b.spins == 2 and b.spin_hits == 1
    finally:
        a.close()
        b.close()


def test_generated_encoders_write_what_the_checked_encoder_writes(fallen_world: World) -> None:
    st = fallen_world.state()
    st["barrier"] = {"hold": {"targets": 3}}
    samples = [("State", st)]
    for p in sorted(VECTORS.glob("*.msgpack")):
        try:
            msg = codec.decode("t", p.read_bytes())
        except codec.DecodeError:
            continue
        samples.append((msg["kind"], {k: v for k, v in msg.items() if k not in codec.HEADER_FIELDS}))
    assert len(samples) >= 12
    for kind, fields in samples:
        fast = codec.encode(kind, 9, 2.5, "src", fields)
        checked = codec._PACKER.pack(codec._encode_checked(kind, 9, 2.5, "src", fields))
        assert fast == checked, kind
    # as many fields as the kind has, but a misspelt one in place of a real one: the checked path names it
    with pytest.raises(codec.EncodeError, match=r"unknown field.*publishd"):
        codec.encode("Ack", 1, 0.0, "x", {"tick": 1, "publishd": {}})
    with pytest.raises(codec.EncodeError, match="missing required field 'tick'"):
        codec.encode("Ack", 1, 0.0, "x", {"tik": 1, "published": {}})
