"""Encode and decode gambol messages, validated against ``messages/schema.yaml``.

A decoded message is a plain ``dict``: header fields (``kind``, ``seq``, ``stamp``, ``source``) plus
the fields of its kind; ``f64s`` fields come out as read-only ``numpy.ndarray`` of float64 (a view
on the payload bytes, so decoding a state message does not copy its arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import msgpack
import numpy as np
import yaml

HEADER_FIELDS = ("kind", "seq", "stamp", "source")
TYPES = ("int", "float", "bool", "str", "f64s", "strs", "ints", "map", "maps", "any")


class DecodeError(ValueError):
    """A payload that does not match the schema. ``field`` names the offending field ('' for the whole payload)."""

    def __init__(self, topic: str, field: str, reason: str) -> None:
        self.topic = topic
        self.field = field
        self.reason = reason
        where = f"field '{field}'" if field else "payload"
        super().__init__(f"topic '{topic}': {where}: {reason}")


class EncodeError(ValueError):
    pass


@dataclass(frozen=True)
class Field:
    name: str
    type: str
    required: bool
    default: Any
    finite: bool = False  # schema `finite: true`: NaN and +-inf refused (float, f64s)
    size: tuple[int, str | None] | None = None  # schema `size`: (K, NAME) K per name of NAME, (N, None) exactly N
    multiple_of: int = 0  # schema `multiple_of`: a whole number of groups of this many values (0: any)

    @property
    def empty_ok(self) -> bool:
        """An optional field whose default is empty may be empty whatever its size says."""
        return not self.required and self.default in ("", None, [])


@dataclass(frozen=True)
class Kind:
    name: str
    fields: tuple[Field, ...]

    @property
    def names(self) -> frozenset[str]:
        return frozenset(f.name for f in self.fields)


def _default_value(ftype: str, raw: Any) -> Any:
    if ftype == "f64s":
        return np.zeros(0) if raw in ("", None) else np.asarray(raw, dtype=np.float64)
    return raw


def _field(where: str, fname: str, fdef: dict[str, Any]) -> Field:
    """One field of the schema, with its checks on values (`finite`, `size`, `multiple_of`)."""
    if fdef["type"] not in TYPES:
        raise ValueError(f"schema.yaml: {where}.{fname}: unknown type {fdef['type']!r}")
    t = fdef["type"]
    required = "default" not in fdef
    finite = fdef.get("finite", False)
    if finite not in (True, False) or (finite and t not in ("float", "f64s")):
        raise ValueError(f"schema.yaml: {where}.{fname}: finite must be true or false, on a float or f64s field")
    size, raw = None, fdef.get("size")
    if raw is not None:
        if t not in ("f64s", "ints", "strs"):
            raise ValueError(f"schema.yaml: {where}.{fname}: size is for f64s, ints and strs fields")
        if isinstance(raw, str):
            size = (1, raw)
        elif isinstance(raw, int) and not isinstance(raw, bool) and raw > 0:
            size = (raw, None)
        elif (isinstance(raw, list) and len(raw) == 2 and isinstance(raw[0], int) and not isinstance(raw[0], bool)
              and raw[0] > 0 and isinstance(raw[1], str)):
            size = (raw[0], raw[1])
        else:
            raise ValueError(f"schema.yaml: {where}.{fname}: size must be N, NAME or [K, NAME], got {raw!r}")
    mult = fdef.get("multiple_of", 0)
    if isinstance(mult, bool) or not isinstance(mult, int) or mult < 0:
        raise ValueError(f"schema.yaml: {where}.{fname}: multiple_of must be a positive integer")
    return Field(fname, t, required, None if required else fdef["default"], bool(finite), size, mult)


@cache
def schema() -> dict[str, Kind]:
    """The message kinds, parsed once from the packaged schema file."""
    text = resources.files("gambol.messages").joinpath("schema.yaml").read_text()
    doc = yaml.safe_load(text)
    kinds: dict[str, Kind] = {}
    for kname, kdef in doc["kinds"].items():
        fields = [_field(kname, fname, fdef) for fname, fdef in (kdef.get("fields") or {}).items()]
        types = {f.name: f.type for f in fields}
        for f in fields:
            if f.size is not None and f.size[1] is not None and types.get(f.size[1]) != "strs":
                raise ValueError(f"schema.yaml: {kname}.{f.name}: size names {f.size[1]!r}, not a strs field of "
                                 f"{kname}")
        kinds[kname] = Kind(kname, tuple(fields))
    return kinds


def _size_error(topic: str, obj: dict[str, Any], f: Field) -> DecodeError | None:
    """The refusal of ``obj[f.name]`` if its length breaks the field's `size` or `multiple_of`, else None."""
    n = len(obj[f.name])
    if n == 0 and f.empty_ok:
        return None
    if f.size is not None:
        k, ref = f.size
        want = k if ref is None else k * len(obj[ref])
        if n != want:
            per = "" if ref is None else f" ({k} per name of '{ref}', which has {len(obj[ref])})"
            return DecodeError(topic, f.name, f"{n} values, expected {want}{per}")
    if f.multiple_of > 1 and n % f.multiple_of:
        return DecodeError(topic, f.name, f"{n} values, not a multiple of {f.multiple_of}")
    return None


