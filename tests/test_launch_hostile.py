"""A careless user's launch inputs (sweep 1): each refused before any node starts, as one line naming the
file:line, the `--set` argument (or the option) and the bad item, exit 2; never a traceback, never the
"(SomeError; --debug shows the traceback)" bug message. docs/nodes.md "Launch files"."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from gambol import cli, launchfile, yamlio

ROOT = Path(__file__).resolve().parents[1]


def _refused(name: str, *sets: str) -> str:
    """The LaunchError text of `gambol launch NAME --set ...` (in process: nothing starts)."""
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(launchfile.find_launch_file(name), launchfile.parse_set(list(sets)))
    return str(err.value)


def _gambol(*args: str, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env={**os.environ, **(env or {})})


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "--debug shows" not in err, err
    return lines[0]


# -- 1. the sim's watch, sensors, modifiers, world values and claims, checked at launch ---------------------
SIM_CASES = [
    ("modifier_kind", "sim.modifiers=[{kind: nope}]", "unknown key 'kind'"),
    ("modifier_op", "sim.modifiers=[{op: nope}]", "'op' must be one of"),
    ("modifier_args", "sim.modifiers=[{op: gravity, args: {zz: 1}}]", "modifier 1: gravity"),
    ("sensor_kind", "sim.sensors=[{name: s, kind: zzz}]", "unknown kind 'zzz'"),
    ("sensor_noname", "sim.sensors=[{kind: zzz}]", "'name' must be a non-empty string"),
    ("sensor_body", "sim.sensors=[{name: s, kind: height_below, body: Nobody, height: 0.5}]", "'Nobody'"),
    ("sensor_height", "sim.sensors=[{name: s, kind: height_below, body: Torso, height: high}]", "'height'"),
    ("watch_ints", "sim.watch=[1,2]", "watch 1: expected a pair of body names"),
    ("watch_body", "sim.watch=[[Torso, Nobody]]", "'Nobody'"),
    ("max_speed_nan", "sim.world={max_speed: .nan}", "max_speed must be a finite number > 0"),
    ("settle_negative", "sim.world={settle: -5}", "settle must be a finite number of seconds >= 0"),
    ("gravity_nan", "sim.world={gravity: [0,0,.nan]}", "gravity must be three finite numbers"),
    ("claims_shape", "sim.claims={balance: 5}", "expected a list of joint names or globs"),
    ("duration_huge", "sim.duration=1e7", "at most 1e+06"),
]


@pytest.mark.parametrize("name,item,words", SIM_CASES, ids=[c[0] for c in SIM_CASES])
def test_sim_params_refused_at_launch_naming_the_set_argument(name: str, item: str, words: str) -> None:
    text = _refused("stand", item)
    assert text.startswith(f"--set {item!r}: node 'sim': "), text
    assert words in text, text


def test_claim_glob_matching_no_joint_is_refused() -> None:
    text = _refused("balance", "sim.claims={balance: [zzz_*]}")
    assert text.startswith("--set 'sim.claims={balance: [zzz_*]}': node 'sim': claims: 'balance': 'zzz_*' "
                           "matches no joint"), text


def test_sim_list_mistake_in_a_file_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "w.yaml"
    path.write_text("name: w\nnodes:\n  - id: sim\n    node: sim\n    params:\n      watch:\n        - [Torso, Head]\n"
                    "        - [Torso, 7]\n")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path)
    assert str(err.value).startswith(f"{path}:8: node 'sim': watch 2: "), err.value


def test_valid_sim_lists_still_pass() -> None:
    graph = launchfile.load(launchfile.find_launch_file("stand"), launchfile.parse_set([
        "sim.watch=[[RightFoot, '*']]", "sim.sensors=[{name: low, kind: height_below, body: Torso, height: 0.5}]",
        "sim.modifiers=[{op: gravity, args: {scale: 0.5}}]", "sim.claims={hold: ['right_*', waist_y]}",
        "sim.world={max_speed: 500, settle: 0.2, gravity: [0, 0, -9.81]}"]))
    assert graph.node("sim").params["claims"] == {"hold": ["right_*", "waist_y"]}


def test_sim_modifier_refused_by_the_cli_exit_2() -> None:
    r = _gambol("launch", "stand", "--headless", "--lockstep", "--duration", "1", "--set",
                "sim.modifiers=[{kind: nope}]")
    assert r.returncode == 2, r.stderr
    assert "--set 'sim.modifiers=[{kind: nope}]'" in _one_line(r.stderr)


# -- 2. hold's pose and the script host's controllers ----------------------------------------------------
def test_hold_unknown_pose_refused_at_launch() -> None:
    text = _refused("hold", "hold.pose=Nope")
    assert text.startswith("--set 'hold.pose=Nope': node 'hold': unknown pose 'Nope'"), text


SCRIPT_CASES = [
    ("missing", "scripts.controllers=[{file: missing.py}]", "controller script 'missing.py' not found"),
    ("absolute_missing", "scripts.controllers=[{file: /nonexistent/x.py}]", "not found"),
    ("int", "scripts.controllers=[5]", "each controller is {file, class"),
    ("no_class", "scripts.controllers=[{file: dunk, class: NoSuchClass}]", "no class 'NoSuchClass'"),
    ("params_int", "scripts.controllers=[{file: dunk, params: 5}]", "'params' must be a mapping"),
    ("unknown_key", "scripts.library=[{file: dunk, klass: X}]", "unknown key 'klass'"),
]


@pytest.mark.parametrize("name,item,words", SCRIPT_CASES, ids=[c[0] for c in SCRIPT_CASES])
def test_script_entries_refused_at_launch(name: str, item: str, words: str) -> None:
    text = _refused("dunk", item)
    assert text.startswith(f"--set {item!r}: node 'scripts': "), text
    assert words in text, text


def test_script_class_found_through_the_launch_file_folder() -> None:
    graph = launchfile.load(launchfile.find_launch_file("dunk"))   # controllers/jump.py, relative to launch/
    assert graph.node("scripts").params["controllers"][0]["class"] == "JumpToDunk"


# -- 3. a node module that fails at import ---------------------------------------------------------------
IMPORT_CASES = [
    ("raising", 'raise RuntimeError("boom at import")\n', "raising.py:1: RuntimeError: boom at import"),
    ("syntax", "def (:\n", "syntax.py:1: SyntaxError: invalid syntax"),
    ("recur", "def f():\n    return f()\nf()\n", "recur.py:2: RecursionError"),
    ("exits", "import sys\nsys.exit(3)\n", "exits.py:2: SystemExit: 3"),
]


@pytest.fixture
def node_pkg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[str, Path]:
    pkg = f"hostile_{uuid.uuid4().hex[:8]}"
    (tmp_path / pkg).mkdir()
    (tmp_path / pkg / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    return pkg, tmp_path


def _node_file(tmp_path: Path, module: str) -> Path:
    path = tmp_path / "n.yaml"
    path.write_text(f"name: n\nnodes:\n  - id: sim\n    node: sim\n    params: {{scene: flat}}\n  - id: evil\n"
                    f"    node: {module}\n")
    return path


@pytest.mark.parametrize("name,source,words", IMPORT_CASES, ids=[c[0] for c in IMPORT_CASES])
def test_node_failing_at_import_is_one_line(node_pkg: tuple[str, Path], name: str, source: str,
                                            words: str) -> None:
    pkg, tmp_path = node_pkg
    (tmp_path / pkg / f"{name}.py").write_text(source)
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(_node_file(tmp_path, f"{pkg}.{name}"))
    text = str(err.value)
    assert text.startswith(f"{tmp_path / 'n.yaml'}:7: cannot load node '{pkg}.{name}': "), text
    assert words in text, text


def test_node_with_bad_params_declaration(node_pkg: tuple[str, Path]) -> None:
    pkg, tmp_path = node_pkg
    (tmp_path / pkg / "badparams.py").write_text(
        "from gambol.node import Node\nclass Bad(Node):\n    PARAMS = {'x': 5}\nNODE = Bad\n")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(_node_file(tmp_path, f"{pkg}.badparams"))
    assert "PARAMS['x'] must be a Param" in str(err.value), err.value


def test_node_failing_at_import_cli_exit_2(node_pkg: tuple[str, Path]) -> None:
    pkg, tmp_path = node_pkg
    (tmp_path / pkg / "exits.py").write_text("import sys\nsys.exit(3)\n")
    r = _gambol("launch", str(_node_file(tmp_path, f"{pkg}.exits")), "--headless", "--lockstep", "--duration", "1",
                env={"PYTHONPATH": str(tmp_path)})
    assert r.returncode == 2, r.stderr
    assert "SystemExit: 3" in _one_line(r.stderr)


# -- 4. special and huge files ---------------------------------------------------------------------------
def test_fifo_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "t_fifo.yaml"
    os.mkfifo(fifo)
    r = _gambol("launch", str(fifo), "--headless", "--lockstep", "--duration", "1", timeout=30)
    assert r.returncode == 2, r.stderr
    assert _one_line(r.stderr) == f"gambol launch: {fifo}: a FIFO, not a YAML file (only regular files are read)"


LOAD_SPECIAL = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 * 1024 ** 3, 2 * 1024 ** 3))  # a regression fails, not the machine
from gambol import launchfile, yamlio
for what in sys.argv[1:]:
    try:
        (launchfile.load if what.endswith('!') else yamlio.load)(what.rstrip('!'))
    except (yamlio.YamlError, launchfile.LaunchError) as exc:
        print(exc)
"""


