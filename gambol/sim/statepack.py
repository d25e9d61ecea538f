"""The State message of a World packed in C (gambol/sim/_statepack.c), when the extension was built.

``StatePayload(world).pack(seq, stamp, source, barrier)`` returns the same bytes as
``codec.encode("State", seq, stamp, source, {**world.state(), "barrier": barrier})``: the C code reads
mjData directly instead of building numpy arrays, Python objects and a dict first. It returns None for a tick
it leaves to the Python path (a body pair with 8 or more contact rows, a flex contact, a non-finite contact
point); ``fallbacks`` counts those. Without the extension ``available()`` is False and callers use state().
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import mujoco

from gambol import codec

if TYPE_CHECKING:
    from gambol.sim.world import World

try:
    from gambol.sim import _statepack
except ImportError:  # built without a C compiler: the Python path
    _statepack = None  # type: ignore[assignment]

DISABLE_ENV = "GAMBOL_PY_STATE"  # set to 1: always the Python path (A/B benchmarks, debugging)


def _version_mismatch() -> str:
    if _statepack is None:
        return "not built"
    if _statepack.MJ_VERSION_HEADER != mujoco.mj_version():
        return (f"built against MuJoCo headers {_statepack.MJ_VERSION_HEADER}, running MuJoCo {mujoco.mj_version()}"
                " (reinstall gambol to rebuild it)")
    return ""


def available() -> bool:
    """True when the C packer is built for the running MuJoCo and not switched off (GAMBOL_PY_STATE=1)."""
    return not _version_mismatch() and os.environ.get(DISABLE_ENV, "") in ("", "0")


def why_not() -> str:
    """Why the C packer is not used ('' when it is)."""
    if os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        return f"{DISABLE_ENV} is set"
    return _version_mismatch()


_pack = codec.PACKER.pack


_EMPTY_LIST, _EMPTY_MAP = _pack([]), _pack({})


def _packed(value: Any) -> bytes:
    """A free-form field (map / maps) as the codec writes it (the usual empty one without a call into msgpack)."""
    if not value:
        if type(value) is list:
            return _EMPTY_LIST
        if type(value) is dict:
            return _EMPTY_MAP
        return _pack(value)
    return _pack(codec.plain(value))


class StatePayload:
    """Packs one World's State; the fixed parts (names, indices, masks) are taken once."""

    def __init__(self, world: World) -> None:
        if not available():
            raise RuntimeError(f"the C State packer is not available: {why_not()}")
        jt = world.joints
        self.world = world
        names = world._names_by_id()
        free_dadr = world._root_free_dadr if world._root_free_qadr is not None else -1
        self._packer = _statepack.StatePacker(
            [int(a) for a in jt.qadr], [int(a) for a in jt.dadr], [int(i) for i in world._body_ids],
            int(world.root_id), int(free_dadr), [int(x) for x in world._char_mask],
            tuple(_pack(n) for n in names))
        self._joint_names = _pack(list(world.joint_names))
        self._body_names = _pack(list(world.body_names))
        from gambol.sim.world import LAYERS

        self._layers = _pack(list(LAYERS))

    @property
    def fallbacks(self) -> int:
        return int(self._packer.fallbacks)

    def pack(self, seq: int, stamp: float, source: str, barrier: dict[str, Any], refresh: bool = True) -> bytes | None:
        """The State message's bytes, or None: this tick needs the Python path. ``refresh=False``: the kinematics
        of this very mjData were refreshed since its last step (the second character of a MultiWorld, whose
        data is the first's: recomputing them gives the same values, so skipping it gives the same bytes)."""
        w = self.world
        if refresh:
            w._refresh_kinematics()
        ls = w.layer_stack
        return self._packer.pack(
            w.model._address, w.data._address, seq, stamp, source, w.tick_count, w.time, self._joint_names,
            ls.applied.q, ls.owner, self._layers, self._body_names, _packed(list(w.attachments.state())),
            _packed(dict(w.modifiers.state())), float(w.standing_height), _packed(barrier))
