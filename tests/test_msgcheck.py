"""The fast decoding path's checks in C (gambol/_msgcheck.c) against their Python reference
(codec._fast_decoder_py): the same result, the same conversions and the same refusals, on the shared test
vectors and on every field of every kind given values of the wrong shape."""

from __future__ import annotations

import copy
import shutil
from importlib import resources
from typing import Any

import msgpack
import numpy as np
import pytest

from gambol import codec

needs_c = pytest.mark.skipif(codec._msgcheck is None, reason="gambol._msgcheck not built")


def test_the_extension_is_built_where_a_compiler_is() -> None:
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler here: the Python path is expected")
    assert codec._msgcheck is not None, "a C compiler is here but gambol._msgcheck was not built (setup.py)"
    assert type(codec._fast_decoders()["State"]).__name__ == "Checker"


def _vectors() -> list[dict[str, Any]]:
    root = resources.files("gambol.messages").joinpath("vectors")
    out = []
    for entry in sorted(root.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".msgpack"):
            try:
                obj = msgpack.unpackb(entry.read_bytes(), raw=False, strict_map_key=False)
            except (ValueError, msgpack.UnpackException):
                continue  # a vector of bytes that are not msgpack: decode refuses it before any check
            if isinstance(obj, dict):
                out.append(obj)
    return out


_ODD_VALUES: list[Any] = [None, True, 0, 1, -3, 2.5, "", "x", b"", b"\x00" * 7, b"\x00" * 16, [], ["a", 1],
                          ["a", "b"], [1, 2], [True], [{}], [{"a": 1}, 3], {}, {1: 2}, {"a": [1]}]


def _variants(obj: dict[str, Any]) -> list[dict[str, Any]]:
    """The message, and for each field: left out, and given each odd value; an extra field; a non-dict."""
    out = [copy.deepcopy(obj)]
    for name in list(obj):
        gone = copy.deepcopy(obj)
        del gone[name]
        out.append(gone)
        for v in _ODD_VALUES:
            odd = copy.deepcopy(obj)
            odd[name] = copy.deepcopy(v)
            out.append(odd)
    extra = copy.deepcopy(obj)
    extra["not_a_field"] = 1
    out.append(extra)
    return out


def _outcome(check: Any, obj: Any) -> tuple[str, Any]:
    try:
        return "ok", check(obj)
    except codec._Slow:
        return "slow", obj  # what was converted in place before the refusal: decode unpacks again, but compare


def _same(a: Any, b: Any) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return (a.dtype == b.dtype and a.shape == b.shape and a.flags.writeable == b.flags.writeable
                and a.flags.c_contiguous == b.flags.c_contiguous and a.flags.aligned == b.flags.aligned
                and a.tobytes() == b.tobytes() and type(a.base) is type(b.base) and a.base == b.base)
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and a != a:
        return b != b
    return a == b


@needs_c
def test_c_and_python_checks_agree_on_every_vector_and_every_bad_field() -> None:
    vectors = _vectors()
    assert len(vectors) >= 10, "the shared test vectors were not found"
    kinds_seen, compared, refused = set(), 0, 0
    for vec in vectors:
        kind = codec.schema().get(vec.get("kind"))  # type: ignore[arg-type]
        if kind is None:
            continue
        kinds_seen.add(kind.name)
        c_check, py_check = codec._fast_decoder(kind), codec._fast_decoder_py(kind)
        for v in _variants(vec):
            rc, oc = _outcome(c_check, copy.deepcopy(v))
            rp, op = _outcome(py_check, copy.deepcopy(v))
            assert rc == rp, f"{kind.name} {v!r}: C says {rc}, Python says {rp}"
            assert _same(oc, op), f"{kind.name} {v!r}: C gives {oc!r}, Python {op!r}"
            compared += 1
            refused += rc == "slow"
    assert {"State", "PoseTarget"} <= kinds_seen
    assert refused > compared // 2 > 0  # most variants are bad: the refusals were exercised, not only passes


