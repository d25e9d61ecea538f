"""Motion out and in, used carelessly or with hostile files: `gambol export` / `render` / `plot` of logs that are
FIFOs, folders, broken part way or the output itself, and `gambol mocap import` of BVH files with a byte-order
mark, old Mac line ends, UTF-16 text, absurd frame times, a million joints, or maps driving a joint twice.
Each refusal is one line naming the file (and line), exit 2; nothing is left half-written; an earlier output
stays as it was. The exports of a recorded walk are checked as a glTF loader checks them."""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
from pathlib import Path

import msgpack
import numpy as np
import pytest
from conftest import ROOT, Launched, tempfile_short

from gambol.motion.bvh import BvhError, read_bvh
from gambol.motion.mocap import MapError, import_clip
from gambol.recording import LogError, LogReader, LogWriter

TIMEOUT = 120


def gambol(*args: str, cwd: Path = ROOT, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=env)


def refused(res: subprocess.CompletedProcess, *words: str) -> str:
    # (the progress lines of the frames done before it, `export bvh [###   ] 4/31 frames`, are not the error)
    err = "\n".join(ln for ln in res.stderr.strip().splitlines() if " frames " not in ln or "] " not in ln)
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in err and "Warning" not in err, err[-2000:]
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.fixture(scope="module")
def walk_log():
    """A 1 s lockstep recording of walk2d."""
    base = Path(tempfile_short())
    log = base / "walk.log"
    run = Launched(["walk2d", "--headless", "--lockstep", "--duration", "1", "--record", str(log)], base / "run")
    try:
        assert run.wait(TIMEOUT) == 0, run.output()
        yield log
    finally:
        run.stop()
        shutil.rmtree(base, ignore_errors=True)


def forge(src: Path, dst: Path, change, t0: float = 0.5, t1: float = 0.6) -> Path:
    """A copy of the log whose State records stamped in [t0, t1] went through ``change`` (crc recomputed)."""
    with LogReader(src) as r:
        w = LogWriter(dst, r.header)
        for rec in r.records():
            p = rec.payload
            if rec.topic == "state" and t0 <= rec.stamp <= t1:
                p = msgpack.packb(change(msgpack.unpackb(p, raw=False)))
            w.write(rec.topic, p, rec.stamp, rec.wall)
        w.close()
    return dst


def _short_pos(m):
    m["body_pos"] = m["body_pos"][:5]
    return m


def _zero_quat(m):
    m["body_quat"] = bytes(len(m["body_quat"]))
    return m


def _no_pelvis(m):
    m["body_names"] = ["X"] * len(m["body_names"])
    return m


def _listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


# -- logs that are not files ------------------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", [["export", "--out", "o.bvh"], ["render", "--out", "o.mp4"],
                                 ["plot", "--out", "o.png"]])
def test_a_fifo_a_folder_or_no_file_as_the_log_is_one_line_not_a_hang(tmp_path, cmd):
    os.mkfifo(tmp_path / "fifo.log")
    (tmp_path / "dir.log").mkdir()
    refused(gambol(cmd[0], "fifo.log", *cmd[1:], cwd=tmp_path, timeout=60), "fifo.log: not a gambol log (not a regular")
    refused(gambol(cmd[0], "dir.log", *cmd[1:], cwd=tmp_path), "dir.log: not a gambol log (a folder)")
    refused(gambol(cmd[0], "nosuch.log", *cmd[1:], cwd=tmp_path), "nosuch.log: cannot read the log: No such file")
    with pytest.raises(LogError, match="a folder"):
        LogReader(tmp_path / "dir.log")
    assert _listing(tmp_path) == ["dir.log", "fifo.log"]