def _check(topic: str, field: Field, value: Any) -> Any:
    """Validate one decoded value; return it in its Python form."""
    t = field.type
    ok: bool
    if t == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif t == "float":
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)  # a msgpack int (64 bits) is a finite float
        ok = isinstance(value, float)
        if ok and field.finite and not math.isfinite(value):
            raise DecodeError(topic, field.name, f"{value!r} is not finite")
    elif t == "bool":
        ok = isinstance(value, bool)
    elif t == "str":
        ok = isinstance(value, str)
    elif t == "f64s":
        if not isinstance(value, bytes):
            raise DecodeError(topic, field.name, f"expected f64s (bin), got {type(value).__name__}")
        if len(value) % 8:
            raise DecodeError(topic, field.name, f"f64s length {len(value)} is not a multiple of 8")
        arr = np.frombuffer(value, dtype="<f8")
        if field.finite:
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DecodeError(topic, field.name, f"value {int(bad[0])} of {arr.size} is {float(arr[bad[0]])!r}, "
                                  "not finite")
        return arr
    elif t == "strs":
        ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
    elif t == "ints":
        ok = isinstance(value, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    elif t == "map":
        ok = isinstance(value, dict) and all(isinstance(k, str) for k in value)
    elif t == "maps":
        ok = isinstance(value, list) and all(isinstance(v, dict) for v in value)
    else:  # any
        ok = True
    if not ok:
        raise DecodeError(topic, field.name, f"expected {t}, got {type(value).__name__}")
    return value


_HEADER = (  # the schema's `header` (a stamp that is not finite is malformed; tests/test_codec_values.py: they agree)
    Field("kind", "str", True, None),
    Field("seq", "int", True, None),
    Field("stamp", "float", True, None, finite=True),
    Field("source", "str", True, None),
)


def decode(topic: str, payload: bytes) -> dict[str, Any]:
    """Decode and validate one payload. Raises :class:`DecodeError` naming topic and field."""
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several types for garbage
        raise DecodeError(topic, "", f"not msgpack ({type(exc).__name__}: {exc})") from None
    # Fast path for well-formed messages (every message in a healthy graph): exact-type checks generated per
    # kind (_fast_decoder). Anything unusual, valid or not, goes through the full checks below, which give the
    # same result for valid input and name the offending field otherwise.
    kind = obj.get("kind") if type(obj) is dict else None
    if type(kind) is str:
        fast = _fast_decoders().get(kind)
        if fast is not None:
            try:
                return fast(obj)
            except _Slow:
                obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)  # undo the partial conversions
    return _decode_checked(topic, obj)


