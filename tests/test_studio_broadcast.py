"""A pose saved in the studio reaches every running node at once (issue 13 item 2; docs/studio.md).

A real realtime graph (`gambol studio LAUNCH`: the sim, a sequencer node holding Stand, the studio node; the
preview is off under a launch file, so the sim applies the sequencer's targets): the test talks to the studio
over its WebSocket as the page does, changes a joint of the pose the sequencer holds and saves; the sim's
applied target for that joint (State.target, in the studio's frames) becomes the new angle with no restart.
The receivers (sequencer, hold, script host) are then driven through their controller API: a forged bad
`pose` event is refused with its reason and counted, and leaves the library as it was."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from studio_support import wait_for

from gambol.sim.poses import PoseEventError, PoseLibrary, pose_from_event

JOINT = "right_elbow"        # Stand holds it at 12 deg
NEW_DEG = 70.0

SEQUENCE = """\
doc: hold Stand (test_studio_broadcast)
sequences:
  hold:
    start: Still
    states:
      Still:
        pose: Stand
        stop: true
"""


def _launch(tmp: Path) -> Path:
    (tmp / "hold_stand.yaml").write_text(SEQUENCE)
    lf = tmp / "graph.yaml"
    lf.write_text(f"""\
name: broadcast
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand}}
  - id: sequencer
    node: sequencer
    params: {{sequences: [{tmp / 'hold_stand.yaml'}], start: hold}}
""")
    return lf


class Page:
    """The studio's WebSocket, as the page uses it: requests with ids, frames pushed."""

    def __init__(self, url: str) -> None:
        import aiohttp

        self.loop = asyncio.new_event_loop()
        self.session: Any = None
        self.url = url.replace("http://", "ws://").replace("/?", "/ws?")
        self.n = 0
        self.frame: dict[str, Any] = {}
        self.joint_names: list[str] = []
        self.ws = self.loop.run_until_complete(self._open(aiohttp))

    async def _open(self, aiohttp):
        self.session = aiohttp.ClientSession()
        return await self.session.ws_connect(self.url, max_msg_size=64 * 1024 * 1024)

    async def _recv(self, want_id: int | None, timeout: float) -> dict[str, Any] | None:
        msg = await self.ws.receive(timeout=timeout)
        data = json.loads(msg.data)
        if data.get("type") == "frame":
            self.frame = data
            if data.get("joint_names"):
                self.joint_names = data["joint_names"]
        if want_id is not None and data.get("re") == want_id:
            return data
        return None

    def request(self, op: str, **kw: Any) -> Any:
        self.n += 1
        rid = self.n
        self.loop.run_until_complete(self.ws.send_str(json.dumps({"id": rid, "op": op, **kw})))
        reply = wait_for(lambda: self.loop.run_until_complete(self._recv(rid, 60.0)), 120, f"reply to {op}",
                         poll=0.0)
        assert reply["ok"], reply
        return reply["result"]

    def target_deg(self, joint: str) -> float | None:
        """The sim's applied target of ``joint`` in the latest frame (degrees)."""
        self.loop.run_until_complete(self._recv(None, 60.0))
        if not self.joint_names or not self.frame.get("target"):
            return None
        return math.degrees(self.frame["target"][self.joint_names.index(joint)])

    def close(self) -> None:
        async def _close():
            await self.ws.close()
            await self.session.close()
        self.loop.run_until_complete(_close())
        self.loop.close()


def _report(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir.parent / "report.json").read_text())


def test_a_saved_pose_reaches_the_running_sequencer_at_once(tmp_path):
    project = tmp_path / "project"
    project.mkdir()
    run_dir = tmp_path / "run"
    log = open(tmp_path / "studio.log", "w")  # noqa: SIM115 - closed in finally
    env = dict(os.environ, GAMBOL_PROJECT="")
    proc = subprocess.Popen([sys.executable, "-m", "gambol.cli", "studio", "--project", str(project), "--no-browser",
                             "--run-dir", str(run_dir), "--report", str(tmp_path / "report.json"),
                             str(_launch(tmp_path))], stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)
    page = None
    try:
        url_file = run_dir / "studio.url"

        def ready():
            if proc.poll() is not None:
                raise AssertionError((tmp_path / "studio.log").read_text()[-3000:])
            return url_file.is_file() and url_file.read_text().strip()

        url = wait_for(ready, 120, "the studio's URL")
        page = Page(url)
        # the sequencer holds Stand: the sim applies its 12 deg (the studio's preview is off under a launch file)
        wait_for(lambda: (t := page.target_deg(JOINT)) is not None and abs(t - 12.0) < 0.5, 120,
                 "the sequencer's Stand target on the sim", poll=0.0)
        page.request("pose.open", name="Stand")
        page.request("pose.set_joint", joint=JOINT, deg=NEW_DEG)
        saved = page.request("pose.save", name="Stand")
        assert saved["saved"].startswith(str(project))
        # no restart, no transition: the sequencer's active state re-targets on the `pose` event
        wait_for(lambda: (t := page.target_deg(JOINT)) is not None and abs(t - NEW_DEG) < 0.5, 60,
                 f"the sim's {JOINT} target to become {NEW_DEG} deg", poll=0.0)
        page.close()
        page = None
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
        reports = _report(run_dir)["node_reports"]
        assert reports["sequencer"]["poses_changed"] >= 1
        assert reports["sequencer"]["poses_refused"] == 0
        assert reports["studio"]["poses_broadcast"] == 1
    finally:
        if page is not None:
            page.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def _library() -> PoseLibrary:
    from gambol.sim.model import CharacterModel

    return CharacterModel("flat", "humanoid").poses


