"""Encode and decode gambol messages, validated against ``messages/schema.yaml``.

A decoded message is a plain ``dict``: header fields (``kind``, ``seq``, ``stamp``, ``source``) plus
the fields of its kind; ``f64s`` fields come out as read-only ``numpy.ndarray`` of float64 (a view
on the payload bytes, so decoding a state message does not copy its arrays).
"""

from __future__ import annotations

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


@cache
def schema() -> dict[str, Kind]:
    """The message kinds, parsed once from the packaged schema file."""
    text = resources.files("gambol.messages").joinpath("schema.yaml").read_text()
    doc = yaml.safe_load(text)
    kinds: dict[str, Kind] = {}
    for kname, kdef in doc["kinds"].items():
        fields = []
        for fname, fdef in (kdef.get("fields") or {}).items():
            if fdef["type"] not in TYPES:
                raise ValueError(f"schema.yaml: {kname}.{fname}: unknown type {fdef['type']!r}")
            required = "default" not in fdef
            fields.append(Field(fname, fdef["type"], required, None if required else fdef["default"]))
        kinds[kname] = Kind(kname, tuple(fields))
    return kinds


def _check(topic: str, field: Field, value: Any) -> Any:
    """Validate one decoded value; return it in its Python form."""
    t = field.type
    ok: bool
    if t == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif t == "float":
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        ok = isinstance(value, float)
    elif t == "bool":
        ok = isinstance(value, bool)
    elif t == "str":
        ok = isinstance(value, str)
    elif t == "f64s":
        if not isinstance(value, bytes):
            raise DecodeError(topic, field.name, f"expected f64s (bin), got {type(value).__name__}")
        if len(value) % 8:
            raise DecodeError(topic, field.name, f"f64s length {len(value)} is not a multiple of 8")
        return np.frombuffer(value, dtype="<f8")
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


_HEADER = (
    Field("kind", "str", True, None),
    Field("seq", "int", True, None),
    Field("stamp", "float", True, None),
    Field("source", "str", True, None),
)


def decode(topic: str, payload: bytes) -> dict[str, Any]:
    """Decode and validate one payload. Raises :class:`DecodeError` naming topic and field."""
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several types for garbage
        raise DecodeError(topic, "", f"not msgpack ({type(exc).__name__}: {exc})") from None
    # Fast path for well-formed messages (every message in a healthy graph): exact-type checks compiled
    # per kind. Anything unusual, valid or not, goes through the full checks below, which give the same
    # result for valid input and name the offending field otherwise.
    kind = obj.get("kind") if type(obj) is dict else None
    if type(kind) is str:
        plan = _decoders().get(kind)
        if plan is not None and len(obj) <= plan[0]:
            try:
                for name, check, default in plan[1]:
                    value = obj.get(name, _MISSING)
                    if value is _MISSING:
                        if default is _MISSING:
                            raise _Slow
                        obj[name] = default() if callable(default) else default
                    else:
                        obj[name] = check(value)
            except _Slow:
                pass
            else:
                if len(obj) == plan[0]:
                    return obj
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
    return obj


# -- the fast decoding path: exact msgpack types only (msgpack never returns subclasses) ----------------
class _Slow(Exception):
    """Not a plain well-typed value: let the full checks decide."""


_MISSING = object()
_STR, _INT, _DICT = frozenset({str}), frozenset({int}), frozenset({dict})


def _fast_int(v: Any) -> Any:
    if type(v) is int:
        return v
    raise _Slow


def _fast_float(v: Any) -> Any:
    t = type(v)
    if t is float:
        return v
    if t is int:
        return float(v)
    raise _Slow


def _fast_bool(v: Any) -> Any:
    if type(v) is bool:
        return v
    raise _Slow


def _fast_str(v: Any) -> Any:
    if type(v) is str:
        return v
    raise _Slow


def _fast_f64s(v: Any) -> Any:
    if type(v) is bytes and not len(v) % 8:
        return np.frombuffer(v, dtype="<f8")
    raise _Slow


def _elements_are(v: Any, container: type, types: frozenset) -> bool:
    return type(v) is container and (not v or set(map(type, v)) == types)


def _fast_strs(v: Any) -> Any:
    if _elements_are(v, list, _STR):
        return v
    raise _Slow


def _fast_ints(v: Any) -> Any:
    if _elements_are(v, list, _INT):  # bool is its own type, so it is not let through here
        return v
    raise _Slow


def _fast_map(v: Any) -> Any:
    if _elements_are(v, dict, _STR):  # iterating a dict gives its keys
        return v
    raise _Slow


def _fast_maps(v: Any) -> Any:
    if _elements_are(v, list, _DICT):
        return v
    raise _Slow


def _fast_any(v: Any) -> Any:
    return v


_FAST = {"int": _fast_int, "float": _fast_float, "bool": _fast_bool, "str": _fast_str, "f64s": _fast_f64s,
         "strs": _fast_strs, "ints": _fast_ints, "map": _fast_map, "maps": _fast_maps, "any": _fast_any}


def _fast_default(f: Field) -> Any:
    """What the full path puts in for an absent optional field (a factory where it makes a new array)."""
    if f.required:
        return _MISSING
    if f.type == "f64s":
        return lambda: _default_value(f.type, f.default)
    return f.default


@cache
def _decoders() -> dict[str, tuple[int, tuple[tuple[str, Any, Any], ...]]]:
    """kind -> (number of keys of a complete message, ((field, fast check, default), ...)), header first."""
    out = {}
    for name, kind in schema().items():
        plan = [(f.name, _FAST[f.type], _MISSING) for f in _HEADER]
        plan += [(f.name, _FAST[f.type], _fast_default(f)) for f in kind.fields]
        out[name] = (len(plan), tuple(plan))
    return out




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


_LE_F8 = np.dtype("<f8")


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

    def ints(v: Any) -> list:
        return v if type(v) is list and (not v or set(map(type, v)) == _INT) else [int(x) for x in v]

    def free(v: Any) -> Any:
        return _plain(v) if v else v

    return {"f64s": f64s, "float": float, "int": int, "strs": strs, "ints": ints, "map": free, "maps": free,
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


def encode(kind_name: str, seq: int, stamp: float, source: str, fields: dict[str, Any]) -> bytes:
    """Encode one message. Every schema field is written (defaults included) in schema order."""
    try:
        kind, plan = _encoder(kind_name)
    except KeyError:
        raise EncodeError(f"unknown message kind {kind_name!r}") from None
    out: dict[str, Any] = {"kind": kind_name, "seq": int(seq), "stamp": float(stamp), "source": source}
    used = 0
    for name, pack, required, default in plan:
        value = fields.get(name, _MISSING)
        if value is not _MISSING:
            out[name] = pack(value)
            used += 1
        elif required:
            raise EncodeError(f"{kind_name}: missing required field {name!r}")
        else:
            out[name] = default
    if used != len(fields):
        raise EncodeError(f"{kind_name}: unknown field(s) {sorted(set(fields) - kind.names)}")
    return _PACKER.pack(out)
