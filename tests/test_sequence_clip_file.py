"""A sequence state's `clip:` file that is not a clip header (binary, empty, not YAML, a device, a header with
bad fields) is one line naming the sequence file:line and the clip file, never a decoder's bare message or a
traceback; a good clip still loads."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gambol.motion.clip import ClipWriter
from gambol.sequence import Catalog, load_book
from gambol.sequence.loader import SequenceError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cat() -> Catalog:
    from gambol.sim.model import CharacterModel

    return Catalog.from_world(CharacterModel("flat", "humanoid"))


def _seq(tmp_path: Path, clip: str) -> Path:
    seq = tmp_path / "s.yaml"
    # the clip at line 5
    seq.write_text(f"sequences:\n  t:\n    states:\n      A:\n        clip: {clip}\n        stop: true\n")
    return seq


CASES = {
    "binary": (bytes([0x00, 0x10, 0x20, 0xC1, 0xFF]) * 400, "not a clip header (a binary file: byte 0xc1 at 3"),
    "empty": (b"", "an empty file, not a clip header"),
    "not_yaml": (b"format: gambol-clip\njoints: [\n", ":3: not a clip header (not YAML: "),
    "not_a_header": (b"- just\n- a list\n", "not a gambol clip header (format: gambol-clip)"),
    "no_frame_time": (b"format: gambol-clip\nversion: 1\njoints: [right_knee]\ndata: x.npy\n",
                      "`frame_time` must be a number of seconds > 0, got None"),
    "no_data": (b"format: gambol-clip\nversion: 1\njoints: [right_knee]\nframe_time: 0.01\n",
                "`data` must name the clip's .npy file, got None"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_bad_clip_file_names_the_sequence_and_the_clip(tmp_path: Path, cat: Catalog, name: str) -> None:
    data, words = CASES[name]
    clip = tmp_path / f"{name}.yaml"
    clip.write_bytes(data)
    for spec in (str(clip), f"{{file: {clip.name}}}"):    # `clip: FILE` and `clip: {file: FILE}` (relative)
        seq = _seq(tmp_path, spec)
        with pytest.raises(SequenceError) as err:
            load_book([seq], cat)
        msg = str(err.value)
        assert "\n" not in msg, msg
        assert msg.startswith(f"{seq}:5: state 'A': {clip}"), msg
        assert words in msg, msg


def test_a_device_or_a_folder_is_refused_without_reading(tmp_path: Path, cat: Catalog) -> None:
    # /dev/zero would be read for ever; a FIFO would block
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    for clip, words in (("/dev/zero", "not a regular file"), (str(fifo), "not a regular file"),
                        (str(tmp_path), "a folder")):
        with pytest.raises(SequenceError, match=rf"^{_seq(tmp_path, clip)}:5: state 'A': {clip}: .*{words}"):
            load_book([_seq(tmp_path, clip)], cat)


def test_a_good_clip_still_loads(tmp_path: Path, cat: Catalog) -> None:
    w = ClipWriter(tmp_path / "ref.yaml", ["right_knee"], 0.01, 3)
    for i in range(3):
        w.add(np.array([0.1 * i]))
    w.close()
    book = load_book([_seq(tmp_path, "ref.yaml")], cat)
    st = book.sequences["t"].states["A"]
    assert st.clip is not None and st.clip.frames == 3 and st.clip.joints == ["right_knee"]


def test_launch_refuses_a_binary_clip_in_one_line(tmp_path: Path) -> None:
    clip = tmp_path / "binary.yaml"
    clip.write_bytes(bytes(range(128, 256)) * 8)
    seq = _seq(tmp_path, str(clip))
    launch = tmp_path / "sq.yaml"
    launch.write_text(f"""name: sq
duration: 1
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand, seed: 0}}
  - id: sequencer
    node: sequencer
    ends_graph: true
    params: {{sequences: [{seq}], start: t, scene: flat}}
""")
    run_dir = tmp_path / "run"
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(launch), "--headless", "--lockstep",
                          "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert f"{seq}:5: state 'A': {clip}: not a clip header (a binary file" in lines[0], lines[0]
    assert not run_dir.exists()