@pytest.mark.parametrize("data, why", [
    ({"what": "changed", "name": "Stand", "pose": {"joints": {"no_such_joint": 3}}}, "unknown joint"),
    ({"what": "changed", "name": "Stand", "pose": {"joints": {JOINT: float("nan")}}}, "finite"),
    ({"what": "changed", "name": "Stand", "pose": {"joints": {JOINT: 1e6}}}, "outside its range"),
    ({"what": "changed", "name": "Stand", "pose": {"joints": {f"j{i}": 0 for i in range(10000)}}}, "at most"),
    ({"what": "changed", "name": "Stand", "pose": "Crouch"}, "mapping"),
    ({"what": "changed", "name": 5, "pose": {"joints": {JOINT: 1}}}, "pose name"),
    ({"what": "changed", "name": "Stand", "pose": {"joints": {JOINT: 1}, "rm": "-rf"}}, "unknown keys"),
])
def test_a_bad_pose_event_is_refused_with_its_reason(data, why):
    lib = _library()
    before = lib.get("Stand")
    with pytest.raises(PoseEventError, match=why):
        pose_from_event(lib, data, "humanoid")
    assert lib.get("Stand") is before


def test_a_pose_event_of_another_character_is_not_applied():
    lib = _library()
    data = {"what": "changed", "name": "Stand", "character": "robot", "pose": {"joints": {JOINT: 30}}}
    assert pose_from_event(lib, data, "humanoid") is None


def _event(data: dict[str, Any]) -> dict[str, Any]:
    return {"kind": "Event", "event": "pose", "source": "studio", "t": 1.0, "data": {"node": "studio", **data}}


GOOD = {"what": "changed", "name": "Stand", "character": "humanoid", "file": "poses/humanoid/studio.yaml",
        "pose": {"joints": {JOINT: NEW_DEG, "left_elbow": 40.0}, "pose_gain": 1.0}}
BAD = {"what": "changed", "name": "Stand", "character": "humanoid", "pose": {"joints": {"tail": 3.0}}}


def test_the_sequencer_takes_a_changed_pose_and_refuses_a_bad_one(tmp_path):
    from gambol.control import Outbox
    from nodes.sequencer import build

    (tmp_path / "hold_stand.yaml").write_text(SEQUENCE.replace("Still:\n        pose: Stand",
                                                               "Still:\n        pose: Stand\n"
                                                               "        joints: {left_elbow: 20}"))
    seq, cat = build({"sequences": [str(tmp_path / "hold_stand.yaml")], "start": "hold"})
    st = seq.book.sequences["hold"].states["Still"]
    out = Outbox("sequencer")
    seq.on_event(_event(BAD), out)
    assert seq.poses_refused == 1 and seq.poses_changed == 0
    errors = [f for _t, _k, f in out.take() if f.get("event") == "error"]
    assert errors and "events: pose event" in errors[0]["data"]["message"] and "tail" in errors[0]["data"]["message"]
    assert math.degrees(st.q[st.joints.index(JOINT)]) == pytest.approx(12.0)
    seq.on_event(_event(GOOD), out)
    assert seq.poses_changed == 1
    assert math.degrees(cat.pose("Stand").q_rad[cat.pose("Stand").joints.index(JOINT)]) == pytest.approx(NEW_DEG)
    assert math.degrees(st.q[st.joints.index(JOINT)]) == pytest.approx(NEW_DEG)
    assert math.degrees(st.q[st.joints.index("left_elbow")]) == pytest.approx(20.0)   # the state's own override
    assert seq.summary()["poses_refused"] == 1


def test_hold_retargets_the_pose_it_holds_at_once():
    from gambol.control import Outbox
    from gambol.hold import HoldPose, load_pose_library
    from gambol.sim.model import CharacterModel

    joints = list(CharacterModel("flat", "humanoid").joint_names)
    hold = HoldPose("humanoid", "Stand", "script", 0.3, every=1000)
    hold.joints = joints
    hold.activate("test")
    out = Outbox("hold")
    hold.step({}, out)                 # tick 0 sends; the next send would be 1000 ticks away
    hold.step({}, out)
    out.take()
    hold.on_event(_event(BAD), out)
    assert hold.report() == {"poses_changed": 0, "poses_refused": 1}
    hold.on_event(_event(GOOD), out)
    hold.step({}, out)
    sent = [f for t, _k, f in out.take() if t == "targets"]
    assert sent, "the changed pose is sent on the next tick, not after `every` ticks"
    names = list(sent[-1]["joints"])
    assert math.degrees(sent[-1]["q"][names.index(JOINT)]) == pytest.approx(NEW_DEG)
    assert hold.report()["poses_changed"] == 1
    assert load_pose_library("humanoid", joints).get("Stand") is not hold.pose   # the files are untouched


def test_the_script_host_sees_a_changed_pose():
    from gambol.control import Outbox
    from gambol.scripting.host import ScriptHost
    from gambol.scripting.mirror import ModelMirror

    host = ScriptHost(ModelMirror("flat", "humanoid"))
    out = Outbox("scripts")
    host.on_event(_event(BAD), out)
    assert host.report()["poses_refused"] == 1
    host.on_event(_event(GOOD), out)
    assert host.report()["poses_changed"] == 1
    assert host.mirror.world.poses.get("Stand").degrees()[JOINT] == pytest.approx(NEW_DEG)
