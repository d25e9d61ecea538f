"""`gambol node list | topic list | topic echo | topic hz`: look inside a live graph (docs/cli.md).

Everything here talks about live graphs only: a run whose supervisor is gone is reported as ended at once,
never listened to. `node list` and `topic list` read graph.json and import nothing heavy (no zmq, numpy,
mujoco), so they answer at once; echo and hz import the bus when they subscribe.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from gambol.rundirs import LOCK_NAME, bounded_copy, default_run_base, pid_alive, run_dir_locked
from gambol.suggest import did_you_mean


def _well_known_kinds() -> dict[str, str]:
    """topic -> kind from the schema's topic table (messages/schema.yaml), read with yaml alone: `topic list`
    answers without importing the codec (numpy, msgpack)."""
    from importlib import resources

    import yaml

    doc = yaml.safe_load(resources.files("gambol.messages").joinpath("schema.yaml").read_text())
    kinds = {t: row["kind"] for t, row in (doc.get("topics") or {}).items() if row.get("kind")}
    # a character's topics (`red/attach`, docs/multi.md) have their plain topic's kind: "*/attach" here
    kinds.update({f"*/{t}": kinds[t] for t in doc.get("character_topics") or () if t in kinds})
    return kinds


ARRAY_SHOWN = 6  # values of a long array that echo prints before its summary


class CliError(Exception):
    """A user-facing failure: the CLI prints the message alone (no traceback) and exits with ``code``: 1 for
    the state of things (no graph running, an unreadable graph.json), 2 for a mistake in what was asked (a topic
    no node publishes, a field a message lacks: docs/cli.md's exit codes)."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def _json_type(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null",
            int: "a number", float: "a number"}.get(type(v), type(v).__name__)


def _graph_problem(g: Any) -> str | None:
    """What is wrong with a decoded graph.json for these commands (the fields they read), or None."""
    if not isinstance(g, dict):
        return f"{_json_type(g)} instead of an object"
    pid = g.get("supervisor_pid")
    if pid is not None and (isinstance(pid, bool) or not isinstance(pid, int)):
        return f"supervisor_pid is {_json_type(pid)}, not a pid"
    for section in ("nodes", "topics"):
        if not isinstance(g.get(section), dict):
            return f"no '{section}' object" if section not in g else f"'{section}' is {_json_type(g[section])}"
    for nid, n in g["nodes"].items():
        if not isinstance(n, dict):
            return f"node '{nid}' is {_json_type(n)}, not an object"
        for key, types in (("pid", (int, type(None))), ("status", (str,)), ("restarts", (int,)),
                           ("executable", (str,))):
            if key not in n:
                return f"node '{nid}' has no '{key}'"
            if not isinstance(n[key], types) or isinstance(n[key], bool):
                return f"node '{nid}': '{key}' is {_json_type(n[key])}"
    for t, info in g["topics"].items():
        if not isinstance(info, dict):
            return f"topic '{t}' is {_json_type(info)}, not an object"
        for key in ("publishers", "subscribers", "endpoints"):
            if key not in info and key != "endpoints":
                return f"topic '{t}' has no '{key}'"
            v = info.get(key, [])
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                return f"topic '{t}': '{key}' is not a list of strings"
    return None


def graph_running(d: Path, g: dict[str, Any]) -> bool:
    """The run in `d` is live: its supervisor holds d/.lock (gambol.supervisor.lock_run_dir). A pid alone is not
    enough: it may be another process's (reused, or written by hand). Where the lock cannot be tested (no
    permission), the pid decides."""
    held = run_dir_locked(d)
    return pid_alive(g.get("supervisor_pid")) if held is None else held


