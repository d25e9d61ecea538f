"""The lockstep CPU placement steps aside while the machine is oversubscribed (gambol.node.Placement): a pinned
thread woken on a busy machine waits for its one CPU, and a lockstep tick is a chain of such wake-ups."""

from __future__ import annotations

import os

import pytest

from gambol.node import Placement, Spin


class _Counters:
    spins = 0
    spin_hits = 0


@pytest.fixture
def calls(monkeypatch):
    got: list[tuple[int, set[int]]] = []
    monkeypatch.setattr(os, "sched_setaffinity", lambda tid, cpus: got.append((tid, set(cpus))))
    monkeypatch.setattr(Placement, "_other_threads", lambda self: [4242])
    return got


def test_placement_unpins_when_contended_and_pins_again_when_quiet(calls) -> None:
    p = Placement([0], [1], [0, 1], repin_after=3)
    p.window(0.3)                 # a quiet machine (the graph's own threads): stays pinned
    assert p.pinned and calls == []
    p.window(0.9)                 # waited 90 % of its runnable time for a CPU: every thread may run anywhere
    assert not p.pinned and p.unpins == 1
    assert calls == [(p.main_tid, {0, 1}), (4242, {0, 1})]
    calls.clear()
    p.window(0.1)
    p.window(0.6)                 # not quiet long enough: the count starts again
    p.window(0.1)
    p.window(0.1)
    assert not p.pinned and calls == []
    p.window(0.1)                 # three quiet windows in a row: the placement comes back
    assert p.pinned and p.repins == 1
    assert calls == [(p.main_tid, {0}), (4242, {1})]
    assert p.report() == {"unpins": 1, "repins": 1, "pinned_at_end": True}


def test_spin_tells_the_placement_each_windows_contention_even_without_spinning(calls) -> None:
    now = [0.0]
    spin = Spin(0.0, clock=lambda: now[0])
    spin.placement = Placement([0], [1], [0, 1])
    waits = iter([0, 9 * 10**8])
    spin._schedstat = lambda: (int(now[0] * 1e9), next(waits))  # type: ignore[method-assign]
    bus = _Counters()
    assert spin.us(bus) == 0.0  # type: ignore[arg-type]  # the first window only starts measuring
    now[0] += spin.window_s
    assert spin.us(bus) == 0.0  # type: ignore[arg-type]  # waited 0.9 s of 1.15 s runnable: unpinned
    assert spin.placement.unpins == 1 and not spin.placement.pinned
    assert spin.report()["placement"]["pinned_at_end"] is False