def test_device_and_huge_files_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:   # sparse: no disk used
        f.truncate(3 * 1024 ** 3)
    r = subprocess.run([sys.executable, "-c", LOAD_SPECIAL, "/dev/zero", str(big), "/dev/zero!"],
                       capture_output=True, text=True, timeout=60)
    assert r.stdout.splitlines() == [
        "/dev/zero: a device, not a YAML file (only regular files are read)",
        f"{big}: 3221225472 bytes, more than a YAML file may hold (16 MiB)",
        "/dev/zero: a device, not a YAML file (only regular files are read)"], r.stdout + r.stderr


def test_crlf_file_reads_as_before(tmp_path: Path) -> None:
    path = tmp_path / "crlf.yaml"
    path.write_bytes(b"a: 1\r\nb:\r\n  - 2\rc: x\n")
    data = yamlio.load(path)
    assert yamlio.plain(data) == {"a": 1, "b": [2], "c": "x"} and data.line_of("c") == 4


# -- 5. durations: both float spellings, and a cap ------------------------------------------------------
@pytest.mark.parametrize("spelling", ["1e300", "1.0e+300", "1.0e300"])
def test_huge_duration_in_a_file_refused_whatever_the_spelling(tmp_path: Path, spelling: str) -> None:
    path = tmp_path / "d.yaml"
    path.write_text(f"name: d\nduration: {spelling}\nnodes:\n  - id: sim\n    node: sim\n")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path)
    assert str(err.value) == f"{path}:2: duration is at most 1e+06 simulated seconds, got 1e+300"