def _decode_checked(topic: str, obj: Any) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise DecodeError(topic, "", f"expected a map, got {type(obj).__name__}")
    for f in _HEADER:
        if f.name not in obj:
            raise DecodeError(topic, f.name, "missing header field")
        obj[f.name] = _check(topic, f, obj[f.name])
    kind = schema().get(obj["kind"])
    if kind is None:
        raise DecodeError(topic, "kind", f"unknown message kind {obj['kind']!r}")
    for f in kind.fields:
        if f.name in obj:
            obj[f.name] = _check(topic, f, obj[f.name])
        elif f.required:
            raise DecodeError(topic, f.name, f"missing required field of {kind.name}")
        else:
            obj[f.name] = _default_value(f.type, f.default)
    if len(obj) != len(kind.fields) + 4:
        extra = sorted(set(obj) - kind.names - set(HEADER_FIELDS))
        raise DecodeError(topic, extra[0], f"not a field of {kind.name}")
    for f in kind.fields:  # sizes last, once every field has its type (a size may refer to a later field)
        if f.size is not None or f.multiple_of > 1:
            err = _size_error(topic, obj, f)
            if err is not None:
                raise err
    return obj


# -- the fast decoding path: exact msgpack types only (msgpack never returns subclasses) ----------------
try:  # the fast path's checks in C (setup.py builds it where a compiler is; the Python path is the reference)
    from gambol import _msgcheck
except ImportError:
    _msgcheck = None


class _Slow(Exception):
    """Not a plain well-typed value: let the full checks decide."""


_MISSING = object()
_LE_F8 = np.dtype("<f8")
_STR, _INT, _DICT = frozenset({str}), frozenset({int}), frozenset({dict})


_CHECK_SRC = {
    "int": "elif type(v) is not int: raise _Slow",
    "bool": "elif type(v) is not bool: raise _Slow",
    "str": "elif type(v) is not str: raise _Slow",
    "float": "elif type(v) is not float:\n        if type(v) is int: o[{n!r}] = float(v)\n        else: raise _Slow",
    "f64s": "elif type(v) is bytes and not len(v) & 7: o[{n!r}] = _frombuffer(v, _LE_F8)\n    else: raise _Slow",
    "strs": "elif type(v) is not list or (v and set(map(type, v)) != _STR): raise _Slow",
    "ints": "elif type(v) is not list or (v and set(map(type, v)) != _INT): raise _Slow",
    "map": "elif type(v) is not dict or (v and set(map(type, v)) != _STR): raise _Slow",
    "maps": "elif type(v) is not list or (v and set(map(type, v)) != _DICT): raise _Slow",
    "any": "",
}


def _fast_decoder(kind: Kind) -> Any:
    """The fast path's checks of one decoded map of ``kind``: in C where gambol._msgcheck is built (the same
    tests, conversions and _Slow as the Python one below, tests/test_msgcheck.py), else in Python."""
    if _msgcheck is None:
        return _fast_decoder_py(kind)
    fields = tuple((f.name, f.type, f.required, f.default, f.finite, *(f.size or (0, None)), f.multiple_of, f.empty_ok)
                   for f in list(_HEADER) + list(kind.fields))
    return _msgcheck.Checker(fields, _Slow, _LE_F8, _f64s_default)


def message_checks_in_c() -> bool:
    """Whether received messages are checked by gambol._msgcheck (else by the generated Python reference)."""
    return _msgcheck is not None


def _f64s_default(raw: Any) -> Any:
    return _default_value("f64s", raw)


