"""A user's own node, as a careless user or an attacker writes it (docs/nodes.md): where it is found (next to
the launch file, the project's nodes/), mistakes in its declarations refused at launch naming its file and line,
callbacks that raise or exit reported in one line while the graph goes on, a publish that would be lost refused,
and an `exec:` node's mistakes named (gambol/runner.py, gambol/launchfile.py, gambol/node.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from gambol import launchfile

HEAD = "from gambol.node import QUEUED, Node, Param\n"
SIM = "  - id: sim\n    node: sim\n    params: {scene: flat, initial_pose: Stand, seed: 0}\n"


def _graph(folder: Path, node: str, extra: str = "") -> Path:
    path = folder / "g.yaml"
    path.write_text(f"name: g\nduration: 0.3\nnodes:\n{SIM}  - id: ctl\n    node: {node}\n{extra}")
    return path


def _refused(path: Path) -> str:
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path)
    return str(err.value)


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setattr(sys, "path", list(sys.path))   # the folders a load appends go with the test
    monkeypatch.delenv("GAMBOL_PROJECT", raising=False)
    return tmp_path


def _mod(folder: Path, name: str, body: str) -> None:
    (folder / f"{name}.py").write_text(HEAD + textwrap.dedent(body))


# -- 1. where a user's node is found ------------------------------------------------------------------------
OK_NODE = """
class Mine(Node):
    INPUTS = {"state": True}
    OUTPUTS = {"targets": QUEUED}
"""


def test_a_node_next_to_the_launch_file_is_found(folder: Path) -> None:
    name = f"mine_{os.getpid()}_{folder.name[-6:]}"
    _mod(folder, name, OK_NODE)
    graph = launchfile.load(_graph(folder, name))
    assert graph.node("ctl").argv[-1] == name, graph.node("ctl").argv     # not gambol.nodes.<name>


def test_a_node_in_the_project_nodes_folder_is_found(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"proj_{os.getpid()}_{folder.name[-6:]}"
    (folder / "nodes").mkdir()
    _mod(folder / "nodes", name, OK_NODE)
    (folder / "launch").mkdir()
    monkeypatch.setenv("GAMBOL_PROJECT", str(folder))
    launchfile.load(_graph(folder / "launch", name))


def test_a_misspelt_node_gets_a_did_you_mean(folder: Path) -> None:
    assert "unknown node 'simm' (did you mean 'sim'?)" in _refused(_graph(folder, "simm"))
    _mod(folder, "my_ctrl", OK_NODE)
    text = _refused(_graph(folder, "my_ctrll"))
    assert "(did you mean 'my_ctrl'?)" in text and str(folder) in text, text


def test_a_file_named_like_a_shipped_node_is_not_silently_ignored(folder: Path) -> None:
    _mod(folder, "hold", OK_NODE)
    assert "'hold' is a shipped node" in _refused(_graph(folder, "hold"))


@pytest.mark.parametrize("body,words", [
    ("class A(Node):\n    pass\nclass B(Node):\n    pass\n", "defines 2 Node subclasses (A, B)"),
    ("x = 1\n", "defines no Node subclass"),
    ("NODE = 5\n", "NODE is int 5, not a gambol Node class"),
    ("class Mine(Node):\n    pass\n", "no class 'Mien' (did you mean 'Mine'?)"),
], ids=["two", "none", "not-a-class", "misspelt-class"])
def test_which_class_is_the_node(folder: Path, body: str, words: str) -> None:
    name = f"cls_{os.getpid()}_{abs(hash(body)) % 10**6}"
    _mod(folder, name, body)
    text = _refused(_graph(folder, f"{name}:Mien" if "misspelt" in words or "Mien" in words else name))
    assert words in text and f"{name}.py" in text, text


# -- 2. declarations ----------------------------------------------------------------------------------------
DECLS = [
    ('PARAMS = {"g": Param("flaot", 1.0, "x")}', "PARAMS['g']: unknown type 'flaot'"),
    ('PARAMS = {"g": Param("float", "one", "x")}', "its default does not pass its own declaration"),
    ('PARAMS = {"g": Param("float", 1.0, "x", min=2.0, max=0.0)}', "min 2.0 is above max 0.0"),
    ('PARAMS = {"g": Param("float", 5.0, "x", min=0.0, max=1.0)}', "5.0 is above the maximum 1.0"),
    ('INPUTS = ["state"]', "INPUTS must be a mapping"),
    ('OUTPUTS = {"targets": "fast"}', "OUTPUTS['targets'] must be 'latest' or 'queued'"),
    ("RATE = 0", "RATE must be None or a number of Hz"),
    ('RATE = float("nan")', "RATE must be None or a number of Hz"),
    ("RATE = 1e9", "RATE must be None or a number of Hz"),
    ('LOCKSTEP = "no"', "LOCKSTEP must be True or False"),
    ("TICKS = True", "TICKS = True needs a tick() method"),
    # hooks by another API's name or misspelt: never called, the node silently does nothing
    ("def on_configure(self):\n        pass", "on_configure() is not a hook of a Python node and would never be "
     "called: did you mean configure()?"),
    ("def on_timer(self, now):\n        pass", "did you mean update()?"),
    ("def on_stat(self, msg):\n        pass", "on_stat() is not a hook of a Python node"),
    # a hook the runtime cannot call with its arguments (a TypeError at the first State, not at launch)
    ("def on_state(self):\n        pass", "on_state() must take (self, msg): the runtime calls it with 1"),
    ("def on_message(self, msg):\n        pass", "on_message() must take (self, topic, msg)"),
    ("def update(self):\n        pass", "update() must take (self, now)"),
]


@pytest.mark.parametrize("decl,words", DECLS, ids=[d[1][:24] + str(i) for i, d in enumerate(DECLS)])
def test_bad_declarations_are_refused_naming_the_class(folder: Path, decl: str, words: str) -> None:
    name = f"decl_{os.getpid()}_{abs(hash(decl)) % 10**6}"
    _mod(folder, name, f"class Mine(Node):\n    INPUTS = {{'state': True}}\n    {decl}\n")
    text = _refused(_graph(folder, name))
    assert f"{name}.py:2: " in text and words in text, text      # the class's file and line


def test_hooks_that_are_fine_are_not_refused(folder: Path) -> None:
    """A hook with defaults or *args, a helper named like no hook, and on_configure beside configure (a helper
    it calls) pass."""
    name = f"okhooks_{os.getpid()}"
    _mod(folder, name, """