def test_exponent_floats_read_as_numbers(tmp_path: Path) -> None:
    path = tmp_path / "d.yaml"
    path.write_text("name: d\nduration: 2e1\nnodes:\n  - id: sim\n    node: sim\n")
    assert launchfile.load(path).duration == 20.0
    for base in (yamlio.REFERENCE_BASE, yamlio.FAST_BASE or yamlio.REFERENCE_BASE):
        assert yamlio.plain(yamlio.loads_with(base, "[1e3, 1.5E-3, .5e1, 1e, e5, '1e3', 12]")) == \
            [1000.0, 0.0015, 5.0, "1e", "e5", "1e3", 12]


def test_huge_command_line_duration_refused() -> None:
    with pytest.raises(launchfile.LaunchError, match="at most 1e"):
        launchfile.check_duration(1e300)
    assert launchfile.check_duration(1e6) == 1e6


# -- 6. an override's mistake is blamed on the override ------------------------------------------------
@pytest.mark.parametrize("item", ["sequencer.start=nope", "sequencer.sequences=[/etc/passwd]",
                                  "sequencer.flags={nope: true}"])
def test_sequencer_override_blamed_on_its_argument(item: str) -> None:
    text = _refused("walk2d", item)
    assert text.startswith(f"--set {item!r}: node 'sequencer': "), text