def _fast_decoder_py(kind: Kind) -> Any:
    """A function checking one decoded map of ``kind`` with straight-line exact-type tests (generated once per
    kind: a loop over the fields, with a call per field, cost about twice as much on a State). It converts in
    place (f64s to arrays, int to float, absent optional fields to their defaults) and raises _Slow on anything
    it does not expect; the full checks then decide, so the two give the same result for valid input."""
    fields = list(_HEADER) + list(kind.fields)
    env: dict[str, Any] = {"_Slow": _Slow, "_M": _MISSING, "_frombuffer": np.frombuffer, "_LE_F8": _LE_F8,
                           "_STR": _STR, "_INT": _INT, "_DICT": _DICT, "_dflt": _default_value,
                           "_isfinite": math.isfinite, "_npfinite": np.isfinite}
    lines = ["def check(o):", f"    if len(o) > {len(fields)}: raise _Slow", "    g = o.get"]
    for i, f in enumerate(fields):
        lines.append(f"    v = g({f.name!r}, _M)")
        if f.required:
            lines.append("    if v is _M: raise _Slow")
        elif f.type == "f64s":
            env[f"_d{i}"] = f.default
            lines.append(f"    if v is _M: o[{f.name!r}] = _dflt('f64s', _d{i})")
        else:
            env[f"_d{i}"] = f.default
            lines.append(f"    if v is _M: o[{f.name!r}] = _d{i}")
        check = _CHECK_SRC[f.type].format(n=f.name)
        if check:
            lines.append("    " + check)
        if f.finite and f.type == "float":
            lines.append("    elif not _isfinite(v): raise _Slow")
        elif f.finite:  # f64s: checked once converted (as _msgcheck.c does)
            lines.append(f"    if not _npfinite(o[{f.name!r}]).all(): raise _Slow")
    lines.append(f"    if len(o) != {len(fields)}: raise _Slow")
    for f in fields:  # sizes last, as _decode_checked checks them
        if f.size is None and f.multiple_of < 2:
            continue
        lines.append(f"    n = len(o[{f.name!r}])")
        tests = []
        if f.size is not None:
            k, ref = f.size
            tests.append(f"n != {k}" if ref is None else f"n != {k} * len(o[{ref!r}])")
        if f.multiple_of > 1:
            tests.append(f"n % {f.multiple_of}")
        cond = " or ".join(tests)
        lines.append(f"    if n and ({cond}): raise _Slow" if f.empty_ok else f"    if {cond}: raise _Slow")
    lines.append("    return o")
    exec("\n".join(lines), env)  # noqa: S102 - source built above from the schema's names and fixed snippets
    return env["check"]


@cache
def _fast_decoders() -> dict[str, Any]:
    return {name: _fast_decoder(kind) for name, kind in schema().items()}


_SCALARS = (str, int, float, bool, type(None), bytes)


_SCALAR_TYPES = frozenset(_SCALARS)