# -- an export that fails part way ------------------------------------------------------------------------------
@pytest.mark.parametrize("change, fmt, words", [
    (_short_pos, "bvh", ["the State at t = 0.500 s", "does not decode", "body_pos"]),
    (_short_pos, "glb", ["the State at t = 0.500 s", "does not decode"]),
    (_zero_quat, "bvh", ["the State of the frame at t = 0.500 s", "'Pelvis' has a zero quaternion"]),
    (_zero_quat, "glb", ["'Pelvis' has a zero quaternion"]),
    (_no_pelvis, "glb", ["the State of the frame at t = 0.500 s", "no body 'Pelvis'"]),
])
def test_an_export_failing_part_way_names_the_log_and_keeps_the_earlier_file(walk_log, tmp_path, change, fmt, words):
    bad = forge(walk_log, tmp_path / "bad.log", change)
    out = tmp_path / "o" / f"run.{fmt}"
    out.parent.mkdir()
    out.write_bytes(b"an earlier export")
    err = refused(gambol("export", str(bad), "--out", str(out)), *words)
    assert err.startswith(f"gambol export: {bad}: "), err
    assert out.read_bytes() == b"an earlier export"
    assert _listing(out.parent) == [f"run.{fmt}"]  # no half-written hidden file either


def test_an_rrd_export_refuses_a_state_without_the_bones_as_the_others_do(walk_log, tmp_path):
    pytest.importorskip("rerun")
    bad = forge(walk_log, tmp_path / "bad.log", _no_pelvis)
    refused(gambol("export", str(bad), "--out", str(tmp_path / "o.rrd")), f"{bad}: ", "no body 'Pelvis'")
    assert _listing(tmp_path) == ["bad.log"]


def test_render_and_plot_failing_part_way_name_the_log_and_leave_nothing(walk_log, tmp_path):
    bad = forge(walk_log, tmp_path / "bad.log", _short_pos)
    refused(gambol("render", str(bad), "--out", str(tmp_path / "v.mp4"), "--width", "32", "--height", "32",
                   "--fps", "10", "--quiet"), f"{bad}: the State at t = 0.500 s", "does not decode")
    refused(gambol("plot", str(bad), "--out", str(tmp_path / "p.png")), f"{bad}: the 'state' record at t = 0.500 s")
    assert _listing(tmp_path) == ["bad.log"]


# -- the output: never the log itself, never a FIFO -------------------------------------------------------------
@pytest.mark.parametrize("cmd, ext", [("export", ".glb"), ("export", ".bvh"), ("render", ".mp4"), ("plot", ".png")])
def test_the_output_is_never_the_log_it_is_made_from(walk_log, tmp_path, cmd, ext):
    log = tmp_path / f"run{ext}"
    shutil.copy(walk_log, log)
    (tmp_path / f"link{ext}").symlink_to(log.name)
    before = log.read_bytes()
    for out in (log.name, f"link{ext}"):
        refused(gambol(cmd, log.name, "--out", out, cwd=tmp_path), f"--out {out}: is the log")
    assert log.read_bytes() == before
    assert _listing(tmp_path) == sorted([log.name, f"link{ext}"])


def test_an_export_onto_a_fifo_is_refused_not_a_hang(walk_log, tmp_path):
    os.mkfifo(tmp_path / "o.bvh")
    refused(gambol("export", str(walk_log), "--out", "o.bvh", cwd=tmp_path, timeout=60),
            "--out o.bvh: exists and is not a regular file")


def test_an_export_replaces_an_earlier_one_whole(walk_log, tmp_path):
    out = tmp_path / "run.bvh"
    out.write_text("old\n" * 100000)
    res = gambol("export", str(walk_log), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert read_bvh(out).n_frames == 31 and _listing(tmp_path) == ["run.bvh"]


# -- what a tool reads: the exported files ------------------------------------------------------------------------
_SIZE = {5123: 2, 5125: 4, 5126: 4}
_NCOMP = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}
_DTYPE = {5123: np.uint16, 5125: np.uint32, 5126: np.float32}


