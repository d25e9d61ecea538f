"""Without the `media` extra (matplotlib, imageio, imageio-ffmpeg) the commands that draw say which extra they need
in one line, exit code 2: they printed `No module named 'imageio'` with exit code 1 (a wheel user's first try)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_recorder_damage import make_log

ROOT = Path(__file__).resolve().parents[1]
# the library made unimportable as it is on a machine without it (None in sys.modules: ModuleNotFoundError)
RUN = "import sys; sys.modules[{mod!r}] = None; from gambol.cli import main; sys.argv = {argv!r}; sys.exit(main())"


def _without(mod: str, *argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", RUN.format(mod=mod, argv=["gambol", *argv])], capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("noextra") / "run.log"
    make_log(path, seconds=0.3)
    return path


@pytest.mark.parametrize("mod,args,words", [
    ("imageio_ffmpeg", ["render", "{log}", "--out", "{tmp}/x.mp4"], "gambol render needs imageio_ffmpeg"),
    ("matplotlib", ["plot", "{log}", "--out", "{tmp}/x.png"], "gambol plot needs matplotlib"),
    ("imageio", ["pose", "snapshot", "Stand", "--out", "{tmp}/x.png"], "gambol pose snapshot needs imageio"),
], ids=["render", "plot", "snapshot"])
def test_a_missing_media_library_is_one_line_naming_the_extra(log: Path, tmp_path: Path, mod: str, args: list[str],
                                                              words: str) -> None:
    r = _without(mod, *[a.format(log=log, tmp=tmp_path) for a in args])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1 and words in lines[0] and "pip install 'gambol[media]'" in lines[0], r.stderr
