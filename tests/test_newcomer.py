"""The scripted newcomer (issue 19): a clone, a fresh venv, the README's first command as written, then 30 s
of the playground with no pad and no screen. The attract mode must show its tour in the report (a walk, a
punch, a score, a fall and a get-up) and the character must stand at the end.

The command is parsed out of README.md (the first ```bash block), so the README and this test cannot drift;
the only change is arguments appended to its final `gambol launch play` (headless, lockstep so the outcome
does not depend on the machine's load, 30 s, a report). It clones the committed HEAD of this checkout and
needs network (or a pip cache) for the venv: minutes. Deselect with `-m 'not newcomer'`; .ci/run runs it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIM_SECONDS = 30
PLAY_TAIL = "gambol launch play"


def readme_first_command(readme: Path) -> str:
    """The README's first bash block: one line, the set-up and the playground."""
    blocks = re.findall(r"```bash\n(.*?)```", readme.read_text(), flags=re.S)
    assert blocks, f"{readme}: no ```bash block"
    lines = [ln for ln in blocks[0].strip().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(lines) == 1, f"{readme}: the first command is meant to be one line to paste, got {lines}"
    return lines[0].strip()


def test_readme_first_command_sets_up_a_venv_and_ends_with_the_playground() -> None:
    cmd = readme_first_command(ROOT / "README.md")
    assert cmd.endswith(PLAY_TAIL), cmd
    assert "venv" in cmd and "pip install" in cmd, cmd  # no bare pip: Debian 12 refuses it outside a venv


@pytest.mark.newcomer
def test_newcomer_clone_venv_readme_command_and_the_attract_mode(tmp_path: Path) -> None:
    git = shutil.which("git")
    assert git, "git is needed to clone the checkout (apt-get install git)"
    holder = tmp_path / "x"
    holder.mkdir()
    clone = holder / "gambol"
    subprocess.run([git, "clone", "--quiet", str(ROOT), str(clone)], check=True, timeout=300)
    cmd = readme_first_command(clone / "README.md")
    assert cmd.endswith(PLAY_TAIL), cmd
    report = tmp_path / "newcomer.json"
    run_dir = Path(tempfile.mkdtemp(prefix="gbn", dir="/tmp")) / "r"  # short: ipc:// socket paths
    full = (f"{cmd} --headless --lockstep --duration {SIM_SECONDS} --report {report} --run-dir {run_dir} --quiet")
    # A newcomer's shell: not inside this test's venv, no display, no pad.
    here = str(Path(sys.executable).parent)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "DISPLAY")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p and p != here)
    env.update(MUJOCO_GL=env.get("MUJOCO_GL", "egl"), SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    try:
        out = subprocess.run(["bash", "-c", full], cwd=clone, env=env, capture_output=True, text=True,
                             timeout=2400)
    finally:
        shutil.rmtree(run_dir.parent, ignore_errors=True)
    tail = (out.stdout + out.stderr)[-6000:]
    assert out.returncode == 0, f"`{full}` failed (exit {out.returncode}):\n{tail}"
    rep = json.loads(report.read_text())
    assert rep["sim_time"] >= SIM_SECONDS - 0.02, rep["sim_time"]
    assert all(n["status"] in ("exited", "stopped") for n in rep["nodes"].values()), rep["nodes"]
    events = rep["events"]
    steps = [e.get("step") for e in events if e["kind"] == "controller" and e.get("what") == "attract"]
    assert "walk" in steps and "punch" in steps, f"attract steps seen: {steps}\n{tail}"
    assert any(e["kind"] == "score" for e in events), "no score in the attract mode's 30 s"
    assert any(e["kind"] == "fall" for e in events), "no fall in the attract mode's 30 s"
    assert any(e["kind"] == "controller" and e.get("what") == "getup_done" for e in events), "no get-up"
    assert rep["bodies"]["Pelvis"][2] > 0.9 * rep["measurements"]["standing_height"], rep["bodies"]["Pelvis"]
