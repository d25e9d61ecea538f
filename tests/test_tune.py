"""gambol tune: safe objectives, params refused outside their declarations, params files, a real small tune."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import launchfile
from gambol.batch.expr import Expr, ExprError

ROOT = Path(__file__).resolve().parents[1]
REPORT = {"measurements": {"falls": 0, "min_root_height": 0.9, "halted": False},
          "bodies": {"Torso": [0.1, 0.2, 1.3]}, "name": "stand"}


def gambol(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("text, value", [
    ("measurements.falls == 0", 1.0),
    ("measurements.min_root_height * 2 - 1", 0.8),
    ("min(measurements.min_root_height, 0.5) + max(1, 2)", 2.5),
    ("(measurements.falls == 0) * 100 + bodies['Torso'][2]", 101.3),
    ("0 < measurements.min_root_height < 0.5 or not measurements.halted", 1.0),
    ("-abs(bodies['Torso'][0] - 0.3)", -0.2),
])
def test_objective_evaluates(text, value):
    assert Expr(text)(REPORT) == pytest.approx(value)


@pytest.mark.parametrize("text, words", [
    ("__import__('os').system('true')", "this call"),
    ("open('/etc/passwd')", "this call"),
    ("measurements.falls.bit_length()", "this call"),
    ("'a' + 'b'", "constant 'a'"),
    ("lambda: 1", "Lambda"),
    ("[x for x in y]", "ListComp"),
    ("min", "'min'"),
    ("1 +", "not an expression"),
])
def test_objective_refuses_code(text, words):
    with pytest.raises(ExprError, match=words):
        Expr(text)


def test_objective_names_a_missing_field():
    with pytest.raises(ExprError, match="no field 'measurements.fals'"):
        Expr("measurements.fals == 0")(REPORT)
    with pytest.raises(ExprError, match="'name' is str"):
        Expr("name + 1")(REPORT)


@pytest.mark.parametrize("param, words", [
    ("sim.nosuch=0..1", "node 'sim' declares no param 'nosuch'"),
    ("sim.ks_global=-1..2", "LO -1 is below sim.ks_global's declared minimum 0"),
    ("sim.scene=0..1", "sim.scene is a str param"),
    ("ghost.x=0..1", "no node 'ghost'"),
    ("sim.ks_global=2..1", "LO < HI"),
    ("sim.ks_global=1", "NODE.PARAM=LO..HI"),
])
def test_tune_refuses_params_outside_their_declaration(param, words, tmp_path):
    r = gambol("tune", "stand", "--param", param, "--objective", "measurements.falls == 0", "--duration", "1",
               "--out", str(tmp_path / "t"))
    assert r.returncode == 2, r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_tune_refuses_a_declared_maximum(tmp_path):
    r = gambol("tune", "balance", "--param", "balance.hip_max_deg=10..90", "--objective", "measurements.falls",
               "--duration", "1", "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "HI 90 is above balance.hip_max_deg's declared maximum 60" in r.stderr


def _launch_with(tmp_path: Path, params_text: str, name: str = "tuned.params.yaml") -> Path:
    (tmp_path / name).write_text(params_text)
    text = (ROOT / "launch" / "stand.yaml").read_text() + f"params_files: [{name}]\n"
    (tmp_path / "stand_tuned.yaml").write_text(text)
    return tmp_path / "stand_tuned.yaml"


def test_params_files_lay_values_under_set(tmp_path):
    path = _launch_with(tmp_path, "sim:\n  ks_global: 1.25\n  seed: 4\n")
    g = launchfile.load(path)
    assert g.node("sim").params["ks_global"] == 1.25 and g.node("sim").params["seed"] == 4
    g = launchfile.load(path, launchfile.parse_set(["sim.seed=7"]))
    assert g.node("sim").params["seed"] == 7 and g.node("sim").params["ks_global"] == 1.25


@pytest.mark.parametrize("text, words", [
    ("ghost:\n  x: 1\n", "tuned.params.yaml:2: params file: no node 'ghost'"),
    ("sim:\n  ks_global: -3\n", "tuned.params.yaml:2: node 'sim'"),
    ("sim:\n  nosuch: 1\n", "tuned.params.yaml:2: node 'sim': unknown param 'nosuch'"),
    ("sim: 3\n", "tuned.params.yaml:1: 'sim': expected a mapping"),
])
def test_params_file_errors_name_file_and_line(tmp_path, text, words):
    path = _launch_with(tmp_path, text)
    with pytest.raises(launchfile.LaunchError, match=words.replace("(", r"\(")):
        launchfile.load(path)


def test_params_file_missing(tmp_path):
    path = _launch_with(tmp_path, "sim: {}\n")
    (tmp_path / "tuned.params.yaml").unlink()
    with pytest.raises(launchfile.LaunchError, match="stand_tuned.yaml:.*params file tuned.params.yaml not found"):
        launchfile.load(path)


def test_a_small_tune_end_to_end(tmp_path):
    """Two generations of three candidates over sim.ks_global on two push directions, held out on two others.
    The tuned params file, included by a launch file, reproduces the tuned training objective in a batch."""
    pytest.importorskip("cma", reason="the tune extra is not installed: pip install -e '.[tune]'")
    out = tmp_path / "tune"
    scen = ["--set", "push.force=150", "--set", "push.t=0.5", "--duration", "1.5"]
    r = gambol("tune", "stand", "--param", "sim.ks_global=0.5..2", "--objective", "measurements.min_root_height",
               "--aggregate", "min", "--grid", "push.direction=[+x, -x]", "--holdout", "push.direction=[+y, -y]",
               *scen, "--generations", "2", "--popsize", "3", "--jobs", "2", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "result.json").read_text())
    best = res["best"]["sim.ks_global"]
    assert 0.5 <= best <= 2.0
    rows = list(csv.DictReader((out / "history.csv").open()))
    assert len(rows) == 6 and {r["generation"] for r in rows} == {"0", "1"}
    assert max(float(r["objective"]) for r in rows) == pytest.approx(res["train"]["tuned"])
    assert (out / "objective.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(res["holdout"]["tuned"]["values"]) == 2 and len(res["holdout"]["baseline"]["values"]) == 2
    # the params file as a launch file's params_files: the same training runs give the same objective
    shutil.copy(out / "tuned.params.yaml", tmp_path / "tuned.params.yaml")
    path = _launch_with(tmp_path, (out / "tuned.params.yaml").read_text())
    b = gambol("batch", str(path), "--grid", "push.direction=[+x, -x]", *scen, "--jobs", "2",
               "--fields", "measurements.min_root_height", "--out", str(tmp_path / "check"), "--no-progress")
    assert b.returncode == 0, b.stderr
    got = [float(r["measurements.min_root_height"]) for r in csv.DictReader((tmp_path / "check" / "table.csv").open())]
    assert min(got) == res["train"]["tuned"]