def check_glb(path: Path) -> dict:
    """A glTF loader's checks: the chunks, every accessor inside its view and buffer, finite values, min/max,
    indices inside their vertices, unit quaternions, one parent per node, animation times increasing."""
    b = path.read_bytes()
    magic, version, total = struct.unpack_from("<4sII", b)
    assert (magic, version, total) == (b"glTF", 2, len(b))
    jlen, jtype = struct.unpack_from("<I4s", b, 12)
    assert jtype == b"JSON" and jlen % 4 == 0
    doc = json.loads(b[20:20 + jlen])
    blen, btype = struct.unpack_from("<I4s", b, 20 + jlen)
    assert btype == b"BIN\x00" and blen % 4 == 0 and 28 + jlen + blen == len(b)
    binb = b[28 + jlen:]
    assert doc["buffers"][0]["byteLength"] == blen
    arrays = []
    for a in doc["accessors"]:
        v = doc["bufferViews"][a["bufferView"]]
        size = a["count"] * _NCOMP[a["type"]] * _SIZE[a["componentType"]]
        assert a["count"] >= 1 and size <= v["byteLength"] and v["byteOffset"] + v["byteLength"] <= blen
        assert v["byteOffset"] % _SIZE[a["componentType"]] == 0
        arr = np.frombuffer(binb, _DTYPE[a["componentType"]], a["count"] * _NCOMP[a["type"]],
                            v["byteOffset"]).reshape(a["count"], -1)
        assert np.isfinite(arr).all()
        if "min" in a:
            assert np.allclose(arr.min(0), a["min"]) and np.allclose(arr.max(0), a["max"])
        arrays.append(arr)
    for m in doc["meshes"]:
        for p in m["primitives"]:
            assert arrays[p["indices"]].max() < doc["accessors"][p["attributes"]["POSITION"]]["count"]
            assert "min" in doc["accessors"][p["attributes"]["POSITION"]]
    parents: dict[int, int] = {}
    for i, n in enumerate(doc["nodes"]):
        for c in n.get("children", []):
            assert c not in parents and c < len(doc["nodes"])
            parents[c] = i
    roots = doc["scenes"][doc["scene"]]["nodes"]
    assert not set(roots) & set(parents) and len(roots) + len(parents) == len(doc["nodes"])
    (anim,) = doc["animations"]
    for s in anim["samplers"]:
        t = arrays[s["input"]][:, 0]
        assert (np.diff(t) > 0).all() and len(arrays[s["output"]]) == len(t)
    for c in anim["channels"]:
        if c["target"]["path"] == "rotation":
            q = arrays[anim["samplers"][c["sampler"]]["output"]]
            assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    return {"doc": doc, "times": arrays[anim["samplers"][0]["input"]][:, 0]}


def test_exports_of_a_recorded_walk_are_what_tools_read(walk_log, tmp_path):
    for ext in ("glb", "bvh"):   # (the .bvh last: its summary is read below)
        res = gambol("export", str(walk_log), "--out", str(tmp_path / f"w.{ext}"), "--fps", "25", "--json")
        assert res.returncode == 0, res.stderr
    bvh_info = json.loads(res.stdout)
    assert bvh_info["max_offset_error_mm"] < 0.01 and "note" not in res.stderr   # the humanoid's BVH is exact
    info = bvh_info
    g = check_glb(tmp_path / "w.glb")
    span = info["sim_span"][1] - info["sim_span"][0]
    assert len(g["times"]) == info["frames"] and g["times"][-1] == pytest.approx(span, abs=1e-6)
    assert np.allclose(np.diff(g["times"]), 1 / 25, atol=1e-6)
    clip = read_bvh(tmp_path / "w.bvh")
    assert clip.n_frames == info["frames"] == sum(1 for _ in clip.frames())
    assert clip.frame_time == pytest.approx(1 / 25) and clip.duration == pytest.approx(span, abs=1e-6)
    assert [n["name"] for n in g["doc"]["nodes"]][:len(clip.joints)] == clip.names


