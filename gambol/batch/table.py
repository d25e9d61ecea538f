"""The batch's table (one row a run, in grid order) and its summary: dotted report fields, CSV and Parquet."""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from pathlib import Path
from typing import Any

# what a row shows by default: what a run did, none of it timing (the table must not depend on --jobs)
DEFAULT_FIELDS = ("sim_time", "steps", "measurements.falls", "measurements.min_root_height",
                  "measurements.max_push_N", "measurements.state_hash")
MISSING = None


def parse_fields(text: str | None) -> list[str]:
    if not text:
        return list(DEFAULT_FIELDS)
    fields = [f.strip() for f in text.split(",") if f.strip()]
    if not fields:
        raise ValueError(f"--fields {text!r}: expected a,b.c,...")
    return fields


def get_field(report: dict[str, Any], path: str) -> Any:
    """The value at a dotted path (`measurements.falls`, `node_reports.balance.updates`, `bodies.Torso.2`);
    None where the report has no such field."""
    node: Any = report
    for part in path.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.lstrip("-").isdigit() and -len(node) <= int(part) < len(node):
            node = node[int(part)]
        else:
            return MISSING
    return node


def has_field(report: Any, path: str) -> bool:
    """Whether the report has the dotted path at all (a null value counts: it is there)."""
    head, _, last = path.rpartition(".")
    parent = get_field(report, head) if head else report
    if isinstance(parent, dict):
        return last in parent
    return isinstance(parent, list) and last.lstrip("-").isdigit() and -len(parent) <= int(last) < len(parent)


def suggest(report: Any, path: str) -> str:
    """For a dotted path the report lacks: ' (did you mean 'a.b'?)' naming the closest keys where the path
    leaves the report, or what is there instead; '' when nothing is close."""
    import difflib

    node: Any = report
    parts = path.split(".")
    for i, part in enumerate(parts):
        head = ".".join(parts[:i])
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.lstrip("-").isdigit() and -len(node) <= int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict):
            near = difflib.get_close_matches(part, [str(k) for k in node], n=3, cutoff=0.6)
            if not near:
                return ""
            return " (did you mean " + " or ".join(repr(".".join([*parts[:i], k])) for k in near) + "?)"
        elif isinstance(node, list):
            return f" ('{head}' is a list of {len(node)})"
        else:
            kind = {bool: "a boolean", int: "a number", float: "a number", str: "a string"}.get(type(node), "null")
            return f" ('{head}' is {kind}, with no fields)" if head else ""
    return ""


def cell(value: Any) -> Any:
    """A table cell: scalars as they are, lists and mappings as compact JSON."""
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return value


def columns(label_keys: list[str], fields: list[str]) -> list[str]:
    return ["index", *label_keys, "status", "error", "attempts", *fields]


def to_csv(rows: list[dict[str, Any]], cols: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else _csv_text(r.get(c)) for c in cols])
    return buf.getvalue()


def _csv_text(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)  # every digit: two tables compare equal only if the numbers do
    return str(v)


def write_table(rows: list[dict[str, Any]], cols: list[str], out: Path) -> list[Path]:
    """table.csv always; table.parquet too when pyarrow is installed. The written files."""
    written = [out / "table.csv"]
    tmp = out / ".table.csv.tmp"
    tmp.write_text(to_csv(rows, cols))
    tmp.replace(written[0])
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    data = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds == {int} and any(v is not None and not -2**63 <= v < 2**63 for v in vals):
            data[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())  # beyond int64: text
        elif kinds and kinds <= {int, float} and not any(isinstance(v, bool) for v in vals):
            data[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64()) if float in kinds \
                else pa.array(vals, pa.int64())
        elif kinds == {bool}:
            data[c] = pa.array(vals, pa.bool_())
        else:
            data[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())
    tmp = out / ".table.parquet.tmp"   # never a half-written table.parquet (a kill, a full disk)
    pq.write_table(pa.table(data), tmp)
    tmp.replace(out / "table.parquet")
    written.append(out / "table.parquet")
    return written


def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(v):
        return float(v)
    return None


def summarize(rows: list[dict[str, Any]], fields: list[str]) -> dict[str, Any]:
    """Counts by status and, for each numeric field, min / median / max over the runs that have it."""
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    out: dict[str, Any] = {"runs": len(rows), "ok": counts.get("ok", 0),
                           "failed": len(rows) - counts.get("ok", 0) - counts.get("pending", 0),
                           "by_status": dict(sorted(counts.items())), "fields": {}}
    for f in fields:
        nums = [n for n in (_number(r.get(f)) for r in rows if r["status"] == "ok") if n is not None]
        if nums:
            out["fields"][f] = {"n": len(nums), "min": min(nums), "median": statistics.median(nums), "max": max(nums)}
    return out


def summary_text(s: dict[str, Any]) -> str:
    lines = [f"{s['runs']} runs: {s['ok']} ok, {s['failed']} failed"
             + (f" ({', '.join(f'{k} {v}' for k, v in s['by_status'].items() if k != 'ok')})" if s['failed'] else "")]
    if s["fields"]:
        width = max(len(f) for f in s["fields"])
        lines.append(f"  {'field':<{width}}  {'min':>12} {'median':>12} {'max':>12}")
        for f, st in s["fields"].items():
            lines.append(f"  {f:<{width}}  {st['min']:>12.6g} {st['median']:>12.6g} {st['max']:>12.6g}")
    return "\n".join(lines)
