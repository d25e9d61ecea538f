"""The C++ codec against the Python reference (gambol/codec.py) on payloads the vectors do not cover.

A seeded generator makes messages of every kind with values at msgpack's format boundaries (fixint /
uint8 / ... / int64, str8 / str16, bin8 / bin16 / bin32, nested maps, NaN, -0.0, non-ASCII text),
plus non-canonical payloads (optional fields left out, ints for floats, keys in another order) and
broken ones (missing, extra and ill-typed fields, several faults at once, truncation, trailing bytes,
invalid UTF-8). `gambol_msgtool reencode` decodes and re-encodes each in C++; the bytes must equal
Python's canonical encoding and every refusal must name the field Python names.
"""

from __future__ import annotations

import json
import math
import random
import subprocess
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from cpp_support import built_bin_dir

from gambol import codec

ROOT = Path(__file__).resolve().parents[1]
INTS = [0, 1, 31, 127, 128, 255, 256, 65535, 65536, 2**32 - 1, 2**32, 2**63 - 1,
        -1, -32, -33, -128, -129, -32768, -32769, -2**31, -2**31 - 1, -2**63]
FLOATS = [0.0, -0.0, 1.0, -2.0, 0.1, 1e300, -1e-300, math.inf, -math.inf, math.nan, 2.0**53]
TEXT = ["", "a", "é", "日本", "😀", "x" * 31, "y" * 32, "z" * 255, "w" * 256, "ü" * 40000]


@pytest.fixture(scope="session")
def cpp_bin() -> Path:
    return built_bin_dir()