# -- BVH text as other tools write it -------------------------------------------------------------------------------
CLIP = """HIERARCHY
ROOT Pelvis
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT RightThigh
  {
    OFFSET 0 -0.06 0.09
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0.97 0 0 0 0 0 0 10
0 0.97 0 0 0 0 0 0 12
0 0.97 0 0 0 0 0 0 14
"""


def _frames(p: Path) -> list[list[float]]:
    return [list(v) for v in read_bvh(p).frames()]


@pytest.mark.parametrize("name, data", [
    ("bom", b"\xef\xbb\xbf" + CLIP.encode()),
    ("crlf", CLIP.replace("\n", "\r\n").encode()),
    ("cr", CLIP.replace("\n", "\r").encode()),          # old Mac files
    ("tabs", CLIP.replace("  ", "\t").replace(" ", "\t").encode()),
])
def test_bvh_with_a_bom_or_other_line_ends_reads_as_plain_text(tmp_path, name, data):
    plain = tmp_path / "plain.bvh"
    plain.write_text(CLIP)
    p = tmp_path / f"{name}.bvh"
    p.write_bytes(data)
    clip = read_bvh(p)
    assert clip.names == ["Pelvis", "RightThigh"] and clip.n_frames == 3
    assert _frames(p) == _frames(plain)


@pytest.mark.parametrize("text, line, words", [
    (CLIP.replace("Frame Time: 0.0333333", "Frame Time: 1e300"), 18, "the frame time 1e+300 s is not a clip's"),
    (CLIP.replace("Frame Time: 0.0333333", "Frame Time: 1e-300"), 18, "the frame time 1e-300 s is not a clip's"),
])
def test_an_absurd_frame_time_is_refused_on_its_line(tmp_path, text, line, words):
    p = tmp_path / "c.bvh"
    p.write_text(text)
    with pytest.raises(BvhError) as e:
        read_bvh(p)
    assert str(e.value).startswith(f"{p}:{line}: ") and words in str(e.value), str(e.value)


def test_utf16_text_is_named_as_such(tmp_path):
    p = tmp_path / "c.bvh"
    p.write_bytes(CLIP.encode("utf-16"))
    with pytest.raises(BvhError, match=r"c\.bvh:1: UTF-16 text"):
        read_bvh(p)


def test_a_million_joints_are_refused_at_once(tmp_path):
    p = tmp_path / "wide.bvh"
    with open(p, "w") as fh:
        fh.write("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
                 "Yrotation\n")
        for i in range(1_000_000):
            fh.write(f"JOINT J{i}\n{{\nOFFSET 0 0.1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}}\n")
        fh.write("}\nMOTION\nFrames: 0\nFrame Time: 0.01\n")
    with pytest.raises(BvhError, match=r"wide\.bvh:50001: more than 10000 joints"):
        read_bvh(p)


def test_a_fifo_or_a_folder_as_the_clip_is_refused_not_a_hang(tmp_path):
    os.mkfifo(tmp_path / "f.bvh")
    (tmp_path / "d.bvh").mkdir()
    refused(gambol("mocap", "import", "f.bvh", "--character", "humanoid", "--out", "mo", cwd=tmp_path, timeout=60),
            "f.bvh: not a BVH file (not a regular file)")
    refused(gambol("mocap", "import", "d.bvh", "--character", "humanoid", "--out", "mo", cwd=tmp_path),
            "d.bvh: not a BVH file (a folder)")
    assert not (tmp_path / "mo").exists()


