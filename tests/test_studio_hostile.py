"""The studio under hostile input (docs/studio.md, "Bad input"): a real `gambol studio`, driven over HTTP and its
WebSocket as an attacker would. Every malformed request gets a reply naming the op and the problem (strict
JSON), the socket stays open, the log has at most one line per bad request and no traceback; the page that
opens the socket needs the run's token; `seq.open` reads only the project's and the shipped sequence files."""

from __future__ import annotations

import asyncio
import json
import socket
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from studio_support import studio, wait_for

SEQ = """\
doc: a project sequence (test_studio_hostile)
sequences:
  hold:
    start: Still
    states:
      Still:
        pose: Stand
        stop: true
"""


def _strict(text: str) -> Any:
    """JSON.parse's rules: a bare NaN / Infinity is not JSON."""
    def refuse(word: str) -> Any:
        raise AssertionError(f"not strict JSON ({word}): {text[:200]}")
    return json.loads(text, parse_constant=refuse)


class Socket:
    """The studio's WebSocket: raw text in, the next reply out (frames pushed meanwhile are skipped)."""

    def __init__(self, url: str) -> None:
        import aiohttp

        self.aiohttp = aiohttp
        self.loop = asyncio.new_event_loop()
        self.n = 0

        async def _open():
            self.session = aiohttp.ClientSession()
            return await self.session.ws_connect(url.replace("http://", "ws://").replace("/?", "/ws?"),
                                                 max_msg_size=64 * 1024 * 1024)
        self.ws = self.loop.run_until_complete(_open())

    def raw(self, text: str, timeout: float = 60.0) -> dict[str, Any]:
        async def _go():
            await self.ws.send_str(text)
            deadline = self.loop.time() + timeout
            while True:
                msg = await self.ws.receive(timeout=max(0.1, deadline - self.loop.time()))
                if msg.type != self.aiohttp.WSMsgType.TEXT:
                    raise AssertionError(f"the studio closed the socket ({msg.type}) after {text[:80]!r}")
                d = _strict(msg.data)
                if "re" in d and "type" not in d:
                    return d
        return self.loop.run_until_complete(_go())

    def call(self, op: str, **kw: Any) -> dict[str, Any]:
        self.n += 1
        reply = self.raw(json.dumps({"id": self.n, "op": op, **kw}))
        assert reply["re"] == self.n, reply
        return reply

    def ok(self, op: str, **kw: Any) -> Any:
        reply = self.call(op, **kw)
        assert reply["ok"], reply
        return reply["result"]

    def refused(self, op: str, *words: str, **kw: Any) -> str:
        reply = self.call(op, **kw)
        assert reply["ok"] is False, reply
        error = reply["error"]
        assert error.startswith(f"{op}: "), error       # the op is named
        for w in words:
            assert w in error, (w, error)
        assert len(error) < 2000, error[:300]
        return error

    def close(self) -> None:
        async def _close():
            await self.ws.close()
            await self.session.close()
        self.loop.run_until_complete(_close())
        self.loop.close()