def _plain(value: Any) -> Any:
    """Make numpy scalars/arrays inside free-form maps msgpack-friendly."""
    if type(value) in _SCALAR_TYPES:
        return value
    # scalar members are kept inline (no call per leaf: this runs on every State's contacts)
    if isinstance(value, dict):
        return {(k if type(k) is str else str(k)): (v if type(v) in _SCALAR_TYPES else _plain(v))
                for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [v if type(v) in _SCALAR_TYPES else _plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


plain = _plain  # public: the sim's State packer (gambol/sim/statepack.py) makes its free-form maps the same way


def _packer_for(field: Field):
    """A function turning a Python value into its wire form, chosen once per field."""
    t = field.type

    def f64s(v: Any) -> bytes:
        if type(v) is np.ndarray and v.dtype == _LE_F8:
            return v.tobytes()  # C order whatever the strides: what ascontiguousarray(v).tobytes() gives
        if type(v) is bytes:
            return v
        if isinstance(v, bytearray):
            return bytes(v)
        if isinstance(v, str):  # the schema writes an empty array's default as ""
            return b""
        return np.ascontiguousarray(v, dtype="<f8").tobytes()

    def strs(v: Any) -> list:
        return v if type(v) is list else [str(x) for x in v]

    def whole(v: Any) -> int:
        # int() alone would take 7.9 as 7, True as 1 and "7" as 7: a value of the wrong kind is refused instead
        if type(v) is int:
            return v
        if isinstance(v, bool | str | bytes) or (isinstance(v, float | np.floating) and not float(v).is_integer()):
            raise TypeError(f"expected an integer, got {v!r:.40}")
        return int(v)

    def ints(v: Any) -> list:
        return v if type(v) is list and (not v or set(map(type, v)) == _INT) else [whole(x) for x in v]

    def free(v: Any) -> Any:
        return _plain(v) if v else v

    return {"f64s": f64s, "float": float, "int": whole, "strs": strs, "ints": ints, "map": free, "maps": free,
            "any": free}.get(t, lambda v: v)


@cache
def _encoder(kind_name: str) -> tuple[Kind, tuple[tuple[str, Any, bool, Any], ...]]:
    kind = schema()[kind_name]
    plan = []
    for f in kind.fields:
        pack = _packer_for(f)
        plan.append((f.name, pack, f.required, None if f.required else pack(f.default)))
    return kind, tuple(plan)


_PACKER = msgpack.Packer(use_bin_type=True)
PACKER = _PACKER  # public: the sim's State packer (gambol/sim/statepack.py) packs with the same Packer


def encode(kind_name: str, seq: int, stamp: float, source: str, fields: dict[str, Any]) -> bytes:
    """Encode one message. Every schema field is written (defaults included) in schema order."""
    fast = _fast_encoders().get(kind_name)
    if fast is not None:
        try:
            wire = fast[1](seq, stamp, source, fields) if len(fields) == fast[0] \
                else fast[2](seq, stamp, source, fields)
        except (KeyError, TypeError, ValueError, OverflowError):
            pass  # a field missing, an unknown one given, a value of the wrong kind: the checks below name them
        else:
            return _pack(kind_name, wire)
    return _pack(kind_name, _encode_checked(kind_name, seq, stamp, source, fields))


def _pack(kind_name: str, wire: dict[str, Any]) -> bytes:
    try:
        return _PACKER.pack(wire)
    except (TypeError, ValueError, OverflowError) as exc:   # a free-form value msgpack cannot carry (a set, 2**70)
        raise EncodeError(f"{kind_name}: {exc}") from None


def encode_message(kind_name: str, seq: int, stamp: float, source: str,
                   fields: dict[str, Any]) -> tuple[bytes, dict[str, Any] | None]:
    """``encode`` plus, for an in-process receiver, the message ``decode`` would give for those bytes (or None).

    The in-process bus hands that message over instead of unpacking the bytes again (gambol.inprocess_bus). It is
    built from the very map that was packed: a fresh copy of its lists and maps (exactly the types msgpack
    unpacks to: anything else, a subclass or a tuple inside a free-form field's value, gives None and the
    receiver decodes the bytes), then the same generated checks decode runs. So it equals ``decode(topic,
    payload)`` value for value; its arrays are read-only views, as decoded ones are."""
    fast = _fast_encoders().get(kind_name)
    wire = None
    if fast is not None:
        try:
            wire = fast[1](seq, stamp, source, fields) if len(fields) == fast[0] \
                else fast[2](seq, stamp, source, fields)
        except (KeyError, TypeError, ValueError, OverflowError):
            pass  # a field missing, an unknown one given, a value of the wrong kind: the checks below name them
    if wire is None:
        wire = _encode_checked(kind_name, seq, stamp, source, fields)
    payload = _pack(kind_name, wire)
    try:
        return payload, _fast_decoders()[kind_name](_copy_fields(wire, _copy_plans()[kind_name]))
    except _Slow:
        return payload, None


def message_copy(msg: dict[str, Any]) -> dict[str, Any]:
    """A decoded message for one more receiver: its own map and lists, the same read-only arrays (as if the
    payload had been decoded again; ``decode`` never returns a writable array for a field that was sent)."""
    out = _copy_fields(msg, _copy_plans()[msg["kind"]])
    for k, v in out.items():
        if type(v) is np.ndarray and v.flags.writeable:  # not one decode gives (a default): its own too
            out[k] = v.copy()
    return out


def _copy_fields(msg: dict[str, Any], plan: tuple[tuple[str, bool], ...]) -> dict[str, Any]:
    """A copy of ``msg`` with its own lists and maps: a list of names or ints copied flat (the decoder's
    checks then see whether its items are exactly str / int), a free-form value deep (_wire_copy)."""
    out = dict(msg)
    for name, deep in plan:
        v = out[name]
        if deep:
            if type(v) not in _LEAF_TYPES:
                out[name] = _wire_copy(v)
        elif type(v) is list:
            out[name] = v.copy()
        else:
            raise _Slow
    return out


@cache
def _copy_plans() -> dict[str, tuple[tuple[str, bool], ...]]:
    """kind -> the fields a receiver's copy needs its own of: (name, deep) for strs / ints (flat) and map / maps /
    any (deep); scalars, strings and arrays (read-only) are shared."""
    return {name: tuple((f.name, f.type in ("map", "maps", "any")) for f in kind.fields
                        if f.type in ("strs", "ints", "map", "maps", "any"))
            for name, kind in schema().items()}


_LEAF_TYPES = frozenset({str, int, float, bool, bytes, type(None)})


def _wire_copy(v: Any) -> Any:
    """A fresh copy of a packed value as msgpack unpacks it (lists for lists and tuples, str keys only);
    _Slow for any other type (the receiver then decodes the payload itself)."""
    t = type(v)
    if t in _LEAF_TYPES:
        return v
    if t is list or t is tuple:
        return [x if type(x) in _LEAF_TYPES else _wire_copy(x) for x in v]
    if t is dict:
        out = {}
        for k, x in v.items():
            if type(k) is not str:
                raise _Slow
            out[k] = x if type(x) in _LEAF_TYPES else _wire_copy(x)
        return out
    raise _Slow


def _encode_checked(kind_name: str, seq: int, stamp: float, source: str, fields: dict[str, Any]) -> dict:
    try:
        kind, plan = _encoder(kind_name)
    except KeyError:
        raise EncodeError(f"unknown message kind {kind_name!r}") from None
    out: dict[str, Any] = {"kind": kind_name, "seq": int(seq), "stamp": float(stamp), "source": source}
    used = 0
    for name, pack, required, default in plan:
        value = fields.get(name, _MISSING)
        if value is not _MISSING:
            try:
                out[name] = pack(value)
            except (TypeError, ValueError, OverflowError) as exc:
                raise EncodeError(f"{kind_name}: field {name!r}: {exc}") from None
            used += 1
        elif required:
            raise EncodeError(f"{kind_name}: missing required field {name!r}")
        else:
            out[name] = default
    if used != len(fields):
        raise EncodeError(f"{kind_name}: unknown field(s) {sorted(set(fields) - kind.names)}")
    return out


_PACK_SRC = {"f64s": "_p{i}(f[{n!r}])", "float": "float(f[{n!r}])", "int": "_p{i}(f[{n!r}])", "str": "f[{n!r}]",
             "bool": "f[{n!r}]"}


@cache
def _fast_encoders() -> dict[str, tuple[int, Any, Any]]:
    """kind -> (number of fields, a function building the wire map when every field is given, one when some
    optional ones are left out). Generated once per kind: one dict display instead of a loop with a lookup and a
    call per field, the same map in the same order as _encode_checked builds. The second (a controller's
    target without ``tau``, say) writes the schema defaults _encode_checked writes, and raises KeyError for a
    missing required field or an unknown one (_encode_checked then names it)."""
    out = {}
    for name, kind in schema().items():
        env: dict[str, Any] = {"_M": _MISSING}
        _k, plan = _encoder(name)
        head = [f"'kind': {name!r}", "'seq': int(seq)", "'stamp': float(stamp)", "'source': source"]
        items = list(head)
        some = ["def build_some(seq, stamp, source, f):", "    g = f.get", "    used = 0"]
        for i, f in enumerate(kind.fields):
            src = _PACK_SRC.get(f.type)
            if src is None or f.type in ("f64s", "int"):
                env[f"_p{i}"] = _packer_for(f)
                src = "_p{i}(f[{n!r}])"
            items.append(f"{f.name!r}: " + src.format(i=i, n=f.name))
            if f.required:
                some += [f"    x{i} = " + src.format(i=i, n=f.name), "    used += 1"]
            else:
                env[f"_d{i}"] = plan[i][3]
                some += [f"    v = g({f.name!r}, _M)", f"    if v is _M: x{i} = _d{i}",
                         "    else:", f"        x{i} = " + src.replace("f[{n!r}]", "v").format(i=i, n=f.name),
                         "        used += 1"]
        some += ["    if used != len(f): raise KeyError",
                 "    return {" + ", ".join(head + [f"{f.name!r}: x{i}" for i, f in enumerate(kind.fields)]) + "}"]
        code = "def build(seq, stamp, source, f):\n    return {" + ", ".join(items) + "}\n" + "\n".join(some)
        exec(code, env)  # noqa: S102 - source built above from the schema's names and fixed snippets
        out[name] = (len(kind.fields), env["build"], env["build_some"])
    return out


# -- the topic table and the layer names (messages/schema.yaml `topics`, `topic_defaults`, `layers`) -----------
POLICIES = ("latest", "queued")


@dataclass(frozen=True)
class TopicSpec:
    """One row of the schema's topic table (docs/protocol.md section 6)."""

    name: str
    kind: str  # '' = any kind (a topic not in the table)
    policy: str  # latest | queued
    hwm: int  # ZeroMQ high-water mark per connection (messages)
    max_bytes: int  # largest payload accepted
    burst: int  # messages per publisher handled per realtime control tick


@cache
def _schema_doc() -> dict[str, Any]:
    return yaml.safe_load(resources.files("gambol.messages").joinpath("schema.yaml").read_text())


def _topic_spec(name: str, row: Any, kinds: dict[str, Kind]) -> TopicSpec:
    where = f"schema.yaml: topics: {name}"
    if not isinstance(row, dict) or set(row) != {"kind", "policy", "hwm", "max_bytes", "burst"}:
        raise ValueError(f"{where}: needs exactly kind, policy, hwm, max_bytes, burst")
    if row["kind"] and row["kind"] not in kinds:
        raise ValueError(f"{where}: unknown kind {row['kind']!r}")
    if row["policy"] not in POLICIES:
        raise ValueError(f"{where}: policy must be latest or queued, got {row['policy']!r}")
    for k in ("hwm", "max_bytes", "burst"):
        if not (isinstance(row[k], int) and 0 < row[k] < 2**31):
            raise ValueError(f"{where}: {k} must be a positive integer below 2**31, got {row[k]!r}")
    return TopicSpec(name, str(row["kind"]), row["policy"], row["hwm"], row["max_bytes"], row["burst"])


@cache
def topics() -> dict[str, TopicSpec]:
    """The well-known topics, parsed once from the schema."""
    doc, kinds = _schema_doc(), schema()
    return {name: _topic_spec(name, row, kinds) for name, row in (doc.get("topics") or {}).items()}


@cache
def topic_defaults() -> TopicSpec:
    """The row that applies to a topic the table does not list (queued, any kind)."""
    return _topic_spec("*", _schema_doc()["topic_defaults"], schema())


@cache
def character_topics() -> frozenset[str]:
    """Topics that exist once per character as `CHARACTER/TOPIC` (schema `character_topics`, docs/multi.md)."""
    return frozenset(_schema_doc().get("character_topics") or ())


def split_character_topic(name: str) -> tuple[str, str]:
    """(character, topic) of a namespaced topic (`red/state` -> ("red", "state")); ("", name) otherwise."""
    if "/" in name and name not in topics():
        ns, rest = name.split("/", 1)
        if ns and rest in character_topics():
            return ns, rest
    return "", name


def topic(name: str) -> TopicSpec:
    """The table row of ``name`` (a character's `red/state` has the row of `state`), or the defaults (under
    that name) for a topic not in the table."""
    spec = topics().get(name)
    if spec is None:
        ns, base = split_character_topic(name)
        if ns:
            row = topics()[base]
            return TopicSpec(name, row.kind, row.policy, row.hwm, row.max_bytes, row.burst)
        d = topic_defaults()
        spec = TopicSpec(name, d.kind, d.policy, d.hwm, d.max_bytes, d.burst)
    return spec


@cache
def layers() -> tuple[str, ...]:
    """The control layers of PoseTarget.layer, lowest priority first."""
    raw = _schema_doc()["layers"]
    if not (isinstance(raw, list) and raw and all(isinstance(x, str) and x for x in raw)):
        raise ValueError("schema.yaml: layers must be a non-empty list of names")
    return tuple(raw)