def load_graph(run_dir: str | None) -> dict[str, Any]:
    """graph.json of a live run (default: the latest); CliError when there is none, it has ended, or the file is
    not one a run wrote. The run dir (links resolved) is under the key `_dir`."""
    d = Path(run_dir) if run_dir else default_run_base() / "latest"
    p = d / "graph.json"
    if not p.exists():
        raise CliError(f"no graph is running: no run at {d} (start one with 'gambol launch FILE', "
                       "or pass --run-dir DIR)")
    try:
        g = json.loads(p.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise CliError(f"{p}: unreadable graph.json ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise CliError(f"{p}: not a graph.json a run wrote (not UTF-8 text: byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise CliError(f"{p}: not a graph.json a run wrote (not JSON: {exc.msg} at line {exc.lineno} "
                       f"column {exc.colno})") from None
    except RecursionError:
        raise CliError(f"{p}: not a graph.json a run wrote (nested too deep)") from None
    problem = _graph_problem(g)
    if problem:
        raise CliError(f"{p}: not a graph.json a run wrote: {problem}")
    d = d.resolve()  # `latest` may be pointed at a newer run while echo listens: keep to this one
    if not graph_running(d, g):
        which = "the latest run" if not run_dir else "the run"
        pid = g.get("supervisor_pid")
        why = (f"its supervisor, pid {pid}, is gone" if not pid_alive(pid) else
               f"pid {pid} is running but is not its supervisor: nothing holds {d / LOCK_NAME}")
        raise CliError(f"no graph is running: {which} ('{g.get('name', '?')}', {g.get('run_dir', d)}) has ended "
                       f"({why}); start one with 'gambol launch FILE'")
    g["_dir"] = str(d)
    return g


# -- node list / topic list --------------------------------------------------------------------------------
def cmd_node_list(args: argparse.Namespace) -> int:
    g = load_graph(args.run_dir)
    print(f"graph '{g.get('name')}' (supervisor pid {g.get('supervisor_pid')}, run dir {g.get('run_dir')})")
    print(f"{'node':<16} {'pid':>8} {'alive':<6} {'status':<11} {'restarts':>8}  executable")
    for nid, n in g["nodes"].items():
        print(f"{nid:<16} {n['pid'] or '-':>8} {str(pid_alive(n['pid'])):<6} {n['status']:<11} "
              f"{n['restarts']:>8}  {n['executable']}")
    return 0


def cmd_topic_list(args: argparse.Namespace) -> int:
    g = load_graph(args.run_dir)
    topics = {t: info for t, info in sorted(g["topics"].items()) if args.all or not t.startswith("_")}
    kinds = topic_kinds(g, list(topics)) if args.show_types else {}
    for t, info in topics.items():
        kind = f" [{kinds.get(t) or '?'}]" if args.show_types else ""
        print(f"{t + kind:<32} publishers: {','.join(info['publishers']) or '-':<28} "
              f"subscribers: {','.join(info['subscribers']) or '-'}")
    return 0


def topic_kinds(g: dict[str, Any], topics: list[str], wait_s: float = 0.5) -> dict[str, str]:
    """Message kind per topic: the well-known ones by convention, others from the first message heard
    (listening at most `wait_s`; a topic nobody published on in that time stays unknown)."""
    known = _well_known_kinds()
    kinds = {t: known.get(t) or known[f"*/{t.split('/', 1)[1]}"] for t in topics
             if t in known or ("/" in t and f"*/{t.split('/', 1)[1]}" in known)}
    rest = [t for t in topics if t not in kinds and g["topics"].get(t, {}).get("endpoints")]
    if not rest:
        return kinds
    from gambol.bus import Bus

    bus = Bus(f"_cli{_pid()}", None, {t: g["topics"][t]["endpoints"] for t in rest})
    try:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(t not in kinds for t in rest):
            for t, msg in bus.poll(50):
                kinds.setdefault(t, str(msg.get("kind")))
    finally:
        bus.close()
    return kinds


def _pid() -> int:
    import os

    return os.getpid()


# -- echo / hz ---------------------------------------------------------------------------------------------
def _subscribe(g: dict[str, Any], topic: str):
    info = g["topics"].get(topic)
    if not info or not info.get("endpoints"):
        published = sorted(t for t, i in g["topics"].items() if i.get("endpoints"))
        raise CliError(f"no node publishes topic '{topic}'{did_you_mean(topic, published)} "
                       f"(published topics: {', '.join(published)})", code=2)
    from gambol.bus import Bus

    return Bus(f"_cli{_pid()}", None, {topic: info["endpoints"]})


class _Liveness:
    """Checks the graph's supervisor about once a second (a dead graph ends echo/hz instead of a hang)."""

    def __init__(self, g: dict[str, Any]) -> None:
        self.g = g
        self.dir = Path(g["_dir"])
        self.next = time.monotonic() + 1.0
        self.ended = False

    def check(self) -> bool:
        now = time.monotonic()
        if now >= self.next:
            self.next = now + 1.0
            self.ended = not graph_running(self.dir, self.g)
        return not self.ended


def _scalar(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else (".nan" if math.isnan(v) else ("-.inf" if v < 0 else ".inf"))
    if isinstance(v, int):
        return str(v)
    s = str(v)
    plain = s and s.strip() == s and not any(c in s for c in ":#{}[],&*!|>'\"%@`") and s.lower() not in (
        "true", "false", "null", "yes", "no", "~")
    if any(c < " " or "\x7f" <= c <= "\x9f" for c in s):  # control characters (a terminal's ESC, CSI): escaped
        return json.dumps(s)
    try:
        float(s)
        plain = False
    except ValueError:
        pass
    return s if plain else json.dumps(s, ensure_ascii=False)


def _tolist(v: Any) -> Any:
    return v.tolist() if hasattr(v, "tolist") and not isinstance(v, (str, bytes)) else v


def _is_flat(seq: list[Any]) -> bool:
    return all(not isinstance(x, (list, dict, tuple)) for x in seq)


def _summary(seq: list[Any]) -> str:
    """A long flat array: its first values, then how many and (numbers) their range."""
    head = ", ".join(_scalar(x) for x in seq[:ARRAY_SHOWN])
    nums = [x for x in seq if isinstance(x, (int, float)) and not isinstance(x, bool)]
    rng = f", min {_scalar(float(min(nums)))}, max {_scalar(float(max(nums)))}" if len(nums) == len(seq) else ""
    return f"[{head}, ...]  # {len(seq)} values{rng}"


def to_yaml(v: Any, indent: int = 0, full: bool = False) -> list[str]:
    """Readable YAML lines of a decoded message (like `ros2 topic echo`); long arrays summarised unless
    `full`."""
    pad = " " * indent
    v = _tolist(v)
    if isinstance(v, bytes):
        return [pad + f"<{len(v)} bytes>"]
    if isinstance(v, dict):
        if not v:
            return [pad + "{}"]
        out = []
        for k, x in v.items():
            x = _tolist(x)
            key = f"{pad}{_scalar(k)}:"
            if isinstance(x, dict) and x:
                out += [key, *to_yaml(x, indent + 2, full)]
            elif isinstance(x, (list, tuple)) and x and not _is_flat(list(x)):
                out += [key, *to_yaml(list(x), indent + 2, full)]
            else:
                out.append(f"{key} {to_yaml(x, 0, full)[0]}")
        return out
    if isinstance(v, (list, tuple)):
        v = list(v)
        if _is_flat(v):
            if len(v) > ARRAY_SHOWN * 2 and not full:
                return [pad + _summary(v)]
            return [pad + "[" + ", ".join(_scalar(x) for x in v) + "]"]
        shown = v if full or len(v) <= ARRAY_SHOWN else v[:ARRAY_SHOWN]
        out = []
        for x in shown:
            lines = to_yaml(x, indent + 2, full)
            out.append(pad + "- " + lines[0][indent + 2:])
            out += lines[1:]
        if len(shown) < len(v):
            out.append(pad + f"# ... {len(v) - len(shown)} more ({len(v)} items)")
        return out
    text = _scalar(v)
    if isinstance(v, float) and text.lstrip("-").isdigit():  # a whole float field (time 0.0) reads back as a float
        text += ".0"
    return [pad + text]


def pick_field(msg: dict[str, Any], field: str) -> Any:
    """`--field NAME`: a field of the message; dots go into maps (`data.what`), numbers into arrays."""
    cur: Any = msg
    for part in field.split("."):
        cur = _tolist(cur)
        if isinstance(cur, dict) and part in cur:
            cur = cur[part]
        elif isinstance(cur, list) and part.lstrip("-").isdigit() and -len(cur) <= int(part) < len(cur):
            cur = cur[int(part)]
        else:
            known = list(cur) if isinstance(cur, dict) else []
            raise CliError(f"message {msg.get('kind', '?')} has no field '{field}'{did_you_mean(part, known)}"
                           + (f" (fields: {', '.join(known)})" if known else ""), code=2)
    return cur


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


# What echo prints of a message: nested at most this deep (a valid message is a few levels), and without --full
# strings of at most this many characters; cut with a `<truncated: ...>` marker (gambol.rundirs.bounded_copy)
ECHO_MAX_DEPTH = 32
ECHO_MAX_STR = 4096


def echo_text(value: Any, *, as_json: bool = False, full: bool = False) -> str:
    """One message as `topic echo` prints it: YAML ending in `---`, or one line of strict JSON (NaN/inf as
    null). Depth- and size-limited: a message nested 1000 deep prints truncated instead of ending echo."""
    max_str = None if full or as_json else ECHO_MAX_STR
    shown = bounded_copy(value, max_depth=ECHO_MAX_DEPTH, max_str=max_str, jsonable=as_json)
    if as_json:
        return json.dumps(shown, allow_nan=False, default=_jsonable)
    return "\n".join(to_yaml(shown, 0, full)) + "\n---"


def cmd_topic_echo(args: argparse.Namespace) -> int:
    g = load_graph(args.run_dir)
    bus = _subscribe(g, args.topic)
    alive = _Liveness(g)
    count = 1 if args.once else args.count
    n = 0
    try:
        while count == 0 or n < count:
            for _topic, msg in bus.poll(200):
                value = pick_field(msg, args.field) if args.field else msg
                print(echo_text(value, as_json=args.json, full=args.full), flush=True)
                n += 1
                if count and n >= count:
                    break
            if not alive.check():
                print(f"gambol topic echo: the graph ended ({n} message(s) on '{args.topic}')", file=sys.stderr)
                return 0 if n else 1
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
    return 0


def hz_stats(stamps: list[float]) -> dict[str, float] | None:
    """Rate and spread of arrival times (seconds): None with fewer than two."""
    if len(stamps) < 2:
        return None
    dt = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    mean = sum(dt) / len(dt)
    std = math.sqrt(sum((x - mean) ** 2 for x in dt) / len(dt))
    return {"rate_hz": 1.0 / mean if mean > 0 else float("inf"), "jitter_ms": std * 1e3,
            "min_ms": min(dt) * 1e3, "max_ms": max(dt) * 1e3}


def cmd_topic_hz(args: argparse.Namespace) -> int:
    """Like `ros2 topic hz`: a line each second over the last `--window-size` messages until Ctrl-C,
    `--count N` lines or `--duration S` seconds."""
    g = load_graph(args.run_dir)
    bus = _subscribe(g, args.topic)
    alive = _Liveness(g)
    duration = args.duration if args.duration is not None else args.window
    stamps: list[float] = []
    total = 0
    reports = 0
    start = time.monotonic()
    next_report = start + args.every
    rc = 0
    try:
        while True:
            for _t, _m in bus.poll(50):
                stamps.append(time.monotonic())
                total += 1
            del stamps[:-args.window_size]
            now = time.monotonic()
            if now >= next_report:
                next_report += args.every
                st = bus.stats[args.topic]
                s = hz_stats(stamps)
                out: dict[str, Any] = {"topic": args.topic, "messages": total, "window": len(stamps),
                                       "gaps": st.dropped, "superseded": st.superseded, **(s or {})}
                if args.json:
                    print(json.dumps(out), flush=True)
                elif s is None:
                    print(f"{args.topic}: {total} message(s) so far, no rate yet", flush=True)
                else:
                    print(f"{args.topic}: rate {s['rate_hz']:.2f} Hz  jitter {s['jitter_ms']:.2f} ms  "
                          f"min {s['min_ms']:.2f} ms  max {s['max_ms']:.2f} ms  gaps {st.dropped}  "
                          f"superseded {st.superseded}  window {len(stamps)}", flush=True)
                reports += 1
                if args.count and reports >= args.count:
                    break
                if duration is not None and now - start >= duration:
                    break
            if not alive.check():
                print(f"gambol topic hz: the graph ended ({total} message(s) on '{args.topic}')", file=sys.stderr)
                rc = 0 if total else 1
                break
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
    return rc


def add_arguments(node: argparse.ArgumentParser, topic: argparse.ArgumentParser) -> None:
    nsub = node.add_subparsers(dest="ncmd", required=True)
    q = nsub.add_parser("list", help="the nodes of the live graph: pid, alive, status, restarts")
    q.add_argument("--run-dir", help="the run to look at (default: the latest)")
    q.set_defaults(func=cmd_node_list)

    tsub = topic.add_subparsers(dest="tcmd", required=True)
    q = tsub.add_parser("list", help="the topics of the live graph with publishers and subscribers")
    q.add_argument("--run-dir", help="the run to look at (default: the latest)")
    q.add_argument("--all", action="store_true", help="include internal topics (_hb, _ack)")
    q.add_argument("-t", "--show-types", action="store_true", help="show each topic's message kind")
    q.set_defaults(func=cmd_topic_list)

    q = tsub.add_parser("echo", help="print each message on a topic as YAML until Ctrl-C")
    q.add_argument("topic")
    q.add_argument("--run-dir", help="the run to look at (default: the latest)")
    q.add_argument("--count", type=int, default=0, help="stop after N messages")
    q.add_argument("--once", action="store_true", help="print one message and stop")
    q.add_argument("--field", help="print only this field (dots go into maps: data.what)")
    q.add_argument("--full", action="store_true", help="print long arrays whole")
    q.add_argument("--json", action="store_true", help="one JSON object per line instead of YAML")
    q.set_defaults(func=cmd_topic_echo)

    q = tsub.add_parser("hz", help="the rate of a topic, a line each second until Ctrl-C")
    q.add_argument("topic")
    q.add_argument("--run-dir", help="the run to look at (default: the latest)")
    q.add_argument("--count", type=int, default=0, help="stop after N reports")
    q.add_argument("--duration", type=float, help="stop after S seconds")
    q.add_argument("--window", type=float, help=argparse.SUPPRESS)  # the old name of --duration
    q.add_argument("--every", type=float, default=1.0, help="seconds between reports (default 1)")
    q.add_argument("--window-size", type=int, default=10000, help="messages the statistics cover (default 10000)")
    q.add_argument("--json", action="store_true", help="one JSON object per report")
    q.set_defaults(func=cmd_topic_hz)
