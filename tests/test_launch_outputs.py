"""What `gambol launch` writes (--record, --report, --export) may not replace someone's file: the launch file it
reads, a file that is not an earlier run's log or report, the log itself; refused before the run, in one line
naming the option (exit 2). An earlier run's log and report are written over, as before."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from test_cli_hostile_inputs import gambol, refused

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def stand(tmp_path: Path) -> Path:
    path = tmp_path / "stand.yaml"
    shutil.copy(ROOT / "launch" / "stand.yaml", path)
    return path


def _launch(stand: Path, *args: str):
    return gambol("launch", str(stand), "--headless", "--lockstep", "--duration", "0.2", "--quiet", *args,
                  cwd=stand.parent)


@pytest.mark.parametrize("option", ["--record", "--report"])
def test_the_launch_file_is_not_an_output(stand: Path, option: str) -> None:
    before = stand.read_bytes()
    refused(_launch(stand, option, "stand.yaml"), option, "which this run reads")
    assert stand.read_bytes() == before


@pytest.mark.parametrize(("option", "kind"), [("--record", "log"), ("--report", "report")])
def test_someone_elses_file_is_not_written_over(stand: Path, option: str, kind: str) -> None:
    notes = stand.parent / "notes.txt"
    notes.write_text("my notes, not a run's\n")
    refused(_launch(stand, option, str(notes)), option, f"is not a gambol {kind}")
    assert notes.read_text() == "my notes, not a run's\n"


def test_an_earlier_runs_log_and_report_are_written_over(stand: Path) -> None:
    for _ in range(2):
        res = _launch(stand, "--record", "run.log", "--report", "run.json")
        assert res.returncode == 0, res.stderr[-2000:]
    assert (stand.parent / "run.log").stat().st_size > 0 and (stand.parent / "run.json").read_text().startswith("{")


@pytest.mark.parametrize(("exports", "words"), [
    (["run.fbx"], ("--export run.fbx", ".bvh, .glb, .rrd")),
    (["a.bvh", "./a.bvh"], ("--export ./a.bvh", "named twice")),
    (["stand.yaml"], ("--export stand.yaml", "by the file's ending")),
])
def test_exports_are_checked_before_the_run(stand: Path, exports: list[str], words: tuple[str, ...]) -> None:
    res = _launch(stand, "--record", "run.log", "--export", *exports)
    refused(res, *words)
    assert not (stand.parent / "run.log").exists()  # nothing ran