def test_scene_override_blamed_on_its_argument() -> None:
    text = _refused("stand", "sim.scene=/etc/passwd")
    assert text.startswith("--set 'sim.scene=/etc/passwd': node 'sim': scene '/etc/passwd'"), text


def test_file_mistake_still_blamed_on_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nnodes:\n  - id: sim\n    node: sim\n    params:\n      scene: flat\n"
                    "      initial_pose: Nope\n")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path, launchfile.parse_set(["sim.seed=3"]))
    assert str(err.value).startswith(f"{path}:7: node 'sim': initial_pose"), err.value


def test_override_origin_names_the_option() -> None:
    ov = launchfile.Overrides()
    ov.add("sim", "scene", "nowhere", "--scene nowhere")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(launchfile.find_launch_file("stand"), ov)
    assert str(err.value).startswith("--scene nowhere: node 'sim': unknown scene 'nowhere'"), err.value
    ov = launchfile.Overrides()
    ov.add("nobody", "port", 1, "--port 1")
    with pytest.raises(launchfile.LaunchError, match=r"^--port 1: no node 'nobody'"):
        launchfile.load(launchfile.find_launch_file("stand"), ov)


# -- 7. gambol pose ik -----------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_pose_ik_non_finite_target_refused(tmp_path: Path, capsys: pytest.CaptureFixture, bad: str) -> None:
    out = tmp_path / "ik.yaml"
    rc = cli.main(["pose", "ik", "Stand", "--effector", "right_hand", "--target", bad, "0", "1", "--out", str(out)])
    assert rc == 2 and not out.exists()
    assert "the target must be three finite numbers" in _one_line(capsys.readouterr().err)


def test_pose_ik_unknown_effector_plain_message(capsys: pytest.CaptureFixture) -> None:
    rc = cli.main(["pose", "ik", "Stand", "--effector", "right_handd", "--target", "0.3", "0", "1"])
    assert rc == 2
    assert _one_line(capsys.readouterr().err).startswith("gambol pose ik: error: unknown effector 'right_handd';")


# -- 8. the project folder -------------------------------------------------------------------------------
def test_project_must_be_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GAMBOL_PROJECT", raising=False)
    assert cli.main(["--project", "/nonexistent", "pose", "list"]) == 2
    assert _one_line(capsys.readouterr().err) == "gambol: --project /nonexistent: no such folder"
    assert cli.main(["--project", "/etc/passwd", "pose", "list"]) == 2
    assert "--project /etc/passwd: not a folder" in _one_line(capsys.readouterr().err)
    (tmp_path / "poses").write_text("x\n")
    assert cli.main(["--project", str(tmp_path), "pose", "list"]) == 2
    assert "poses is not a folder" in _one_line(capsys.readouterr().err)
    monkeypatch.setenv("GAMBOL_PROJECT", "/nonexistent")
    assert cli.main(["pose", "list"]) == 2
    assert _one_line(capsys.readouterr().err) == "gambol: GAMBOL_PROJECT=/nonexistent: no such folder"


def test_an_integer_over_pythons_digit_limit_names_file_and_line(tmp_path: Path) -> None:
    """int() refuses more than 4300 digits with a ValueError that named no file (the YAML loader let it out)."""
    path = tmp_path / "huge.yaml"
    path.write_text("name: g\nduration: " + "9" * 5000 + "\nnodes: []\n")
    for load in (yamlio.load, launchfile.load):
        with pytest.raises(ValueError, match=rf"^{path}:2: an integer of 5000 digits is not a number"):
            load(path)
    assert yamlio.loads("a: 0x1f\nb: -1_000\nc: 017\n") == {"a": 31, "b": -1000, "c": 15}   # the others stay


def test_an_alias_bomb_in_a_params_file_is_refused_at_once(tmp_path: Path) -> None:
    """A params file whose aliases name 10**8 values took 41 s and 2.3 GB before the refusal."""

    (tmp_path / "p.yaml").write_text("sim:\n  watch: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"  x{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 8)))
    lf = tmp_path / "g.yaml"
    lf.write_text("name: b\nparams_files: [p.yaml]\nnodes:\n  - id: sim\n    node: sim\n")
    with pytest.raises(launchfile.LaunchError, match=r"p.yaml:7: sim.x5: more than 1000000 values"):
        launchfile.load(lf)