# -- the import's map and its --out -----------------------------------------------------------------------------------
@pytest.mark.parametrize("joints, line, words", [
    ("  RightThigh:\n    joints:\n      right_knee: {axis: y}\n  Pelvis:\n    joints:\n      right_knee: {axis: x}\n",
     8, "joint 'right_knee' is already driven by clip joint 'RightThigh'"),
    ("  RightThigh: RightThigh\n  Pelvis:\n    joints:\n      right_hip_y: {axis: y}\n",
     6, "joint 'right_hip_y' is already driven by clip joint 'RightThigh'"),
])
def test_a_map_driving_one_joint_from_two_clip_joints_is_refused(tmp_path, joints, line, words):
    clip = tmp_path / "c.bvh"
    clip.write_text(CLIP)
    m = tmp_path / "map.yaml"
    m.write_text("root: Pelvis\njoints:\n" + joints)
    with pytest.raises(MapError) as e:
        import_clip(clip, tmp_path / "mo", map_path=m)
    assert str(e.value).startswith(f"{m}:{line}: ") and words in str(e.value), str(e.value)
    assert not (tmp_path / "mo").exists()


def test_an_out_that_is_a_file_is_named(tmp_path):
    clip = tmp_path / "c.bvh"
    clip.write_text(CLIP)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ValueError) as e:
        import_clip(clip, tmp_path / "afile")
    assert str(e.value) == f"--out {tmp_path / 'afile'}: is a file, not a folder"
    with pytest.raises(ValueError) as e:
        import_clip(clip, tmp_path / "afile" / "sub")
    assert str(e.value) == f"--out {tmp_path / 'afile' / 'sub'}: {tmp_path / 'afile'} is a file, not a folder"


# -- where the output goes -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("cmd, ext", [("export", ".bvh"), ("render", ".mp4"), ("plot", ".png")])
def test_an_output_folder_that_is_a_file_or_unwritable_is_one_line(walk_log, tmp_path, cmd, ext):
    (tmp_path / "afile").write_text("x")
    extra = ["--width", "32", "--height", "32", "--quiet"] if cmd == "render" else []
    refused(gambol(cmd, str(walk_log), "--out", f"afile/sub/o{ext}", *extra, cwd=tmp_path),
            f"--out afile/sub/o{ext}: afile is a file, not a folder")
    refused(gambol(cmd, str(walk_log), "--out", f"/proc/o{ext}", *extra, cwd=tmp_path),
            f"--out /proc/o{ext}: cannot write it")   # (not ffmpeg's output and a broken pipe)
    assert _listing(tmp_path) == ["afile"]


def test_a_span_with_no_states_says_which_and_makes_no_folder(walk_log, tmp_path):
    refused(gambol("export", str(walk_log), "--out", "new/o.bvh", "--to", "-1", cwd=tmp_path),
            "no state messages from 'sim' up to -1 s")
    refused(gambol("export", str(walk_log), "--out", "new/o.bvh", "--from", "50", cwd=tmp_path),
            "no state messages from 'sim' from 50 s on")
    assert _listing(tmp_path) == []


def forge_header(src: Path, dst: Path, **params) -> Path:
    with LogReader(src) as r:
        h = r.header
        h["nodes"]["sim"]["params"].update(params)
        w = LogWriter(dst, h)
        for rec in r.records():
            w.write(rec.topic, rec.payload, rec.stamp, rec.wall)
        w.close()
    return dst


@pytest.mark.parametrize("params, words", [
    ({"character": "/nonexistent/c.xml"}, ["cannot rebuild the", "character file not found: /nonexistent/c.xml"]),
    ({"physics_rate": 0}, ["the log header's physics_rate of sim is '0', not a rate > 0"]),
    ({"physics_rate": "abc"}, ["the log header's physics_rate of sim is 'abc', not a rate > 0"]),
])
@pytest.mark.parametrize("cmd", [["export", "--out", "o.glb"], ["render", "--out", "o.mp4", "--quiet"]])
def test_a_header_whose_character_cannot_be_rebuilt_names_the_log(walk_log, tmp_path, params, words, cmd):
    bad = forge_header(walk_log, tmp_path / "h.log", **params)
    err = refused(gambol(cmd[0], "h.log", *cmd[1:], cwd=tmp_path), *words)
    assert err.startswith(f"gambol {cmd[0]}: h.log: "), err
    assert _listing(tmp_path) == [bad.name]