@needs_c
def test_a_full_state_gets_the_same_arrays_and_defaults() -> None:
    """A State as the sim packs it, and one that leaves every optional field out: each f64s becomes a
    read-only float64 view of its bytes, each absent optional field its default, a float given as an int a
    float, in C as in Python."""
    kind = codec.schema()["State"]
    full = {"kind": "State", "seq": 3, "stamp": 1, "source": "sim", "tick": 5, "time": 0.01,
            "joint_names": ["a", "b"], "q": np.array([1.0, 2.0]).tobytes(), "dq": np.zeros(2).tobytes(),
            "target": b"", "owner": [0, -1], "layers": ["base"], "body_names": ["p"],
            "body_pos": np.arange(3.0).tobytes(), "body_quat": np.array([1.0, 0, 0, 0]).tobytes(),
            "root_vel": np.zeros(6).tobytes(), "com": np.ones(3).tobytes(), "com_vel": np.ones(3).tobytes(),
            "support": b"", "contacts": [{"a": "x", "b": "y", "force": 1.0}], "attachments": [],
            "modifiers": {"planar": {}}, "standing_height": 1, "barrier": {"c": {"targets": 1}}}
    required = {f.name for f in kind.fields if f.required} | set(codec.HEADER_FIELDS)
    bare = {k: v for k, v in full.items() if k in required}
    for msg in (full, bare):
        rc, oc = _outcome(codec._fast_decoder(kind), copy.deepcopy(msg))
        rp, op = _outcome(codec._fast_decoder_py(kind), copy.deepcopy(msg))
        assert rc == rp == "ok" and _same(oc, op)
        assert type(oc["stamp"]) is float and oc["q"].flags.writeable is False
        assert oc["q"].tolist() == [1.0, 2.0]
    # and the whole decode of a real payload, both ways
    payload = codec.encode("State", 1, 0.5, "sim", {k: v for k, v in full.items() if k not in codec.HEADER_FIELDS})
    got = codec.decode("state", payload)
    want = codec._fast_decoder_py(kind)(msgpack.unpackb(payload, raw=False, strict_map_key=True))
    assert _same(got, want)


@needs_c
def test_the_checker_refuses_a_bad_construction_and_a_bad_call() -> None:
    from gambol import _msgcheck

    with pytest.raises(ValueError, match="unknown field type"):
        _msgcheck.Checker((("a", "nope", True, None),), codec._Slow, codec._LE_F8, codec._f64s_default)
    with pytest.raises(TypeError):
        _msgcheck.Checker((("a", "int", True, None),), codec._Slow, np.dtype("<f4"), codec._f64s_default)
    with pytest.raises(TypeError):
        _msgcheck.Checker((("a", "int", True, None),), "not an exception", codec._LE_F8, codec._f64s_default)
    check = _msgcheck.Checker((("a", "int", True, None),), codec._Slow, codec._LE_F8, codec._f64s_default)
    with pytest.raises(TypeError):
        check()
    with pytest.raises(codec._Slow):
        check([("a", 1)])  # not a dict
    assert check({"a": 1}) == {"a": 1}


@needs_c
def test_the_checker_applies_finite_and_sizes_as_the_python_path() -> None:
    """The schema's checks on values in C (finite, size, multiple_of, empty_ok) refuse what the generated
    Python path refuses, on a State made to break each of them."""
    kind = codec.schema()["State"]
    c_check, py_check = codec._fast_decoder(kind), codec._fast_decoder_py(kind)
    base = msgpack.unpackb((resources.files("gambol.messages") / "vectors" / "state_full.msgpack").read_bytes(),
                           raw=False)
    cases = [{}, {"stamp": float("nan")}, {"stamp": float("inf")}, {"time": float("-inf")}, {"stamp": 3},
             {"standing_height": float("nan")}, {"target": b"", "owner": [], "root_vel": b"", "support": b""},
             {"support": np.zeros(3).tobytes()}, {"owner": [0]}, {"body_names": ["a"]}, {"joint_names": []},
             {"com": np.array([0.0, 1e308, np.nan]).tobytes()}, {"root_vel": np.zeros(7).tobytes()}]
    for f in kind.fields:
        if f.type == "f64s":
            vals = np.frombuffer(base[f.name], "<f8")
            cases += [{f.name: np.append(vals, 0.0).tobytes()},
                      {f.name: np.append(vals, np.inf).tobytes()},
                      {f.name: np.append(vals[1:], np.nan).tobytes()}]
    outcomes = set()
    for change in cases:
        msg = {**base, **change}
        rc, oc = _outcome(c_check, copy.deepcopy(msg))
        rp, op = _outcome(py_check, copy.deepcopy(msg))
        assert rc == rp, f"{change}: C says {rc}, Python says {rp}"
        assert _same(oc, op), change
        outcomes.add(rc)
    assert outcomes == {"ok", "slow"}
    from gambol import _msgcheck

    with pytest.raises(ValueError, match="size_k"):
        _msgcheck.Checker((("a", "f64s", True, None, True, -1, None, 0, False),), codec._Slow, codec._LE_F8,
                          codec._f64s_default)
    sized = _msgcheck.Checker((("n", "strs", True, None), ("a", "f64s", True, None, True, 2, "n", 0, False)),
                              codec._Slow, codec._LE_F8, codec._f64s_default)
    assert sized({"n": ["x"], "a": np.zeros(2).tobytes()})["a"].tolist() == [0.0, 0.0]
    for bad in ({"n": ["x"], "a": np.zeros(3).tobytes()}, {"n": "x", "a": np.zeros(2).tobytes()},
                {"n": ["x"], "a": np.array([0.0, np.nan]).tobytes()}):
        with pytest.raises(codec._Slow):
            sized(bad)
