"""gambol export / gambol mocap import on a recorded walk2d run (docs/motion.md, issue 16).

One lockstep walk2d run (6 s) is recorded once for the module; every test reads that log:

* the .bvh and the .glb are imported by Blender (the `bpy` wheel, run headless in its own virtual environment,
  found through GAMBOL_BPY_PYTHON or .venv-blender/ at the repository root: .ci/run makes it) without errors,
  and at 5 sampled frames every exported joint's world position in Blender matches the recorded body position
  within 1 cm;
* the .rrd loads back with rerun-sdk's own reader and holds every body's entity and the joint series;
* round trip: recorded -> BVH -> `gambol mocap import` (identity map) -> tracked in physics (lockstep): joint-
  angle RMS error against the recording under 5 degrees over the clip, and at least 80 % of the distance.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, Launched, tempfile_short

from gambol.recording import LogReader

DURATION = 6.0
SAMPLE_FRAMES = (0, 45, 90, 135, 180)   # of the 30 fps export: 0, 1.5, 3, 4.5, 6 s


def _record(launch_args: list[str], out: Path, run_name: str) -> dict:
    run = Launched([*launch_args, "--headless", "--lockstep", "--duration", str(DURATION), "--record", str(out),
                    "--quiet"], Path(tempfile_short()) / run_name)
    try:
        assert run.wait(300) == 0, run.output()
        return run.report()
    finally:
        run.stop()


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("motion") / "walk.log"
    _record(["walk2d"], out, "walk")
    return out


def _states(log: Path, source: str = "sim") -> list[dict]:
    with LogReader(log) as r:
        return [m for m in (rec.decode() for rec in r.records(topics=["state"])) if m["source"] == source]


def _state_at(states: list[dict], t: float) -> dict:
    """The state at or just before t (what the exporters sample)."""
    times = np.array([s["time"] for s in states])
    return states[max(0, int(np.searchsorted(times, t + 1e-9, side="right")) - 1)]


def _body_pos(state: dict, body: str) -> np.ndarray:
    return np.asarray(state["body_pos"]).reshape(-1, 3)[state["body_names"].index(body)]


def _gambol(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


# =================================================================================================
# export
# =================================================================================================
@pytest.fixture(scope="module")
def exported(walk: Path) -> dict[str, Path]:
    out = {}
    for fmt in ("bvh", "glb", "rrd"):
        path = walk.with_suffix(f".{fmt}")
        r = _gambol("export", str(walk), "--out", str(path), "--fps", "30", "--json")
        assert r.returncode == 0, r.stderr
        info = json.loads(r.stdout)
        assert info["frames"] == 181 and info["format"] == fmt
        assert "export " in r.stderr and "181/181 frames" in r.stderr   # the progress bar
        out[fmt] = path
    return out


def test_bvh_reread_matches_recorded_bodies(walk, exported):
    """gambol's own BVH reader rebuilds every body's world position from the file (hierarchy + channels)."""
    from gambol.motion.bvh import read_bvh
    from gambol.motion.rot import Y2G

    clip = read_bvh(exported["bvh"])
    states = _states(walk)
    assert clip.n_frames == 181 and abs(clip.frame_time - 1 / 30) < 1e-7
    worst = 0.0
    for k, values in enumerate(clip.frames()):
        pos, _ = clip.world(values)
        st = _state_at(states, k / 30)
        for i, j in enumerate(clip.joints):
            worst = max(worst, float(np.linalg.norm(Y2G @ pos[i] - _body_pos(st, j.name))))
    assert worst < 1e-4, worst


BLENDER_SCRIPT = r'''
import json, sys
import bpy
bvh, glb, out, frames = sys.argv[1], sys.argv[2], sys.argv[3], [int(f) for f in sys.argv[4].split(",")]
result = {"bvh": {}, "glb": {}, "ops": []}
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.context.scene.render.fps = 30
result["ops"].append(sorted(bpy.ops.import_anim.bvh(filepath=bvh)))       # default axes: Y-up file -> Z-up
arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
for k in frames:
    bpy.context.scene.frame_set(k + 1)                                      # BVH frame k is Blender frame k + 1
    result["bvh"][k] = {pb.name: list(arm.matrix_world @ pb.head) for pb in arm.pose.bones}
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.context.scene.render.fps = 30
result["ops"].append(sorted(bpy.ops.import_scene.gltf(filepath=glb)))
result["glb_objects"] = {o.name: o.type for o in bpy.data.objects}
result["glb_meshes"] = sum(1 for o in bpy.data.objects if o.type == "MESH")
for k in frames:
    bpy.context.scene.frame_set(k)                                          # glTF time t is frame t * fps
    result["glb"][k] = {o.name: list(o.matrix_world.translation) for o in bpy.data.objects}
json.dump(result, open(out, "w"))
'''


def _bpy_python() -> str | None:
    env = os.environ.get("GAMBOL_BPY_PYTHON")
    if env:
        return env
    local = ROOT / ".venv-blender" / "bin" / "python"
    return str(local) if local.exists() else None


def test_blender_imports_bvh_and_glb_at_recorded_positions(walk, exported, tmp_path):
    py = _bpy_python()
    if py is None:
        if os.environ.get("CI"):
            pytest.fail("no Blender (bpy) in CI: .ci/run makes .venv-blender with the bpy wheel")
        pytest.skip("no Blender: set GAMBOL_BPY_PYTHON to a python with the bpy wheel, or make .venv-blender")
    script = tmp_path / "check.py"
    script.write_text(BLENDER_SCRIPT)
    out = tmp_path / "blender.json"
    r = subprocess.run([py, str(script), str(exported["bvh"]), str(exported["glb"]), str(out),
                        ",".join(map(str, SAMPLE_FRAMES))], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "Error" not in r.stderr, r.stderr[-3000:]
    got = json.loads(out.read_text())
    assert got["ops"] == [["FINISHED"], ["FINISHED"]]
    states = _states(walk)
    bodies = states[0]["body_names"]
    # every body is a node with its capsules / boxes as a mesh
    assert set(bodies) <= set(got["glb_objects"]) and got["glb_meshes"] >= len(bodies)
    worst = {"bvh": 0.0, "glb": 0.0}
    for fmt in ("bvh", "glb"):
        for k in SAMPLE_FRAMES:
            st = _state_at(states, k / 30)
            joints = got[fmt][str(k)]
            assert set(bodies) <= set(joints), (fmt, sorted(joints))
            for b in bodies:
                worst[fmt] = max(worst[fmt], float(np.linalg.norm(np.array(joints[b]) - _body_pos(st, b))))
    print(f"\nBlender vs recorded body positions at frames {SAMPLE_FRAMES}: worst BVH {worst['bvh'] * 1000:.3f} mm, "
          f"glTF {worst['glb'] * 1000:.3f} mm")
    # the walk moved: the sampled frames are not all one pose
    assert float(np.linalg.norm(_body_pos(_state_at(states, 6.0), "Pelvis")
                                - _body_pos(_state_at(states, 0.0), "Pelvis"))) > 1.0
    assert worst["bvh"] < 0.01 and worst["glb"] < 0.01, worst


def test_rrd_reads_back_with_rerun_reader(walk, exported):
    from gambol.motion.rrd import read_rrd_entities, read_rrd_series

    entities = read_rrd_entities(exported["rrd"])
    states = _states(walk)
    for b in states[0]["body_names"]:
        assert f"/world/bodies/{b}" in entities, sorted(entities)
        assert any(k.startswith(f"/world/bodies/{b}/") for k in entities)      # its geoms
    for j in states[0]["joint_names"]:
        assert f"/joints/q/{j}" in entities and f"/joints/target/{j}" in entities
    assert "/events" in entities
    for j in ("right_knee", "left_hip_y", "waist_y"):
        t, v = read_rrd_series(exported["rrd"], f"joints/q/{j}")
        assert len(t) == 181
        i = states[0]["joint_names"].index(j)
        want = [math.degrees(_state_at(states, tt)["q"][i]) for tt in t]
        assert np.allclose(v, want, atol=1e-6), j
        if j != "waist_y":
            assert np.ptp(v) > 5.0   # a walking leg joint, not a constant


def test_export_errors_are_one_line(walk, tmp_path):
    r = _gambol("export", str(walk), "--out", str(tmp_path / "x.fbx"))
    assert r.returncode == 2 and "unknown format '.fbx'" in r.stderr and "Traceback" not in r.stderr
    r = _gambol("export", str(walk), "--out", str(tmp_path / "x.bvh"), "--from", "3", "--to", "1")
    assert r.returncode == 2 and "before --from" in r.stderr
    r = _gambol("export", str(walk), "--out", str(tmp_path / "x.bvh"), "--character", "nosuch")
    assert r.returncode == 2 and "no node 'nosuch'" in r.stderr
    r = _gambol("export", str(walk), "--out", str(tmp_path / "part.bvh"), "--from", "1", "--to", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 31


# =================================================================================================
# round trip: the exported BVH imported back and tracked in physics
# =================================================================================================
def _angles(states: list[dict], times: np.ndarray) -> np.ndarray:
    return np.array([_state_at(states, t)["q"] for t in times])


def test_round_trip_bvh_import_tracks_the_walk(walk, exported, tmp_path):
    out = tmp_path / "imported"
    r = _gambol("mocap", "import", str(exported["bvh"]), "--character", "humanoid", "--out", str(out), "--planar",
                "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["frames"] == 181 and info["map"] == "(by name)" and info["max_residual_deg"] < 1e-3
    tracked = tmp_path / "tracked.log"
    report = _record([info["launch"]], tracked, "track")
    assert not [e for e in report["events"] if e["kind"] == "fall"]
    orig, track = _states(walk), _states(tracked)
    assert orig[0]["joint_names"] == track[0]["joint_names"]
    times = np.arange(0.0, DURATION, 0.01)
    err = np.degrees(_angles(track, times) - _angles(orig, times))
    rms = float(np.sqrt(np.mean(err ** 2)))
    d_orig = float(_body_pos(_state_at(orig, DURATION), "Pelvis")[0] - _body_pos(orig[0], "Pelvis")[0])
    d_track = float(_body_pos(_state_at(track, DURATION), "Pelvis")[0] - _body_pos(track[0], "Pelvis")[0])
    worst = sorted(zip(np.sqrt(np.mean(err ** 2, axis=0)), orig[0]["joint_names"], strict=True))[-3:]
    worst_txt = ", ".join(f"{n} {float(e):.1f}" for e, n in worst)
    print(f"\nround trip: joint RMS {rms:.2f} deg over {DURATION:g} s (worst: {worst_txt}); "
          f"walked {d_track:.2f} m of the original {d_orig:.2f} m ({d_track / d_orig:.0%})")
    assert d_orig > 1.5                       # the recording walked
    assert rms < 5.0
    assert d_track >= 0.8 * d_orig
    # the pose-sequence output (keys) loads as a sequence file
    from gambol.sequence import Catalog, load_book
    from gambol.sim.model import CharacterModel

    book = load_book([info["sequence_file"]], Catalog.from_world(CharacterModel("flat", "humanoid")))
    assert {"track", "keys"} <= set(book.sequences)
    assert len(book.sequences["keys"].states) == info["keys"] + 1


def test_recorder_export_param_bakes_a_live_graph(tmp_path):
    """`gambol launch --record LOG --export FILES` (the recorder's `export` param) on a live graph: the files are
    written when the run ends, and read back."""
    from gambol.motion.bvh import read_bvh

    log = tmp_path / "stand.log"
    bvh, glb = tmp_path / "stand.bvh", tmp_path / "stand.glb"
    report = _record(["stand", "--export", str(bvh), str(glb)], log, "live")
    exports = report["exports"]
    assert [e.get("error") for e in exports] == [None, None], exports
    assert report["nodes"]["recorder"]["status"] != "failed"
    clip = read_bvh(bvh)
    assert clip.n_frames == exports[0]["frames"] >= 170 and glb.stat().st_size > 10000