@pytest.fixture(scope="module")
def running(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile")
    project = tmp / "project"
    (project / "sequences").mkdir(parents=True)
    (project / "sequences" / "mine.yaml").write_text(SEQ)
    (tmp / "outside.yaml").write_text(SEQ.replace("a project sequence", "SECRET outside the project"))
    run_dir = tmp / "run"
    with studio(project, run_dir) as url:
        yield {"url": url, "tmp": tmp, "project": project, "log": tmp / "run.log"}


@pytest.fixture()
def ws(running):
    s = Socket(running["url"])
    try:
        yield s
        s.ok("pose.state")          # still open, still answering
    finally:
        s.close()


def _no_traceback(log: Path) -> None:
    text = log.read_text()
    assert "Traceback" not in text, text[-3000:]


def test_a_100_kb_header_is_one_log_line(running):
    url = running["url"]
    host, port = url.split("//")[1].split("/")[0].split(":")
    with socket.create_connection((host, int(port)), timeout=30) as c:
        try:
            c.sendall(b"GET /?" + url.split("?")[1].encode() + b" HTTP/1.1\r\nHost: x\r\nX-Big: "
                      + b"a" * 100_000 + b"\r\n\r\n")
            head = c.recv(200)
        except OSError:          # the server may close while the header is still being sent
            head = b""
    assert head == b"" or head.split(b" ")[1:2] == [b"400"], head
    log = running["log"]
    wait_for(lambda: "LineTooLong" in log.read_text(), 30, "the studio's log line")
    lines = [ln for ln in log.read_text().splitlines() if "LineTooLong" in ln or "X-Big" in ln]
    assert len(lines) == 1, lines
    _no_traceback(log)


def test_the_page_and_the_socket_need_the_token(running):
    url = running["url"]
    base = url.split("?")[0]
    token = url.split("token=")[1]
    for bare in (base, base + "static/index.html", base + "static/index.html?token=wrong", base + "ws"):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(bare, timeout=30)
        assert err.value.code == 403, bare
    for good in (url, f"{base}static/index.html?token={token}"):
        assert "gambol studio" in urllib.request.urlopen(good, timeout=30).read().decode()
    # the scripts and the style sheet hold no data and open no socket by themselves: served to anyone
    assert urllib.request.urlopen(base + "static/studio.js", timeout=30).status == 200


def test_malformed_messages_get_a_reply_and_the_socket_stays_open(running, ws):
    for text, words in (("[" * 100_000 + "]" * 100_000, ["nested too deeply"]), ("{bad json", ["bad request"]),
                        ("[1, 2]", ["JSON object"]), ('{"op": "pose.set_joint", "joint": "left_knee", "deg": NaN}',
                                                       ["NaN"])):
        reply = ws.raw(text)
        assert reply["ok"] is False and reply["error"].startswith("bad request"), reply
        for w in words:
            assert w in reply["error"], reply
    x: dict[str, Any] = {}
    for _ in range(900):
        x = {"a": x}
    ws.refused("seq.check", "nested too deeply", doc=x)
    ws.refused("seq.check", "`doc`", "object", doc="x")
    ws.refused("seq.check", "`doc`", doc=[1, 2])
    ws.refused("seq.run", "`doc`", doc=None)
    ws.refused("seq.save", "`doc`", name="ok", doc="x")
    ws.refused("seq.save", "`name`", name=5, doc={})
    ws.refused("seq.save", "at most", name="a" * 100_000, doc={})
    ws.refused("pose.open", "`name`", "text", name=["Stand"])
    ws.refused("pose.open", "no pose", name="Nope" * 10)
    ws.refused("pose.set_joints", "`angles`", angles=[[1, 2]])
    ws.refused("pose.set_gain", "left_knee ks", joint="left_knee", ks="12")
    ws.refused("pose.set_gain", "`joint`", joint={"x": 1}, ks=1)
    ws.refused("pose.set", "blend", key="blend", value="nan")
    ws.refused("pose.set", "doc", key="doc", value={"a": 1})
    ws.refused("pose.set", "`key`", key=None)
    ws.refused("pose.ik", "target", effector="right_hand", target=["nan", 0, 1])
    ws.refused("pose.ik", "target", effector="right_hand", target=5)
    ws.refused("pose.ik", "target", effector="right_hand", target=[1e308, 0, 1])   # finite, but NaN angles
    ws.refused("pose.ik", "`effector`", effector=["right_hand"], target=[0, 0, 1])
    ws.refused("pose.effector", "`effector`", effector="nosuch")
    ws.refused("pose.mirror", "`direction`", direction={"x": 1})
    ws.refused("pose.thumbs", "`names`", names="Stand")
    ws.refused("pose.save", "`name`", name=3)
    ws.refused("preview.mode", "`mode`", mode=["x"])
    ws.refused("bench.mark", "`n`", n="x" * 1000)
    ws.refused("seq.run", "no state", doc={"sequences": {"a": {"start": "s", "states": {
        "s": {"pose": "Stand", "stop": True}}}}}, state="nope")
    # a malformed sequence is checked by the loader, and its graph drawn as far as it goes
    bad = {"sequences": {"a": "x", "b": {"states": {"s": {"transitions": ["x", {"after": "z"}]}}}}}
    r = ws.ok("seq.check", doc=bad)
    assert r["errors"] and "a" in r["graph"]
    for op in (5, "", None):
        reply = ws.raw(json.dumps({"id": 99, "op": op}))
        assert reply["ok"] is False and "`op`" in reply["error"] and reply["re"] == 99, reply
    assert ws.ok("pose.state")["current"] == "Stand"
    _no_traceback(running["log"])


def test_non_finite_angles_are_refused_with_the_joint_named(running, ws):
    ws.ok("pose.new", name="NanTest")
    before = ws.ok("pose.state")["full"]["left_knee"]
    for op, kw in (("pose.set_joints", {"angles": {"left_knee": "nan"}}),
                   ("pose.set_joints", {"angles": {"left_knee": "inf"}}),
                   ("pose.set_joints", {"angles": {"left_knee": True}}),
                   ("pose.set_joints", {"angles": {"right_elbow": 30, "left_knee": "nan"}}),
                   ("pose.set_joint", {"joint": "left_knee", "deg": "nan"}),
                   ("pose.set_joint", {"joint": "left_knee", "deg": None})):
        ws.refused(op, "left_knee", "finite", **kw)
    st = ws.ok("pose.state")
    assert st["full"]["left_knee"] == before and st["full"]["right_elbow"] != 30   # a bad one changes nothing
    ws.ok("pose.set_joints", angles={"left_knee": -40})
    saved = ws.ok("pose.save", name="NanTest")
    assert saved["saved"].startswith(str(running["project"]))
    ws.ok("pose.delete", name="NanTest")


def test_pose_names_are_limited_as_pose_events_are(running, ws):
    from gambol.sim.poses import MAX_NAME_CHARS

    ws.refused("pose.new", "at most", name="A" * 100_000)
    ws.refused("pose.new", "at most", name="A" * (MAX_NAME_CHARS + 1))
    ws.refused("pose.new", "letters, digits", name="Evil\nname: {x")
    ws.refused("pose.new", "letters, digits", name="Évé")
    ws.refused("pose.new", "letters, digits", name="../../pwned")
    ws.refused("pose.new", "pose key", name="joints")
    ws.refused("pose.duplicate", "at most", name="Stand", new_name="B" * 100_000)
    ws.refused("pose.rename", "at most", name="Stand", new_name="B" * 100_000)
    long_ok = "L" * MAX_NAME_CHARS
    assert ws.ok("pose.new", name=long_ok)["current"] == long_ok
    ws.ok("pose.delete", name=long_ok)
    names = [p["name"] for p in ws.ok("pose.state")["poses"]]
    assert all(len(n) <= MAX_NAME_CHARS for n in names)


def test_seq_open_reads_only_the_project_and_the_shipped_library(running, ws):
    from gambol.sequence.loader import SEQUENCES_DIR

    project, outside = running["project"], running["tmp"] / "outside.yaml"
    for name in (str(outside), str(project / ".." / "outside.yaml"), "../outside.yaml", "/etc/passwd",
                 "../../../../etc/passwd"):
        err = ws.refused("seq.open", "project", name=name)
        assert "SECRET" not in err
    (project / "sequences" / "link.yaml").symlink_to(outside)
    ws.refused("seq.open", "project", name=str(project / "sequences" / "link.yaml"))
    assert ws.ok("seq.open", name="mine")["origin"] == "project"
    assert ws.ok("seq.open", name=str(project / "sequences" / "mine.yaml"))["origin"] == "project"
    assert ws.ok("seq.open", name="sequences/mine.yaml")["origin"] == "project"
    assert ws.ok("seq.open", name="walk2d")["origin"] == "shipped"
    r = ws.ok("seq.open", name=str(SEQUENCES_DIR / "walk2d.yaml"))
    assert r["origin"] == "shipped" and r["graph"]


def test_pose_thumbs_is_capped_per_request(running, ws):
    from gambol.studio.session import MAX_THUMBS

    t0 = time.monotonic()
    ws.refused("pose.thumbs", f"at most {MAX_THUMBS}", names=["Stand"] * 20_000)
    assert time.monotonic() - t0 < 5.0
    thumbs = ws.ok("pose.thumbs", names=["Stand", "Kick", "Nope"] * (MAX_THUMBS // 3))
    assert set(thumbs) == {"Stand", "Kick"} and thumbs["Stand"]


def test_replies_are_strict_json_even_with_a_non_finite_number():
    from gambol.studio.server import _dumps

    text = _dumps({"ok": True, "result": {"margin": float("nan"), "com": [1.0, float("inf")]}})
    assert _strict(text) == {"ok": True, "result": {"margin": None, "com": [1.0, None]}}


def test_a_journal_with_a_nan_angle_is_set_aside_not_restored(tmp_path):
    from gambol.studio.session import Session

    journal = tmp_path / ".gambol-studio" / "journal-humanoid.json"
    journal.parent.mkdir()
    journal.write_text('{"character": "humanoid", "current": "Bad", "deleted": [], "dirty": [{"name": "Bad", '
                       '"angles": {"left_knee": NaN, "neck_y": 3}, "dirty": true}]}')
    s = Session(tmp_path)
    assert s.restored == 0 and "Bad" not in s.docs
    assert any("journal" in e and "left_knee" in e for e in s.load_errors), s.load_errors
    assert journal.with_suffix(".bad").is_file()
    json.dumps(s.state(), allow_nan=False)
