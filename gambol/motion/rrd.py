"""Rerun recording (.rrd) export, for inspecting a run on a timeline (needs the `motion` extra: rerun-sdk).

Entities (Z-up, metres: gambol's own frame, declared with ``ViewCoordinates.RIGHT_HAND_Z_UP``):

* ``world/bodies/<Body>``: the body's world pose (Transform3D) every frame; its geoms as static children
  ``world/bodies/<Body>/<geom>`` (Capsules3D, Boxes3D, Ellipsoids3D at their pose in the body);
  props (the ball, the box) the same way;
* ``joints/q/<joint>`` and ``joints/target/<joint>``: joint angle and applied target (degrees) as Scalars;
* ``com`` (Points3D) and ``events`` (TextLog: every event of the log with its kind and fields).

The timeline ``sim_time`` is the simulated time (a duration in seconds).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from .rot import mat_to_quat
from .skeleton import Geom

TIMELINE = "sim_time"


def require() -> Any:
    try:
        import rerun as rr
    except ModuleNotFoundError:
        raise ValueError("the .rrd format needs rerun-sdk: pip install 'gambol[motion]'") from None
    return rr


def _xyzw(q_wxyz: np.ndarray) -> list[float]:
    return [float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])]


def _log_geom(rec: Any, rr: Any, path: str, g: Geom) -> None:
    rec.log(path, rr.Transform3D(translation=g.pos.tolist(), quaternion=rr.Quaternion(xyzw=_xyzw(g.quat))),
            static=True)
    color = [int(round(255 * c)) for c in g.rgba]
    if g.kind == "capsule":
        h, r = float(g.size[1]), float(g.size[0])
        rec.log(path, rr.Capsules3D(lengths=[2 * h], radii=[r], translations=[[0.0, 0.0, -h]], colors=[color]),
                static=True)
    elif g.kind == "box":
        rec.log(path, rr.Boxes3D(half_sizes=[g.size[:3].tolist()], colors=[color], fill_mode="solid"), static=True)
    elif g.kind == "cylinder":
        rec.log(path, rr.Cylinders3D(lengths=[2 * float(g.size[1])], radii=[float(g.size[0])], colors=[color]),
                static=True)
    else:  # sphere, ellipsoid
        half = [float(g.size[0])] * 3 if g.kind == "sphere" else g.size[:3].tolist()
        rec.log(path, rr.Ellipsoids3D(half_sizes=[half], colors=[color], fill_mode="solid"), static=True)


def write_rrd(out: Any, frames: Any, *, progress: Any = None) -> dict[str, Any]:
    """Write a LogFrames (gambol.motion.source) as a Rerun recording; returns {frames, bodies, joints, events}."""
    rr = require()
    sk = frames.skeleton
    rec = rr.RecordingStream(application_id="gambol", recording_id=f"gambol-{frames.path.stem}")
    rec.save(str(out))
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        bodies = [b.name for b in sk.bones] + [p.name for p in sk.props]
        geoms = {b.name: b.geoms for b in sk.bones} | {p.name: p.geoms for p in sk.props}
        for name in bodies:
            for g in geoms[name]:
                _log_geom(rec, rr, f"world/bodies/{name}/{g.name}", g)
        joints: list[str] = []
        k = 0
        for k, st in enumerate(frames.iter_states()):
            rec.set_time(TIMELINE, duration=float(frames.times[k]))
            # every bone (a State without one is refused, as by the other formats); the props it has
            present = [b.name for b in sk.bones] + [p.name for p in sk.props if p.name in st["body_names"]]
            pos, rot = sk.world_poses(st, present)
            for i, name in enumerate(present):
                rec.log(f"world/bodies/{name}", rr.Transform3D(
                    translation=pos[i].tolist(), quaternion=rr.Quaternion(xyzw=_xyzw(mat_to_quat(rot[i])))))
            joints = list(st["joint_names"])
            q = np.degrees(np.asarray(st["q"], dtype=float))
            tgt = np.asarray(st.get("target") if st.get("target") is not None else [], dtype=float)
            for j, name in enumerate(joints):
                rec.log(f"joints/q/{name}", rr.Scalars(float(q[j])))
                if len(tgt) == len(joints):
                    rec.log(f"joints/target/{name}", rr.Scalars(math.degrees(float(tgt[j]))))
            if st.get("com") is not None and len(st["com"]) == 3:
                rec.log("com", rr.Points3D([list(map(float, st["com"]))], radii=[0.03]))
            if progress:
                progress(k + 1)
        n_events = 0
        for t, ev in frames.events:
            rec.set_time(TIMELINE, duration=float(t))
            kind = str(ev.get("kind", "event"))
            data = ev.get("data") if isinstance(ev.get("data"), dict) else {
                x: v for x, v in ev.items() if x not in ("source", "seq", "stamp", "kind")}
            level = "ERROR" if kind in ("error", "fault") else ("WARN" if kind in ("fall", "fell") else "INFO")
            rec.log("events", rr.TextLog(f"{kind} ({ev.get('source', '?')}): {json.dumps(data, default=str)}",
                                         level=level))
            n_events += 1
    finally:
        rec.flush()
        rec.disconnect()
    return {"frames": len(frames.times), "bodies": len(bodies), "joints": len(joints), "events": n_events}


def read_rrd_entities(path: Any) -> dict[str, Any]:
    """What a .rrd holds, read back with rerun-sdk's own reader: {entity path: [component names]}."""
    rr = require()
    store = rr.chunk.RrdReader(str(path)).stream().collect()
    out: dict[str, list[str]] = {}
    for col in store.schema().component_columns():
        out.setdefault(str(col.entity_path), []).append(str(col.component))
    return out


def read_rrd_series(path: Any, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim times (s), values) of a Scalars entity of a .rrd, read back with rerun-sdk's own reader."""
    rr = require()
    entity = entity if entity.startswith("/") else "/" + entity
    ts: list[float] = []
    vs: list[float] = []
    for ch in rr.chunk.RrdReader(str(path)).stream():
        if ch.entity_path != entity or TIMELINE not in ch.timeline_names:
            continue
        rb = ch.to_record_batch()
        col = next(n for n in rb.schema.names if n.lower().endswith("scalars"))
        t = rb.column(TIMELINE).cast("int64").to_numpy(zero_copy_only=False)
        for tt, v in zip(t, rb.column(col).to_pylist(), strict=True):
            if v:
                ts.append(float(tt) * 1e-9)
                vs.append(float(v[0]))
    order = np.argsort(ts, kind="stable")
    return np.asarray(ts)[order], np.asarray(vs)[order]