class Mine(Node):
    INPUTS = {"state": True}
    def configure(self):
        self.on_configure()
    def on_configure(self):
        pass
    def on_state(self, msg, extra=None):
        pass
    def on_message(self, *args):
        pass
    def on_impact(self, msg):
        pass
""")
    launchfile.load(_graph(folder, name))


# -- 3. exec nodes ------------------------------------------------------------------------------------------
EXECS = [
    ("noshebang", "echo hi\n", True, "a script needs a first line like #!/bin/sh"),
    ("notexec", "#!/bin/sh\necho hi\n", False, "is not executable (chmod +x"),
    ("garbage", "#!/bin/sh\necho '{garbage'\n", True, "did not print JSON (it printed '{garbage')"),
    ("list", "#!/bin/sh\necho '[1, 2]'\n", True, "expected a JSON object"),
    ("shape", "#!/bin/sh\necho '{\"params\": [1]}'\n", True, "'params' must be an object"),
    ("fails", "#!/bin/sh\nexit 3\n", True, "failed (exit code 3)"),
    ("huge", "#!/bin/sh\nhead -c 2000000 /dev/zero | tr '\\0' ' '\necho '{}'\n", True, "a description may take"),
]


@pytest.mark.parametrize("name,text,x,words", EXECS, ids=[e[0] for e in EXECS])
def test_exec_node_mistakes_are_one_line(tmp_path: Path, name: str, text: str, x: bool, words: str) -> None:
    exe = tmp_path / name
    exe.write_text(text)
    exe.chmod(0o755 if x else 0o644)
    path = tmp_path / "g.yaml"
    path.write_text(f"name: g\nnodes:\n{SIM}  - id: ctl\n    exec: ./{name}\n")
    message = _refused(path)
    assert message.startswith(f"{path}:7: ") and words in message, message


def test_exec_that_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "adir").mkdir()
    path = tmp_path / "g.yaml"
    path.write_text(f"name: g\nnodes:\n{SIM}  - id: ctl\n    exec: ./adir\n")
    assert "is a folder, not an executable" in _refused(path)


# -- 4. callbacks, in a running graph ------------------------------------------------------------------------
def _run(tmp_path: Path, body: str, *flags: str) -> tuple[int, str, dict[str, Any]]:
    import json

    name = f"cb_{abs(hash(body)) % 10**8}"
    (tmp_path / f"{name}.py").write_text(HEAD + "import sys, threading\n" + textwrap.dedent(body))
    graph = _graph(tmp_path, name)
    report = tmp_path / "report.json"
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("GAMBOL_DEBUG", None)
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(graph), "--headless", "--lockstep",
                        "--report", str(report), "--run-dir", str(tmp_path / "run"), *flags],
                       capture_output=True, text=True, timeout=240, env=env)
    return r.returncode, r.stdout + r.stderr, json.loads(report.read_text()) if report.exists() else {}


CALLBACKS = [
    ("configure", "    def configure(self):\n        raise RuntimeError('boom in configure')\n",
     "configure failed: RuntimeError: boom in configure (at "),
    ("activate", "    def activate(self):\n        raise RuntimeError('boom in activate')\n",
     "RuntimeError: boom in activate (at "),
    ("deactivate", "    def deactivate(self):\n        raise RuntimeError('boom in deactivate')\n",
     "RuntimeError: boom in deactivate (at "),
    ("shutdown", "    def shutdown(self):\n        raise RuntimeError('boom in shutdown')\n",
     "RuntimeError: boom in shutdown (at "),
    ("keyboardinterrupt", "    def on_state(self, msg):\n        raise KeyboardInterrupt\n",
     "KeyboardInterrupt (at "),
    ("exit3", "    def on_state(self, msg):\n        sys.exit(3)\n",
     "callback on topic 'state' called sys.exit(3) (at "),
    ("undeclared", "    def on_state(self, msg):\n        self.publish('nowhere', 'Event', event='x', t=0.0, "
     "data={})\n",
     "publish on topic 'nowhere', which the node does not declare in OUTPUTS"),
    ("in-configure", "    def configure(self):\n        self.publish('targets', 'Event', event='x', t=0.0, data={})\n",
     "publish on 'targets' before the node is connected"),
    ("thread", "    def activate(self):\n        threading.Thread(target=lambda: self.publish('targets', 'Event', "
     "event='x', t=0.0, data={})).start()\n", "from another thread than the node's own"),
]


@pytest.mark.parametrize("mode", ["", "--in-process"])
@pytest.mark.parametrize("name,hook,words", CALLBACKS, ids=[c[0] for c in CALLBACKS])
def test_a_failing_callback_is_one_line_and_the_graph_goes_on(tmp_path: Path, name: str, hook: str, words: str,
                                                               mode: str) -> None:
    body = "class Mine(Node):\n    INPUTS = {'state': True}\n    OUTPUTS = {'targets': QUEUED}\n" + hook
    rc, out, rep = _run(tmp_path, body, *([mode] if mode else []))
    assert "Traceback" not in out, out[-3000:]
    assert rc == 1, out[-3000:]
    assert rep["sim_time"] >= 0.3 - 1e-6, rep.get("sim_time")          # the rest of the graph went on
    node = rep["nodes"]["ctl"]
    assert node["exit_code"] == (3 if name == "exit3" else 1), node
    assert words in node.get("error", ""), node                        # the report says what happened
    if name not in ("in-configure", "thread"):
        assert f"cb_{abs(hash(body)) % 10**8}.py:" in node["error"], node   # and where


CTL_HEAD = "from gambol.control import Controller, controller_node\n"
CTL_MISTAKES = [
    ("def on_step(self, state, out):\n        pass", "on_step() is not a hook of a Controller and would never be "
     "called: did you mean step()?"),
    ("def update(self, state, out):\n        pass", "did you mean step()?"),
    ("def step(self, state):\n        pass", "step() must take (self, state, out): the runtime calls it with 2"),
    ("def activate(self):\n        pass", "activate() must take (self, reason)"),
]


@pytest.mark.parametrize("body,words", CTL_MISTAKES, ids=[w[:20] for _, w in CTL_MISTAKES])
def test_a_controllers_misnamed_or_mistyped_hook_is_refused_at_launch(folder: Path, body: str, words: str) -> None:
    """controller_node(Mine): the Controller's hooks are checked as a node's are, naming the Controller's line."""
    name = f"ctlhook_{os.getpid()}_{abs(hash(body)) % 10**6}"
    (folder / f"{name}.py").write_text(CTL_HEAD + f"class Mine(Controller):\n    name = 'mine'\n    {body}\n\n\n"
                                       "NODE = controller_node(Mine)\n")
    text = _refused(_graph(folder, name))
    assert f"{name}.py:2: " in text and words in text, text


def test_a_controller_with_a_helper_named_update_beside_step_passes(folder: Path) -> None:
    name = f"ctlok_{os.getpid()}"
    (folder / f"{name}.py").write_text(CTL_HEAD + "class Mine(Controller):\n    name = 'mine'\n"
                                       "    def step(self, state, out):\n        self.update(state)\n"
                                       "    def update(self, state):\n        pass\n\n\nNODE = controller_node(Mine)\n")
    launchfile.load(_graph(folder, name))
