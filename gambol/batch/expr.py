"""Objective expressions over report fields, parsed with `ast` and evaluated by a small walker: no eval.

Allowed: numbers; report fields as dotted names (`measurements.falls`, `node_reports.balance.updates`) or
subscripts with a constant (`bodies['Torso'][2]`); `+ - * /`, unary minus; comparisons (`< <= > >= == !=`,
chains too), which give 1.0 or 0.0; `and`, `or`, `not` on those; `min(...)`, `max(...)`, `abs(x)`.
Anything else (calls to other names, attributes of calls, lambdas, strings, comprehensions) is refused when
the expression is parsed, naming what and where.
"""

from __future__ import annotations

import ast
import math
import operator
from typing import Any

from gambol.batch.table import MISSING, get_field, suggest

_BIN = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}
_FUNCS = {"min": min, "max": max, "abs": abs}
MAX_CHARS = 2000   # an objective's length
MAX_DEPTH = 100    # how deeply its operations nest (parsed, checked and evaluated recursively)


class ExprError(ValueError):
    """A refused expression, or a field it names that a report does not have."""


def _depth(tree: ast.AST) -> int:
    """How deeply the nodes of ``tree`` nest (without recursion: the tree may be very deep)."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((c, d + 1) for c in ast.iter_child_nodes(node))
    return deepest


def _short(text: str, width: int = 60) -> str:
    return repr(text) if len(text) <= width else repr(text[:width]) + "..."


def _path(node: ast.AST) -> str | None:
    """`a.b.c` / `a['b'][2]` as the dotted path 'a.b.c' / 'a.b.2'; None if the node is not a field."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _path(node.value)
        return None if base is None else f"{base}.{node.attr}"
    if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) \
            and isinstance(node.slice.value, (str, int)) and not isinstance(node.slice.value, bool):
        base = _path(node.value)
        return None if base is None else f"{base}.{node.slice.value}"
    return None


class Expr:
    def __init__(self, text: str) -> None:
        self.text = text
        if len(text) > MAX_CHARS:
            raise ExprError(f"objective too complex: {len(text)} characters (at most {MAX_CHARS})")
        try:
            self.tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ExprError(f"objective {text!r}: not an expression ({exc.msg} at column {exc.offset})") from None
        except (RecursionError, MemoryError):
            raise ExprError(f"objective too complex: nested more than the parser takes ({_short(text)})") from None
        if _depth(self.tree) > MAX_DEPTH:
            raise ExprError(f"objective too complex: its operations nest more than {MAX_DEPTH} deep "
                            f"({_short(text)})")
        self.fields: list[str] = []
        self._check(self.tree.body)

    def _refuse(self, node: ast.AST, what: str) -> ExprError:
        return ExprError(f"objective {self.text!r}: {what} at column {getattr(node, 'col_offset', 0) + 1} is not "
                         "allowed (fields, numbers, + - * /, comparisons, and/or/not, min, max, abs)")

    def _check(self, node: ast.AST) -> None:
        path = _path(node)
        if path is not None:
            if path.split(".")[0] in _FUNCS:
                raise self._refuse(node, f"'{path}'")
            self.fields.append(path)
            return
        if isinstance(node, ast.Constant):
            if not isinstance(node.value, (int, float)):
                raise self._refuse(node, f"the constant {node.value!r}")
            try:
                finite = math.isfinite(float(node.value))
            except OverflowError:   # an int beyond any float: 1000...0 (309 digits)
                finite = False
            if not finite:
                raise ExprError(f"objective {_short(self.text)}: the number at column {node.col_offset + 1} is not "
                                "a finite float")
            return
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            self._check(node.left)
            self._check(node.right)
            return
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
            self._check(node.operand)
            return
        if isinstance(node, ast.Compare) and all(type(o) in _CMP for o in node.ops):
            for n in (node.left, *node.comparators):
                self._check(n)
            return
        if isinstance(node, ast.BoolOp):
            for n in node.values:
                self._check(n)
            return
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS \
                and not node.keywords and node.args and not any(isinstance(a, ast.Starred) for a in node.args):
            if node.func.id == "abs" and len(node.args) != 1:
                raise self._refuse(node, f"abs() of {len(node.args)} values")
            for a in node.args:
                self._check(a)
            return
        raise self._refuse(node, type(node).__name__ if not isinstance(node, ast.Call) else "this call")

    def __call__(self, report: dict[str, Any]) -> float:
        return float(self._eval(self.tree.body, report))

    def _eval(self, node: ast.AST, report: dict[str, Any]) -> float:
        path = _path(node)
        if path is not None:
            v = get_field(report, path)
            if v is MISSING:  # absent, or present as null (e.g. measurements.max_push_N of a run without pushes)
                head, _, last = path.rpartition(".")
                parent = get_field(report, head) if head else report
                null = isinstance(parent, dict) and last in parent
                raise ExprError(f"objective {self.text!r}: " + (f"field '{path}' is null in this run's report"
                                                                if null else f"the report has no field '{path}'"
                                                                + suggest(report, path)))
            if isinstance(v, bool):
                return float(v)
            if not isinstance(v, (int, float)):
                raise ExprError(f"objective {self.text!r}: field '{path}' is {type(v).__name__}, not a number")
            try:
                return float(v)
            except OverflowError:
                raise ExprError(f"objective {self.text!r}: field '{path}' is an integer beyond a float") from None
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.BinOp):
            a, b = self._eval(node.left, report), self._eval(node.right, report)
            if isinstance(node.op, ast.Div) and b == 0:
                return math.copysign(math.inf, a) if a else math.nan
            return _BIN[type(node.op)](a, b)
        # a NaN operand makes the result NaN (a run without a value, penalised), never a quiet 0 or 1, and
        # min/max of a NaN do not depend on the order of their arguments
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, report)
            if isinstance(node.op, ast.Not):
                return v if math.isnan(v) else float(not v)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Compare):
            vals = [self._eval(n, report) for n in (node.left, *node.comparators)]
            if any(math.isnan(v) for v in vals):
                return math.nan
            for op, left, right in zip(node.ops, vals, vals[1:], strict=False):
                if not _CMP[type(op)](left, right):
                    return 0.0
            return 1.0
        if isinstance(node, ast.BoolOp):
            vals = [self._eval(n, report) for n in node.values]
            if any(math.isnan(v) for v in vals):
                return math.nan
            return float(all(vals) if isinstance(node.op, ast.And) else any(vals))
        if isinstance(node, ast.Call):
            args = [self._eval(a, report) for a in node.args]
            if any(math.isnan(a) for a in args):
                return math.nan
            fn = _FUNCS[node.func.id]  # type: ignore[attr-defined]
            return float(fn(*args) if len(args) > 1 or fn is abs else args[0])
        raise ExprError(f"objective {self.text!r}: cannot evaluate {type(node).__name__}")
