"""Fuzz: hundreds of seeded, mutated launch, pose, sequence and mapping files through the real loaders.

Every file is either accepted or refused with the loader's own error (never another exception: that would be a
traceback for the user), whose message names the file and, where the file still parses as YAML, a line.
A few go through the real `gambol launch` command as well (tests/test_launch_validation.py holds the cases
of issue 17 item 5 one by one)."""

from __future__ import annotations

import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import launchfile, yamlio
from tests.fuzzfiles import mutate

ROOT = Path(__file__).resolve().parents[1]
POSES = ROOT / "gambol" / "assets" / "characters" / "humanoid" / "poses"
# launch files whose validation runs in this process (no C++ build, no settling World per sequencer check)
LAUNCH_SEEDS = ["stand", "balance", "fall", "hold", "chatter", "dunk", "block"]
POSE_SEEDS = ["library", "moves", "walk", "block"]
SEQUENCE_SEEDS = ["walk2d", "moves", "block"]
MAPPING_SEEDS = [ROOT / "gambol" / "assets" / "input" / "default.yaml"]
PER_KIND = {"launch": 70, "pose": 60, "sequence": 50, "mapping": 50}


@pytest.fixture(scope="module")
def world():
    from gambol.sim.world import World

    return World("flat", "humanoid", settle=0.0)


def _parses(data: bytes, name: str) -> bool:
    try:
        yamlio.loads(data.decode("utf-8"), name)
    except (UnicodeDecodeError, yamlio.YamlError):
        return False
    return True


def _check_error(message: str, path: Path, data: bytes) -> list[str]:
    """What is wrong with an error message for the mutated file ``path`` (empty: nothing)."""
    problems = []
    if str(path) not in message:
        problems.append("does not name the file")
    elif _parses(data, str(path)) and not re.search(re.escape(str(path)) + r":[1-9]\d*\b", message):
        problems.append("names no line although the file parses")
    if "Traceback" in message:
        problems.append("holds a traceback")
    return problems


def _run_cases(kind: str, seeds: list[tuple[str, str]], tmp: Path, load, expected: tuple[type, ...],
               seed: int) -> tuple[int, int]:
    """Mutate the seed texts PER_KIND[kind] times, load each; return (refused, accepted)."""
    rng = random.Random(seed)
    refused = accepted = 0
    failures = []
    for i in range(PER_KIND[kind]):
        stem, text = seeds[i % len(seeds)]
        op, data = mutate(rng, text)
        path = tmp / f"{kind}{i:03d}_{stem}.yaml"
        path.write_bytes(data)
        try:
            load(path)
            accepted += 1
        except expected as exc:
            refused += 1
            msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
            for problem in _check_error(msg, path, data):
                failures.append(f"{path.name} ({op}): error {problem}: {msg[:300]}")
        except BaseException as exc:  # noqa: BLE001 - any other exception is the defect being looked for
            failures.append(f"{path.name} ({op}): {type(exc).__name__} (a traceback): {str(exc)[:300]}")
    assert not failures, "\n".join(failures)
    return refused, accepted


def test_fuzz_launch_files(tmp_path: Path) -> None:
    seeds = [(s, launchfile.find_launch_file(s).read_text()) for s in LAUNCH_SEEDS]
    refused, accepted = _run_cases("launch", seeds, tmp_path, launchfile.load, (launchfile.LaunchError,), 17)
    assert refused >= PER_KIND["launch"] // 2, (refused, accepted)  # the mutations are mostly mistakes


def test_fuzz_pose_files(tmp_path: Path, world) -> None:
    from gambol.sim.poses import PoseError, PoseLibrary, UnknownPoseError

    def load(path: Path) -> None:
        lib = PoseLibrary(world.joint_names, world.joints.lo, world.joints.hi, world.mirror)
        if not path.name.endswith("_library.yaml"):  # the other files build on library.yaml's poses
            lib.load_files([POSES / "library.yaml"])
        lib.load_files([path])

    seeds = [(s, (POSES / f"{s}.yaml").read_text()) for s in POSE_SEEDS]
    refused, _ = _run_cases("pose", seeds, tmp_path, load, (PoseError, UnknownPoseError, yamlio.YamlError), 23)
    assert refused >= PER_KIND["pose"] // 2


def test_fuzz_sequence_files(tmp_path: Path, world) -> None:
    from gambol.sequence import Catalog, load_book
    from gambol.sequence.loader import SEQUENCES_DIR, SequenceError

    catalog = Catalog.from_world(world)
    seeds = [(s, (SEQUENCES_DIR / f"{s}.yaml").read_text()) for s in SEQUENCE_SEEDS]
    refused, _ = _run_cases("sequence", seeds, tmp_path, lambda p: load_book([p], catalog),
                            (SequenceError, yamlio.YamlError), 31)
    assert refused >= PER_KIND["sequence"] // 2


def test_fuzz_mapping_files(tmp_path: Path) -> None:
    from gambol.input.mapping import MappingError, load_mapping

    seeds = [(p.stem, p.read_text()) for p in MAPPING_SEEDS]
    refused, _ = _run_cases("mapping", seeds, tmp_path, load_mapping, (MappingError,), 41)
    assert refused >= PER_KIND["mapping"] // 2


def test_fuzz_through_the_cli(tmp_path: Path) -> None:
    """A few mutated launch files through the real command: refused with one line, exit 2, nothing started."""
    rng = random.Random(5)
    text = launchfile.find_launch_file("balance").read_text()
    done = 0
    while done < 6:
        op, data = mutate(rng, text)
        path = tmp_path / f"cli{done}.yaml"
        path.write_bytes(data)
        try:
            launchfile.load(path)
            continue  # harmless mutation: it would run a graph; the in-process tests cover acceptance
        except launchfile.LaunchError:
            pass
        run_dir = tmp_path / f"run{done}"
        out = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(path), "--headless",
                              "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert out.returncode == 2, (op, out.stderr[-2000:])
        assert "Traceback" not in out.stderr and str(path) in out.stderr, (op, out.stderr[-2000:])
        assert len(out.stderr.strip().splitlines()) == 1, (op, out.stderr[-2000:])
        assert not run_dir.exists(), "a run dir was made: something started"
        done += 1
