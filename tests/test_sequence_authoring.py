"""Sequence files as a careless animator (or an attacker) writes them: every mistake is refused at load with
`file:line: what is wrong` (with a did-you-mean for a misspelt name), values the simulation would refuse on every
tick are refused before the run, and bad commands at run time are `error` events while the sequencer goes on."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol.sequence import Catalog, SequenceError, Sequencer, load_book
from gambol.yamlio import YamlError


@pytest.fixture(scope="module")
def catalog() -> Catalog:
    return Catalog.build("props")


def refused(catalog: Catalog, text: str, line: int, *words: str) -> str:
    """Load ``text`` (as f.yaml): it must be refused at ``line`` with all ``words`` in the message."""
    with pytest.raises(SequenceError) as info:
        load_book([], catalog, texts={"f.yaml": textwrap.dedent(text).lstrip("\n")})
    msg = str(info.value)
    assert msg.startswith(f"f.yaml:{line}:"), msg
    for w in words:
        assert w in msg, msg
    assert "\n" not in msg and len(msg) < 2000, msg
    return msg


def two_states(a: str = "", b: str = "", top: str = "", seq: str = "") -> str:
    """A file whose state A (line 4 + lines of `top` and `seq`) goes to B after 1 s."""
    return (f"{top}\nsequences:\n  s:\n{seq}    states:\n"
            f"      A: {{pose: Stand, {a}transitions: [{{after: 1, to: B}}]}}\n"
            f"      B: {{pose: Crouch, {b}stop: true}}\n").lstrip("\n")


# ---------------------------------------------------------------------------------------------------------
# misspelt names: did you mean ...?
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, line, words", [
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{after: 1, to: Bb}]}\n"
     "      B: {pose: Crouch, stop: true}\n", 4, ["unknown state 'Bb'", "did you mean 'B'"]),
    ("sequences:\n  walk:\n    states:\n      A: {pose: Stand, transitions: [{after: 1, sequence: wlak}]}\n", 4,
     ["unknown sequence 'wlak'", "did you mean 'walk'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, tranistions: [{after: 1, to: B}]}\n"
     "      B: {pose: Crouch, stop: true}\n", 4, ["unknown key 'tranistions'", "did you mean 'transitions'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{aftr: 1, to: B}]}\n"
     "      B: {pose: Crouch, stop: true}\n", 4, ["unknown key 'aftr'", "did you mean 'after'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stnad, stop: true}\n", 4,
     ["unknown pose 'Stnad'", "did you mean 'Stand'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, joints: {right_kne: 3}, stop: true}\n", 4,
     ["unknown joint 'right_kne'", "did you mean 'right_knee'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{contact: {a: RightFot, b: ground}, "
     "to: B}]}\n      B: {pose: Crouch, stop: true}\n", 4, ["unknown body 'RightFot'", "did you mean 'RightFoot'"]),
    ("sensors: {low: {kind: height_below, body: Pelvis, fraction: 0.8}}\nsequences:\n  s:\n    states:\n"
     "      A: {pose: Stand, transitions: [{sensor: lwo, to: B}]}\n      B: {pose: Crouch, stop: true}\n", 5,
     ["unknown sensor 'lwo'", "did you mean 'low'"]),
    ("flags: {chain: true}\nsequences:\n  s:\n    states:\n"
     "      A: {pose: Stand, transitions: [{after: 1, to: B, if: chian}]}\n      B: {pose: Crouch, stop: true}\n", 5,
     ["unknown flag 'chian'", "did you mean 'chain'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{event: atach, to: B}]}\n"
     "      B: {pose: Crouch, stop: true}\n", 4, ["unknown event kind 'atach'", "did you mean 'attach'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, enter: [{physics: gravty}], stop: true}\n", 4,
     ["unknown physics op 'gravty'", "did you mean 'gravity'"]),
    ("sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{contact: {a: RightFoot, b: ground, "
     "phase: touch}, to: B}]}\n      B: {pose: Crouch, stop: true}\n", 4, ["phase", "did you mean 'touching'"]),
    ("sequences:\n  s:\n    start: Redy\n    states:\n      Ready: {pose: Stand, stop: true}\n", 3,
     ["start state 'Redy'", "did you mean 'Ready'"]),
])
def test_misspelt_names_get_a_did_you_mean(catalog, text, line, words):
    refused(catalog, text, line, *words)


# ---------------------------------------------------------------------------------------------------------
# values the simulation refuses (gambol.sim.commands.BOUNDS): at load, not as an error on every tick
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, line, words", [
    (two_states(a="pose_gain: 1e12, "), 4, ["pose_gain must be at most 100"]),
    (two_states(a="gains: {right_knee: {ks: 1e12}}, "), 4, ["right_knee ks must be at most"]),
    (two_states(a="gains: {right_knee: {kd: 1e12}}, "), 4, ["right_knee kd must be at most"]),
    (two_states(a="feedback: [{upright: {joint: left_hip_y, pitch: 4, kp: 1e12}}], "), 4, ["kp must be at most"]),
    (two_states(a="feedback: [{upright: {joint: left_hip_y, pitch: 4, joint_kd: 1e12}}], "), 4,
     ["joint_kd must be at most"]),
    (two_states(seq="    expiry: 1e300\n"), 3, ["expiry must be at most 3600"]),
    (two_states(a="blend: 1e300, "), 4, ["blend must be at most 60"]),
    (two_states(a="enter: [{push: {body: Torso, force: [1e300, 0, 0]}}], "), 4, ["push force", "10000 N"]),
    (two_states(a="enter: [{push: {body: Torso, force: [100, 0, 0], duration: 1e300}}], "), 4,
     ["duration must be at most 60"]),
])
def test_values_the_sim_would_refuse_are_refused_at_load(catalog, text, line, words):
    refused(catalog, text, line, *words)


def test_a_pose_library_value_the_sim_would_refuse_names_the_state(monkeypatch):
    import dataclasses

    cat = Catalog.build("props")
    real = cat.pose
    monkeypatch.setattr(cat, "pose", lambda name: dataclasses.replace(real(name), pose_gain=150.0))
    refused(cat, two_states(), 4, "pose 'Stand' has pose_gain 150", "set `pose_gain:` in the state")
    refused(cat, two_states(a="pose_gain: 2, "), 5, "pose 'Crouch' has pose_gain 150")   # the state's own wins

    def stiff(name):
        pose = real(name)
        return dataclasses.replace(pose, ks=np.full(len(pose.joints), 1e9))
    monkeypatch.setattr(cat, "pose", stiff)
    refused(cat, two_states(), 4, "gains ks 1e+09", "beyond what the simulation takes")


def test_absurd_feedback_gains_and_goals(catalog):
    fb = "feedback: [{%s}], "
    refused(catalog, two_states(a=fb % "balance: {joint: right_hip_y, ref: LeftFoot, cd: 1e12, cv: 0.2}"), 4,
            "cd must be within [-1000, 1000]")
    refused(catalog, two_states(a=fb % "balance: {joint: right_hip_y, ref: LeftFoot, cd: 0.5, cv: -1e300}"), 4,
            "cv must be within")
    refused(catalog, two_states(a=fb % "upright: {joint: left_hip_y, pitch: 1e12}"), 4, "pitch must be within [-90")
    refused(catalog, two_states(a=fb % "upright: {joint: left_hip_y, pitch: 4, max_torque: 1e300}"), 4,
            "max_torque must be at most")
    refused(catalog, two_states(a=fb % "upright: {joint: left_hip_y, pitch: 4, add: true, gain: 1e300}"), 4,
            "gain must be at most")
    # a balance term averaging no bodies would be NaN on every tick
    refused(catalog, two_states(a=fb % "balance: {joint: right_hip_y, ref: [], cd: 0.5, cv: 0.2}"), 4,
            "balance ref: an empty list")
    steer = "    steer: {lean_per_speed: %s, lean_range: %s}\n"
    up = "feedback: [{upright: {joint: left_hip_y, pitch: 4}}], "
    refused(catalog, two_states(a=up, seq=steer % ("1e300", "[-4, 8]")), 3, "lean_per_speed must be within")
    refused(catalog, two_states(a=up, seq=steer % ("5", "[-1e300, 1e300]")), 3, "lean_range must be within [-90")
    # a 400-digit integer is not a float: refused, not an OverflowError
    refused(catalog, two_states().replace("after: 1,", "after: 1" + "0" * 400 + ","), 4, "after must be finite")


# ---------------------------------------------------------------------------------------------------------
# settings that would silently do nothing (or never / always fire)
# ---------------------------------------------------------------------------------------------------------
def test_settings_that_would_do_nothing_are_refused(catalog):
    refused(catalog, two_states(a="feedback: [{upright: {joint: left_hip_y, pitch: 4, gain: 3}}], "), 4,
            "`gain` only goes with `add: true`")
    sensor = "sensors: {x: {%s}}"
    use = "transitions: [{sensor: x, to: B}], "
    for params, words in (("kind: near, a: Pelvis, b: Box, distance: -1", "distance must be > 0"),
                          ("kind: region, body: Pelvis, lo: [1, 1, 1], hi: [0, 0, 0]", "the region is empty"),
                          ("kind: com_velocity, above: 1, below: 0.5", "no speed is both"),
                          ("kind: foot_loaded, body: LeftFoot, force: -5", "force must be >= 0"),
                          ("kind: height_below, body: Pelvis, fraction: 0.8, hysteresis: -1",
                           "hysteresis must be >= 0")):
        text = two_states(top=sensor % params).replace("transitions: [{after: 1, to: B}]", use.rstrip(", "))
        refused(catalog, text, 1, "sensor 'x'", words)
    refused(catalog, two_states(a="enter: [{command: {target: x, op: explode}}], "), 4, "unknown op 'explode'",
            "select, activate")
    refused(catalog, two_states(a="enter: [{command: {target: x, op: command, name: [a]}}], "), 4,
            "command name must be a name")
    refused(catalog, two_states(top="character: robot"), 1, "written for character 'robot'", "'humanoid'")
    refused(catalog, two_states(seq="    doc: [a, b]\n"), 3, "doc must be text")


def test_start_that_is_not_a_name_is_refused_not_a_crash(catalog):
    refused(catalog, two_states(seq="    start: [A]\n"), 3, "start must be a name")


def test_mirror_of_itself_says_so(catalog):
    text = "sequences:\n  s:\n    states:\n      A: {pose: Stand, transitions: [{after: 1, to: B}]}\n" \
           "      B: {mirror_of: B}\n"
    refused(catalog, text, 5, "mirror_of names the state itself")


def _bomb(indent: int) -> str:
    """Five lines that expand to 9**5 values through YAML aliases."""
    rows = ["a: &a [x, x, x, x, x, x, x, x, x]"] + [f"{n}: &{n} [{', '.join(['*' + p] * 9)}]"
                                                   for p, n in zip("abcd", "bcde", strict=True)]
    return "".join(" " * indent + r + "\n" for r in rows)


@pytest.mark.parametrize("where", ["physics", "command", "match"])
def test_yaml_alias_bombs_in_args_are_refused(catalog, where):
    head = "sequences:\n  s:\n    states:\n      A:\n        pose: Stand\n"
    if where == "physics":
        text = (head + "        stop: true\n        enter:\n          - physics: gravity\n            args:\n"
                + _bomb(14))
    elif where == "command":
        text = (head + "        stop: true\n        enter:\n          - command:\n              target: x\n"
                "              op: command\n              args:\n" + _bomb(16))
    else:
        text = (head + "        transitions:\n          - event: attach\n            to: B\n            match:\n"
                + _bomb(14) + "      B: {pose: Crouch, stop: true}\n")
    with pytest.raises(SequenceError, match="more than 10000 values"):
        load_book([], catalog, texts={"f.yaml": text})


def test_a_long_zero_duration_ring_is_refused_with_a_short_message(catalog):
    n = 5000   # deeper than Python's recursion limit: the cycle check must not recurse per state
    lines = ["sensors: {x: {kind: height_below, body: Pelvis, fraction: 2}}", "sequences:", "  s:", "    states:"]
    lines += [f"      S{i}: {{pose: Stand, transitions: [{{sensor: x, level: true, to: S{(i + 1) % n}}}]}}"
              for i in range(n)]
    msg = refused(catalog, "\n".join(lines) + "\n", 5, "zero-duration cycle S0 -> S1", "more)", f"S{n - 1} -> S0")
    assert len(msg) < 400, msg


def test_unknown_state_among_thousands_lists_a_few(catalog):
    n = 3000
    lines = ["sequences:", "  s:", "    states:"]
    lines += [f"      S{i}: {{pose: Stand, transitions: [{{after: 0.1, to: S{i + 1}}}]}}" for i in range(n - 1)]
    lines += [f"      S{n - 1}: {{pose: Stand, transitions: [{{after: 0.1, to: Nope}}]}}"]
    msg = refused(catalog, "\n".join(lines) + "\n", n + 3, "unknown state 'Nope'", "more)")
    assert len(msg) < 400, msg


def test_a_folder_or_fifo_named_as_a_sequence_file_says_what_it_is(catalog, tmp_path):
    folder = tmp_path / "walk.yaml"
    folder.mkdir()
    with pytest.raises(YamlError, match="a folder, not a YAML file"):
        load_book([str(folder)], catalog)
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    with pytest.raises(YamlError, match="a FIFO, not a YAML file"):   # and no hang: it is never opened
        load_book([str(fifo)], catalog)


# ---------------------------------------------------------------------------------------------------------
# run time: bad commands are error events, the sequencer keeps running
# ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def walk3d_run():
    from gambol.sim.harness import Harness
    from gambol.sim.world import World

    def make():
        world = World("flat")
        cat = Catalog.from_world(world)
        seq = Sequencer(load_book(["walk3d"], cat), cat)
        h = Harness(world, [("sequencer", seq)])
        h.run(0.8)
        return world, seq, h
    return make


def _send(h, command: dict) -> list[dict]:
    n = len(h.events)
    h.runtimes["sequencer"].on_command(command, h.controllers[0][2])
    h.run(0.2)
    return [e for e in h.events[n:] if e["kind"] in ("error", "controller")]


def test_runtime_commands_that_are_wrong_are_error_events(walk3d_run):
    world, seq, h = walk3d_run()
    got = _send(h, {"kind": "ControllerCommand", "op": "select", "name": "walk3d", "args": {"state": ["RightSwing"]}})
    assert [e["kind"] for e in got] == ["error"], got       # before: a TypeError that failed the controller
    assert "has no state ['RightSwing']" in got[0]["message"]
    got = _send(h, {"kind": "ControllerCommand", "op": "select", "name": "walk3d", "args": {"state": "RightSwnig"}})
    assert "did you mean 'RightSwing'" in got[0]["message"]
    got = _send(h, {"kind": "ControllerCommand", "op": "selct", "name": "walk3d"})
    assert "unknown command op 'selct' (did you mean 'select'?)" in got[0]["message"], got
    got = _send(h, {"kind": "ControllerCommand", "op": "command", "name": "steer",
                    "args": {"speed": 0.0, "turn": 1e308}})
    assert [e["kind"] for e in got] == ["error"] and "turn must be within" in got[0]["message"], got
    summary = seq.summary()
    goal = summary["steer"]["heading_goal_deg"]
    assert summary["steer"]["turn"] == 0.0 and (goal is None or np.isfinite(goal))
    assert not any(e["kind"] == "controller" and e.get("what") == "failed" for e in h.events)
    # still walking, under control
    assert seq.active and seq.state is not None and world.root_height() > 0.8 * world.standing_height
    assert np.isfinite(world.state()["q"]).all()


# ---------------------------------------------------------------------------------------------------------
# through `gambol launch`: refused before the graph starts, exit 2, one line
# ---------------------------------------------------------------------------------------------------------
def _launch_sequence(tmp_path: Path, seq: Path, scene: str) -> subprocess.CompletedProcess:
    """`gambol launch` of the sim and a sequencer running ``seq`` (its sequence `s`) in ``scene``, 1 s."""
    launch = tmp_path / f"{seq.stem}_launch.yaml"
    launch.write_text(textwrap.dedent(f"""\
        name: {seq.stem}
        nodes:
          - id: sim
            node: sim
            params: {{scene: {scene}, initial_pose: Stand, seed: 0}}
          - id: sequencer
            node: sequencer
            ends_graph: true
            params: {{sequences: [{seq}], start: s, scene: {scene}}}
    """))
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("GAMBOL_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(launch), "--headless", "--lockstep",
                           "--duration", "1"], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)


def test_launch_refuses_a_gain_the_sim_would_reject_every_tick(tmp_path):
    seq = tmp_path / "gain.yaml"
    seq.write_text(two_states(a="pose_gain: 1e12, "))
    r = _launch_sequence(tmp_path, seq, "props")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"{seq}:4: pose_gain must be at most 100" in lines[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert not Path(tmp_path / "gain.json").exists()


@pytest.mark.parametrize("action, words", [
    ("{physics: gravity, args: {scale: 1000}}", "physics: gravity: args.scale = 1000 is outside [-10, 10]"),
    ("{physics: axis_scale, args: {}}", "physics: axis_scale: args.axes is required"),
    ("{physics: planar, args: {normal: [1e308, 0, 0]}, if: low}", "physics.args.normal[0]"),   # guarded: checked too
])
def test_launch_refuses_a_physics_action_the_sim_would_refuse(tmp_path, action, words):
    """A state's physics action with values the sim refuses was found only when the state ran (an `error` event,
    the run going on); now at launch, at the action's file:line, as the sim's start-up modifiers are."""
    seq = tmp_path / "phys.yaml"
    flags = "flags: {low: false}\n" if "if: low" in action else ""
    seq.write_text(f"{flags}sequences:\n  s:\n    states:\n"
                   f"      A: {{pose: Stand, enter: [{action}], transitions: [{{after: 1, to: B}}]}}\n"
                   "      B: {pose: Crouch, stop: true}\n")
    r = _launch_sequence(tmp_path, seq, "flat")
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    line = 5 if flags else 4
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"{seq}:{line}: " in lines[0] and words in lines[0] and "(the sim would refuse it)" in lines[0], lines[0]
