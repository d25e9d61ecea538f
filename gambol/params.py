"""Declared node parameters: types, defaults, validation (unknown or ill-typed is an error at configure)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

_TYPES: dict[str, tuple[type, ...]] = {
    "int": (int,),
    "float": (int, float),
    "bool": (bool,),
    "str": (str,),
    "list": (list, tuple),
    "dict": (dict,),
    "any": (object,),
}


class ParamError(ValueError):
    """A parameter that is unknown, of the wrong type or out of range; ``param`` names it (None: not one)."""

    def __init__(self, message: str, param: str | None = None) -> None:
        super().__init__(message)
        self.param = param


@dataclass(frozen=True)
class Param:
    type: str
    default: Any = None
    doc: str = ""
    choices: tuple[Any, ...] | None = None
    min: float | None = None
    max: float | None = None
    required: bool = False
    length: int | None = None        # a list of exactly this many finite numbers (a C++ node's com_offset: 2)
    values: Param | None = None      # a dict's every value checked by this (a C++ node's posture: deg in a range)

    def check(self, name: str, value: Any) -> Any:
        if value is None and not self.required and self.default is None:
            return None
        allowed = _TYPES[self.type]
        bad_bool = isinstance(value, bool) and self.type in ("int", "float")
        if bad_bool or not isinstance(value, allowed):
            shown = repr(value)
            shown = shown if len(shown) <= 80 else shown[:77] + "..."
            raise ParamError(f"param '{name}': expected {self.type}, got {type(value).__name__} ({shown})", name)
        if self.type == "float":
            try:
                value = float(value)
            except OverflowError:
                value = math.inf
            # no param means anything by inf or nan (a comparison with nan is always false: it passed min/max)
            if not math.isfinite(value):
                raise ParamError(f"param '{name}': must be a finite number, got {value!r}", name)
        if self.type == "list":
            value = list(value)
            if self.length is not None and (len(value) != self.length or not all(_finite_number(v) for v in value)):
                shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
                raise ParamError(f"param '{name}': expected {self.length} finite numbers, got {shown}", name)
        if self.type == "dict" and self.values is not None:
            value = {k: self.values.check(f"{name}.{k}", v) for k, v in value.items()}
        if self.choices is not None and value not in self.choices:
            raise ParamError(f"param '{name}': {value!r} is not one of {list(self.choices)}", name)
        if self.type in ("int", "float"):   # (bounds mean nothing to a list or a dict: their items have theirs)
            if self.min is not None and value < self.min:
                raise ParamError(f"param '{name}': {value!r} is below the minimum {self.min}", name)
            if self.max is not None and value > self.max:
                raise ParamError(f"param '{name}': {value!r} is above the maximum {self.max}", name)
        return value

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.type, "default": self.default, "doc": self.doc}
        if self.choices is not None:
            d["choices"] = list(self.choices)
        if self.required:
            d["required"] = True
        if self.length is not None:
            d["length"] = self.length
        if self.values is not None:
            d["values"] = {k: v for k, v in (("type", self.values.type), ("min", self.values.min),
                                              ("max", self.values.max)) if v is not None}
        return d


def _finite_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def resolve(spec: dict[str, Param], given: dict[str, Any], where: str = "") -> dict[str, Any]:
    """Validate ``given`` against ``spec``; return every param with defaults filled in."""
    prefix = f"{where}: " if where else ""
    unknown = sorted(set(given) - set(spec), key=str)
    if unknown:
        from gambol.suggest import did_you_mean

        raise ParamError(f"{prefix}unknown param {unknown[0]!r}{did_you_mean(str(unknown[0]), list(spec))} "
                         f"(known: {', '.join(sorted(spec)) or 'none'})",
                         unknown[0] if isinstance(unknown[0], str) else None)
    out: dict[str, Any] = {}
    for name, p in spec.items():
        if name in given:
            try:
                out[name] = p.check(name, given[name])
            except ParamError as exc:
                raise ParamError(f"{prefix}{exc}", name) from None
        elif p.required:
            raise ParamError(f"{prefix}param '{name}' is required", name)
        else:
            out[name] = p.default
    return out
