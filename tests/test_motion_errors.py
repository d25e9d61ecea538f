"""Bad input to gambol's motion tools names the line (docs/motion.md): BVH syntax errors, joint maps naming
joints that do not exist, clip states of a sequence; and long clips stream instead of loading whole."""

from __future__ import annotations

import math
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
from conftest import ROOT

from gambol.motion.bvh import BvhError, read_bvh
from gambol.motion.mocap import MapError, import_clip, load_map

# A two-joint clip; line numbers matter below.
GOOD = """HIERARCHY
ROOT Pelvis
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT RightThigh
  {
    OFFSET 0 -0.06 0.09
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT RightShin
    {
      OFFSET 0 -0.41 0
      CHANNELS 3 Yrotation Xrotation Zrotation
      End Site
      {
        OFFSET 0 -0.4 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0.97 0 0 0 0 0 0 10 0 0 -20
0 0.97 0 0 0 0 0 0 12 0 0 -25
"""


def _gambol(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def test_bvh_error_on_line_12_names_line_12(tmp_path):
    lines = GOOD.splitlines()
    assert lines[11].strip() == "OFFSET 0 -0.41 0"
    lines[11] = "      OFFSET 0 -0.41 zero"          # line 12: not a number
    bad = tmp_path / "bad.bvh"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(BvhError, match=rf"^{bad}:12: OFFSET z: 'zero' is not a number"):
        read_bvh(bad)
    # the CLI says the same in one line, no traceback
    r = _gambol("mocap", "import", str(bad), "--character", "humanoid", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and f"{bad}:12:" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(("line", "text", "message"), [
    (13, "      CHANNELS 3 Yrotation Xrotation Wrotation", "unknown channel 'Wrotation'"),
    (12, "      OFSET 0 -0.41 0", "expected 'OFFSET', found 'OFSET'"),
    (24, "0 0.97 0 0 0 0 0 0 10 0 0", "frame 1 has 11 values, the hierarchy has 12 channels"),
    (25, "0 0.97 0 0 0 0 0 0 12 0 0 x", "frame 2: 'x' is not a number"),
])
def test_bvh_errors_name_their_line(tmp_path, line, text, message):
    lines = GOOD.splitlines()
    lines[line - 1] = text
    p = tmp_path / "c.bvh"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(BvhError) as e:
        clip = read_bvh(p)
        list(clip.frames())
    assert str(e.value).startswith(f"{p}:{line}: ") and message in str(e.value), str(e.value)


def test_truncated_bvh_says_so(tmp_path):
    p = tmp_path / "t.bvh"
    p.write_text(GOOD.rsplit("\n", 2)[0] + "\n")   # the last frame is gone
    clip = read_bvh(p)
    with pytest.raises(BvhError, match="ends after 1 of 2 frames"):
        list(clip.frames())


def _skeleton():
    from gambol.motion.skeleton import Skeleton
    from gambol.sim.model import CharacterModel

    return Skeleton.from_model(CharacterModel("flat", "humanoid"))


def test_map_naming_an_unknown_joint_names_map_file_and_line(tmp_path):
    clip_path = tmp_path / "c.bvh"
    clip_path.write_text(GOOD)
    clip = read_bvh(clip_path)
    sk = _skeleton()
    m = tmp_path / "map.yaml"
    m.write_text("scale: 1.0\naxes: [x, -z, y]\njoints:\n  Pelvis: Pelvis\n  RightThigh: RightThigh\n"
                 "  RightShin: {joints: {right_kneee: {axis: y, sign: -1}}}\n")
    with pytest.raises(MapError, match=rf"^{m}:6: unknown joint 'right_kneee' \(did you mean 'right_knee'"):
        load_map(m, clip, sk)
    m.write_text("joints:\n  Pelvis: Pelvis\n  RightHip: RightThigh\n")          # not a joint of the clip
    with pytest.raises(MapError, match=rf"^{m}:3: unknown clip joint 'RightHip'"):
        load_map(m, clip, sk)
    m.write_text("joints:\n  Pelvis: Pelvis\n  RightThigh: {body: RightThight}\n")  # not a body
    with pytest.raises(MapError, match=rf"^{m}:3: unknown body 'RightThight'"):
        load_map(m, clip, sk)
    r = _gambol("mocap", "import", str(clip_path), "--map", str(m), "--character", "humanoid",
                "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and f"{m}:3:" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_explicit_map_retargets_axis_sign_and_offset(tmp_path):
    """A map with explicit joints: the clip joint's rotation component about the named axis, times sign, plus
    the offset, drives the character joint (here a knee bent about the clip's Z axis, i.e. gambol's -y)."""
    clip_path = tmp_path / "c.bvh"
    clip_path.write_text(GOOD)
    m = tmp_path / "map.yaml"
    m.write_text("joints:\n  Pelvis: Pelvis\n  RightShin: {joints: {right_knee: {axis: y, sign: 1, offset: 2}}}\n")
    info = import_clip(clip_path, tmp_path / "o", character="humanoid", map_path=m, balance_feedback=False)
    assert info["joints"] == ["right_knee"]
    from gambol.motion.clip import Clip

    clip = Clip(info["reference"])
    # the file's Zrotation -20 deg about BVH z = gambol -y: +20 deg about gambol y, then + 2 deg offset
    assert math.degrees(clip.sample(0.0)[0]) == pytest.approx(22.0, abs=1e-3)
    assert math.degrees(clip.sample(clip.frame_time)[0]) == pytest.approx(27.0, abs=1e-3)


def test_a_clip_that_fails_part_way_leaves_no_files_and_keeps_an_earlier_import(tmp_path):
    """A clip whose last frame is cut off fails after its first frame was retargeted and written. It used to leave
    a half-written reference clip, its .npy and a keys temp file, over the files of the last good import."""
    clip_path = tmp_path / "c.bvh"
    clip_path.write_text(GOOD)
    m = tmp_path / "map.yaml"
    m.write_text("joints:\n  Pelvis: Pelvis\n  RightShin: {joints: {right_knee: {axis: y, sign: 1}}}\n")
    out = tmp_path / "o"
    info = import_clip(clip_path, out, character="humanoid", map_path=m, balance_feedback=False)
    good = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(good) == {"c_ref.yaml", "c_ref.npy", "c.yaml", "c_launch.yaml"} and info["frames"] == 2
    clip_path.write_text(GOOD.rsplit("\n", 2)[0] + "\n")   # the same clip, its last frame gone
    with pytest.raises(BvhError, match="ends after 1 of 2 frames"):
        import_clip(clip_path, out, character="humanoid", map_path=m, balance_feedback=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == good   # nothing new, nothing half-written
    r = _gambol("mocap", "import", str(clip_path), "--map", str(m), "--character", "humanoid", "--out", str(out))
    assert r.returncode == 2 and "ends after 1 of 2 frames" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == good


def test_an_edited_import_is_not_overwritten_by_a_new_one(tmp_path):
    """An animator tweaks the imported sequence, then imports again (another map, another key spacing): the
    edit used to be overwritten silently. An untouched import is replaced freely; an edited one only with
    --force, and the refusal comes before any work, leaving every file as it was."""
    clip_path = tmp_path / "c.bvh"
    clip_path.write_text(GOOD)
    m = tmp_path / "map.yaml"
    m.write_text("joints:\n  Pelvis: Pelvis\n  RightShin: {joints: {right_knee: {axis: y, sign: 1}}}\n")
    out = tmp_path / "o"
    import_clip(clip_path, out, character="humanoid", map_path=m, balance_feedback=False)
    import_clip(clip_path, out, character="humanoid", map_path=m, balance_feedback=False, key_every=0.2)  # untouched
    seq = out / "c.yaml"
    seq.write_text(seq.read_text().replace("doc: mocap clip", "doc: my tweaked clip"))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = _gambol("mocap", "import", str(clip_path), "--map", str(m), "--character", "humanoid", "--out", str(out))
    assert r.returncode == 2 and f"{seq}: changed since gambol mocap import wrote it" in r.stderr, r.stderr
    assert "--force" in r.stderr and {p.name: p.read_bytes() for p in out.iterdir()} == before
    (out / "c_launch.yaml").write_text("name: mine\n")   # the launch file too (its seal gone)
    seq.write_text(before["c.yaml"].decode().replace("doc: my tweaked clip", "doc: mocap clip"))
    with pytest.raises(ValueError, match="c_launch.yaml: changed since"):
        import_clip(clip_path, out, character="humanoid", map_path=m, balance_feedback=False)
    r = _gambol("mocap", "import", str(clip_path), "--map", str(m), "--character", "humanoid", "--out", str(out),
                "--force")
    assert r.returncode == 0 and "my tweaked clip" not in seq.read_text(), r.stderr
    r = _gambol("launch", str(out / "c_launch.yaml"), "--headless", "--lockstep", "--duration", "0.1")
    assert r.returncode == 0, r.stderr   # the seal is a comment: the sequence and the launch file still load


def test_long_clip_streams(tmp_path):
    """Reading a clip's frames holds one frame at a time (peak memory far below the file), and the
    sequencer's reference clip is memory-mapped, not loaded."""
    n = 40000
    head, _, _ = GOOD.partition("MOTION")
    p = tmp_path / "long.bvh"
    with open(p, "w") as fh:
        fh.write(head + f"MOTION\nFrames: {n}\nFrame Time: 0.01\n")
        row = " ".join(["0.000000"] * 12) + "\n"
        for _ in range(n):
            fh.write(row)
    size = p.stat().st_size
    clip = read_bvh(p)
    tracemalloc.start()
    try:
        count = sum(1 for _ in clip.frames())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert count == n
    assert peak < size / 20, (peak, size)
    from gambol.motion.clip import Clip, ClipWriter

    w = ClipWriter(tmp_path / "ref.yaml", ["right_knee", "left_knee"], 0.01, n)
    for i in range(n):
        w.add(np.array([i, -i], dtype=float) * 1e-4)
    w.close()
    c = Clip(tmp_path / "ref.yaml")
    assert isinstance(c.data, np.memmap) and c.frames == n
    assert c.sample(123.455) == pytest.approx([1.23455, -1.23455], abs=1e-5)


def test_clip_state_errors_name_the_sequence_file_line(tmp_path):
    from gambol.motion.clip import ClipWriter
    from gambol.sequence import Catalog, load_book
    from gambol.sequence.loader import SequenceError
    from gambol.sim.model import CharacterModel

    cat = Catalog.from_world(CharacterModel("flat", "humanoid"))
    w = ClipWriter(tmp_path / "ref.yaml", ["right_knee", "elbow_of_nobody"], 0.01, 3)
    for _ in range(3):
        w.add(np.zeros(2))
    w.close()
    seq = tmp_path / "s.yaml"
    seq.write_text("sequences:\n  t:\n    states:\n      A:\n        clip: {file: ref.yaml}\n")
    with pytest.raises(SequenceError, match=rf"{seq}:5: .*elbow_of_nobody"):
        load_book([seq], cat)
    seq.write_text("sequences:\n  t:\n    states:\n      A:\n        clip: {file: missing.yaml}\n")
    with pytest.raises(SequenceError, match=rf"{seq}:5: .*cannot read the clip"):
        load_book([seq], cat)


def test_clip_state_streams_the_reference_every_tick(tmp_path):
    """In process: a state with `clip:` sends the clip's angle of the moment each tick (lead off)."""
    from gambol.motion.clip import ClipWriter
    from gambol.sequence import Catalog, Sequencer, load_book
    from gambol.sim.harness import Harness
    from gambol.sim.world import World

    n = 101
    w = ClipWriter(tmp_path / "ref.yaml", ["right_elbow"], 0.01, n)
    for i in range(n):
        w.add(np.array([math.radians(90.0 * i / (n - 1))]))
    w.close()
    seq = tmp_path / "s.yaml"
    seq.write_text("sequences:\n  t:\n    states:\n      A:\n        clip: {file: ref.yaml}\n        blend: 0\n"
                   "        transitions: [{after: 1.0, to: B}]\n      B: {stop: true}\n")
    world = World("flat")
    cat = Catalog.from_world(world)
    s = Sequencer(load_book([seq], cat), cat)
    h = Harness(world, [("sequencer", s)])
    j = world.joint_names.index("right_elbow")
    seen = []
    for _ in range(60):
        st = h.tick()
        seen.append((st["time"], math.degrees(st["target"][j])))
    # the applied target rises with the clip (90 deg over 1 s): about 9 deg per 0.1 s after the first ticks
    t0, a0 = seen[10]
    t1, a1 = seen[50]
    assert (a1 - a0) / (t1 - t0) == pytest.approx(90.0, rel=0.05), seen[::10]


@pytest.mark.parametrize("kind", ["capsule", "box", "sphere", "cylinder"])
def test_glb_meshes_face_outward(kind):
    """Every triangle of a geom's mesh winds counter-clockwise seen from outside (its normal points away from the
    geom's centre), as glTF requires: a viewer culls or shades the rest as the inside."""
    from gambol.motion.gltf import geom_mesh
    from gambol.motion.skeleton import Geom

    size = np.array([0.1, 0.2, 0.05]) if kind == "box" else np.array([0.05, 0.15, 0.0])
    g = Geom("g", kind, size, np.zeros(3), np.array([1.0, 0, 0, 0]), np.ones(4))
    p, nrm, tri = geom_mesh(g)
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    face = np.cross(b - a, c - a)
    area = np.linalg.norm(face, axis=1)
    ok = area > 1e-12                                  # degenerate triangles at the poles have no side
    centre = (a + b + c)[ok] / 3
    assert np.all(np.einsum("ij,ij->i", face[ok], centre) > 0)
    assert np.all(np.einsum("ij,ij->i", face[ok], nrm[tri[ok, 0]]) > 0)   # the normals agree with the winding