# -- clip names that YAML would misread --------------------------------------------------------------------------------
@pytest.mark.parametrize("stem", ["a: b #1", "[x]", "yes", "%pct"])
def test_an_import_of_a_clip_named_like_yaml_syntax_writes_files_that_read_back(tmp_path, stem):
    import yaml

    clip = tmp_path / f"{stem}.bvh"
    clip.write_text(CLIP)
    info = import_clip(clip, tmp_path / "mo")
    launch = yaml.safe_load(Path(info["launch"]).read_text())
    seq = yaml.safe_load(Path(info["sequence_file"]).read_text())
    assert launch["name"] == stem and stem in launch["description"]
    assert launch["nodes"][1]["params"]["sequences"] == [str(Path(info["sequence_file"]).resolve())]
    assert stem in seq["doc"] and seq["sequences"]["track"]["states"]["Track"]["clip"]["file"] == f"{stem}_ref.yaml"
    if stem == "a: b #1":   # and the graph runs it
        res = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", info["launch"], "--headless", "--lockstep",
                              "--duration", "0.2", "--quiet"], capture_output=True, text=True, cwd=tmp_path,
                             timeout=TIMEOUT, env={**os.environ, "MUJOCO_GL": "egl"})
        assert res.returncode == 0, res.stderr[-2000:]


def test_an_edited_import_of_a_clip_with_a_dot_in_its_name_is_kept(tmp_path):
    clip = tmp_path / "walk.v2.bvh"
    clip.write_text(CLIP)
    info = import_clip(clip, tmp_path / "mo")
    seq = Path(info["sequence_file"])
    assert seq.name == "walk.v2.yaml"
    seq.write_text(seq.read_text() + "# my edit\n")
    with pytest.raises(ValueError, match=r"walk\.v2\.yaml: changed since gambol mocap import wrote it"):
        import_clip(clip, tmp_path / "mo")
    assert seq.read_text().endswith("# my edit\n")


def test_a_bvh_that_cannot_place_every_body_says_how_far_off(tmp_path):
    """dm_humanoid's knees and ankles hinge away from their body's origin: a BVH joint's fixed offset puts
    those bodies millimetres off (the .glb is exact), which the export says instead of hiding."""
    base = Path(tempfile_short())
    log = base / "dm.log"
    run = Launched(["dm_humanoid", "--headless", "--lockstep", "--duration", "0.5", "--record", str(log)],
                   base / "run")
    try:
        assert run.wait(TIMEOUT) == 0, run.output()
        res = gambol("export", str(log), "--out", str(tmp_path / "dm.bvh"), "--json")
        assert res.returncode == 0, res.stderr
        info = json.loads(res.stdout)
        assert 0.1 < info["max_offset_error_mm"] < 50
        note = [ln for ln in res.stderr.splitlines() if "note:" in ln]
        assert len(note) == 1 and f"up to {info['max_offset_error_mm']:.1f} mm" in note[0], res.stderr
        assert "dm_humanoid's hinges are not all at their body's origin" in note[0]
    finally:
        run.stop()
        shutil.rmtree(base, ignore_errors=True)


def test_ctrl_c_during_an_export_keeps_the_earlier_file_and_leaves_no_part(walk_log, tmp_path):
    out = tmp_path / "run.bvh"
    out.write_text("an earlier export\n")
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            f"sys.argv = ['gambol', 'export', {str(walk_log)!r}, '--out', {str(out)!r}, '--fps', '1000']; "
            "runpy.run_module('gambol.cli', run_name='__main__')")
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        for line in proc.stderr:   # the first progress line: frame 1 of 1001 is done, the file is open
            if "export bvh [" in line:
                break
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(TIMEOUT) == 130, rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "gambol export: interrupted" in rest and "Traceback" not in rest, rest
    assert out.read_text() == "an earlier export\n" and _listing(tmp_path) == ["run.bvh"]