def cpp_reencode(cpp_bin: Path, cases: list[tuple[str, bytes]]) -> list[dict[str, Any]]:
    lines = "".join(f"{topic}\t{payload.hex()}\n" for topic, payload in cases)
    out = subprocess.run([str(cpp_bin / "gambol_msgtool"), "reencode"], input=lines, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    results = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(results) == len(cases)
    return results


def rand_text(rng: random.Random) -> str:
    return rng.choice(TEXT[:-1]) if rng.random() < 0.97 else TEXT[-1]


def rand_scalar(rng: random.Random) -> Any:
    return rng.choice([rng.choice(INTS), rng.choice(FLOATS), rng.uniform(-10, 10), rand_text(rng), True, False,
                       None, bytes(rng.randrange(256) for _ in range(rng.choice([0, 3, 300])))])


def rand_tree(rng: random.Random, depth: int = 0) -> Any:
    roll = rng.random()
    if depth < 3 and roll < 0.25:
        return {rand_key(rng): rand_tree(rng, depth + 1) for _ in range(rng.randrange(0, 5))}
    if depth < 3 and roll < 0.4:
        return [rand_tree(rng, depth + 1) for _ in range(rng.randrange(0, 4))]
    return rand_scalar(rng)


def rand_key(rng: random.Random) -> str:
    return rng.choice(["a", "b", "force", "pos", "é", "k" * 40, "", "node", "topic"]) + str(rng.randrange(3))


def rand_value(rng: random.Random, ftype: str) -> Any:
    if ftype == "int":
        return rng.choice(INTS)
    if ftype == "float":
        return rng.choice(FLOATS + [rng.uniform(-1e3, 1e3)])
    if ftype == "bool":
        return rng.random() < 0.5
    if ftype == "str":
        return rand_text(rng)
    if ftype == "f64s":
        n = rng.choice([0, 1, 3, 28, 31, 32, 8191, 8192])  # bin8 / bin16 / bin32 boundaries
        return np.random.default_rng(rng.randrange(2**32)).uniform(-5, 5, n)
    if ftype == "strs":
        return [rand_text(rng) for _ in range(rng.choice([0, 1, 15, 16, 20]))]
    if ftype == "ints":
        return [rng.choice(INTS) for _ in range(rng.choice([0, 2, 16]))]
    if ftype == "map":
        return {rand_key(rng): rand_tree(rng, 1) for _ in range(rng.choice([0, 1, 3, 16]))}
    if ftype == "maps":
        return [{rand_key(rng): rand_tree(rng, 1) for _ in range(rng.randrange(0, 4))} for _ in range(rng.randrange(4))]
    return rand_tree(rng)


def rand_message(rng: random.Random, kind: str = "") -> tuple[str, dict[str, Any], int, float, str]:
    kind = kind or rng.choice(sorted(codec.schema()))
    fields = {}
    for f in codec.schema()[kind].fields:
        if f.required or rng.random() < 0.7:
            fields[f.name] = rand_value(rng, f.type)
    fit_checks(rng, kind, fields)
    return kind, fields, rng.choice([1, 2, 127, 128, 70000, 2**40]), rng.choice(FLOATS[:7] + [12.5]), rand_text(rng)


def fit_checks(rng: random.Random, kind: str, fields: dict[str, Any]) -> None:
    """Make the values pass the schema's checks on values (finite, size, multiple_of): a valid message."""
    for f in codec.schema()[kind].fields:
        if f.name not in fields:
            continue
        if f.finite and f.type == "float" and not math.isfinite(fields[f.name]):
            fields[f.name] = rng.choice(FLOATS[:7] + [2.0**53])
        if f.size is None and f.multiple_of < 2:
            continue
        n = len(fields[f.name])
        if f.size is not None:
            k, ref = f.size
            n = k if ref is None else k * len(fields[ref])
            if f.empty_ok and rng.random() < 0.3:
                n = 0
        if f.multiple_of > 1:
            n -= n % f.multiple_of
        if f.type == "f64s":
            fields[f.name] = np.random.default_rng(rng.randrange(2**32)).uniform(-5, 5, n)
        else:
            fields[f.name] = [rand_text(rng) if f.type == "strs" else rng.choice(INTS) for _ in range(n)]


def test_random_valid_messages_reencode_to_pythons_bytes(cpp_bin: Path) -> None:
    rng = random.Random(20261213)
    cases, expected = [], []
    for _ in range(400):
        kind, fields, seq, stamp, source = rand_message(rng)
        payload = codec.encode(kind, seq, stamp, source, fields)
        cases.append(("t", payload))
        expected.append(payload)
    # Non-canonical: only what is required, ints where floats go, the keys shuffled.
    for _ in range(200):
        kind, fields, seq, stamp, source = rand_message(rng)
        raw = {"kind": kind, "seq": seq, "stamp": rng.choice([0, 3, -7, 0.5]), "source": source}
        for f in codec.schema()[kind].fields:
            if f.name in fields and (f.required or rng.random() < 0.5):
                v = fields[f.name]
                if f.type == "float" and rng.random() < 0.5:
                    v = rng.choice([0, 1, -5, 2**40])
                raw[f.name] = v.tobytes() if isinstance(v, np.ndarray) else v
        items = list(raw.items())
        rng.shuffle(items)
        payload = msgpack.packb(dict(items), use_bin_type=True)
        dec = codec.decode("t", payload)
        body = {k: v for k, v in dec.items() if k not in codec.HEADER_FIELDS}
        cases.append(("t", payload))
        expected.append(codec.encode(kind, dec["seq"], dec["stamp"], dec["source"], body))
    results = cpp_reencode(cpp_bin, cases)
    bad = [(i, r) for i, (r, want) in enumerate(zip(results, expected, strict=True))
           if not r["ok"] or bytes.fromhex(r["hex"]) != want]
    assert not bad, f"{len(bad)} of {len(cases)} differ, first: {bad[0]}"
    assert {r["kind"] for r in results} == set(codec.schema()), "every kind must have been exercised"


WRONG = {
    "int": ["x", True, 1.5, None, [1]],
    "float": ["x", True, None, [1.0]],
    "bool": [1, 0, "true", None],
    "str": [5, b"bytes", None, ["a"]],
    "f64s": [[1.0], b"\x00" * 7, b"\x00" * 9, "", 3.0],
    "strs": [["a", 1], "a", [b"a"], [None]],
    "ints": [[1, True], [1.5], "1", [None]],
    "map": [[1], "x", None, 5],
    "maps": [[{"a": 1}, 5], {"a": 1}, [[1]]],
    "any": [],
}


def python_error_field(topic: str, payload: bytes) -> str | None:
    try:
        codec.decode(topic, payload)
    except codec.DecodeError as exc:
        return exc.field
    return None


def test_broken_payloads_name_the_same_field_as_python(cpp_bin: Path) -> None:
    rng = random.Random(7)
    cases: list[tuple[str, bytes]] = []
    for i in range(700):  # the last 200 States: the kind with checks on values (finite, size)
        kind, fields, seq, stamp, source = rand_message(rng, "State" if i >= 500 else "")
        spec = codec.schema()[kind]
        raw: dict[Any, Any] = {"kind": kind, "seq": seq, "stamp": stamp, "source": source}
        for f in spec.fields:
            if f.name in fields:
                v = fields[f.name]
                raw[f.name] = v.tobytes() if isinstance(v, np.ndarray) else v
        for _ in range(rng.choice([1, 1, 2, 3])):  # one fault, or several: which one is named matters
            fault = rng.choice(["drop", "extra", "wrong", "wrong", "kind", "header", "nonfinite", "resize"])
            names = [f for f in spec.fields]
            if fault == "drop" and names:
                raw.pop(rng.choice(names).name, None)
            elif fault == "extra":
                raw[rng.choice(["zz", "aa", "force", "q2", "Kind"])] = rand_scalar(rng)
            elif fault == "wrong" and names:
                f = rng.choice(names)
                if WRONG[f.type]:
                    raw[f.name] = rng.choice(WRONG[f.type])
            elif fault == "nonfinite":  # a value the schema wants finite (the stamp, State's physical state)
                f = rng.choice([f for f in spec.fields if f.finite] + [codec._HEADER[2]])
                bad = rng.choice([math.nan, math.inf, -math.inf])
                if f.type == "float":
                    raw[f.name] = bad
                else:
                    vals = np.frombuffer(raw.get(f.name, b""), "<f8").copy() if isinstance(raw.get(f.name), bytes) \
                        else np.zeros(0)
                    raw[f.name] = np.append(vals, bad)[-max(1, len(vals)):].tobytes()
            elif fault == "resize":  # an array of the wrong size, or names that no longer fit the arrays
                sized = [f for f in spec.fields if f.size is not None or f.multiple_of > 1]
                if sized:
                    f = rng.choice(sized + [f for f in spec.fields if f.type == "strs"])
                    v = raw.get(f.name)
                    if isinstance(v, bytes):
                        raw[f.name] = v + b"\x00" * 8 if rng.random() < 0.5 or not v else v[:-8]
                    elif isinstance(v, list):
                        raw[f.name] = v + v[:1] if rng.random() < 0.5 or not v else v[:-1]
            elif fault == "kind":
                raw["kind"] = rng.choice(["Teleport", "state", 5, None, ""])
            elif fault == "header":
                h = rng.choice(codec.HEADER_FIELDS)
                if rng.random() < 0.5:
                    raw.pop(h, None)
                else:
                    raw[h] = rng.choice([True, "1", None, 1.5, [1]])
        cases.append(("bad", msgpack.packb(raw, use_bin_type=True)))
    # Whole-payload faults.
    good = codec.encode("Attach", 1, 0.0, "AAAA", {"op": "attach", "link": "L", "obj": "O"})
    cases += [("bad", good[:k]) for k in range(0, len(good), 7)]
    cases += [("bad", good + b"\x00"), ("bad", good.replace(b"AAAA", b"\xff\xfe\xfd\xfc")),
              ("bad", good.replace(b"AAAA", b"\xed\xa0\x80A")),  # a UTF-16 surrogate: not UTF-8
              ("bad", msgpack.packb({1: 2})), ("bad", msgpack.packb([1, 2])), ("bad", b""),
              ("bad", msgpack.packb({"kind": "Event", "seq": 1, "stamp": 0.0, "source": "x", "event": "e",
                                     "t": 0.0, "data": {"nested": {3: "int key"}}}))]
    results = cpp_reencode(cpp_bin, cases)
    mismatches, refused = [], 0
    for (topic, payload), r in zip(cases, results, strict=True):
        want = python_error_field(topic, payload)
        if want is None:
            ok = r["ok"] and bytes.fromhex(r["hex"]) == _canonical(payload)
        else:
            refused += 1
            ok = not r["ok"] and r["field"] == want and f"topic '{topic}'" in r["error"]
        if not ok:
            mismatches.append({"python": want, "cpp": r, "payload": payload.hex()[:200]})
    assert not mismatches, f"{len(mismatches)} mismatches, first: {mismatches[0]}"
    assert refused > 400, "the generator must mostly make broken payloads"


def _canonical(payload: bytes) -> bytes:
    dec = codec.decode("t", payload)
    body = {k: v for k, v in dec.items() if k not in codec.HEADER_FIELDS}
    return codec.encode(dec["kind"], dec["seq"], dec["stamp"], dec["source"], body)


def test_codec_speed_is_measured(cpp_bin: Path) -> None:
    vec = ROOT / "messages" / "vectors" / "state_full.msgpack"
    out = subprocess.run([str(cpp_bin / "gambol_msgtool"), "bench", str(vec), "2000"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["kind"] == "State" and r["bytes"] == vec.stat().st_size
    # A loose bound that still fails for a pathological codec (the measured figure is in docs/cpp.md).
    assert 0 < r["decode_us"] < 1000 and 0 < r["encode_us"] < 1000, r


def test_cpp_reads_the_same_topic_table_and_layers_as_python(cpp_bin: Path) -> None:
    """One definition (messages/schema.yaml): the generated C++ table equals gambol.codec's, row by row."""
    out = subprocess.run([str(cpp_bin / "gambol_msgtool"), "topics"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    cpp = json.loads(out.stdout)

    def row(spec: codec.TopicSpec) -> dict:
        return {"kind": spec.kind, "policy": spec.policy, "hwm": spec.hwm, "max_bytes": spec.max_bytes,
                "burst": spec.burst}

    assert cpp["layers"] == list(codec.layers())
    assert cpp["defaults"] == row(codec.topic_defaults())
    assert cpp["topics"] == {name: row(spec) for name, spec in codec.topics().items()}
    assert cpp["topics"]["targets"]["policy"] == "queued"  # the two runtimes once disagreed on it
