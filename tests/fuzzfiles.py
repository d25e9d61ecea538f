"""Seeded mutations of YAML files for tests/test_fuzz_files.py: each one a mistake a careless user or a bad
save could make (truncation, a value of the wrong type, a huge, negative or non-finite number, binary junk,
deep nesting, an unknown key, a wrong name, a duplicated or lost line, a wrong indent)."""

from __future__ import annotations

import random
import re

JUNK_VALUES = ["[1, 2]", "{a: 1}", "true", "null", "'text'", "-1", "1e308", "-1e308", ".inf", "-.inf", ".nan",
               "9" * 40, "0", "-0.0", "''", "[]", "{}", "~", "[[1], {b: 2}]"]
NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?(?![\w.])")
VALUE = re.compile(r"^(\s*(?:-\s+)?[\w.\-]+:\s+)(\S.*)$")
WORD = re.compile(r"(?<![\w])([A-Za-z][A-Za-z_]*[A-Za-z])(?![\w])")


def _lines(text: str) -> list[str]:
    return text.split("\n")


def _content_lines(lines: list[str]) -> list[int]:
    return [i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")] or [0]


def truncate(rng: random.Random, text: str) -> str:
    return text[: rng.randrange(0, max(1, len(text)))]


def type_swap(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    cands = [i for i in _content_lines(lines) if VALUE.match(lines[i])]
    if not cands:
        return truncate(rng, text)
    i = rng.choice(cands)
    m = VALUE.match(lines[i])
    assert m is not None
    lines[i] = m.group(1) + rng.choice(JUNK_VALUES)
    return "\n".join(lines)


def bad_number(rng: random.Random, text: str) -> str:
    spots = list(NUMBER.finditer(text))
    if not spots:
        return type_swap(rng, text)
    m = rng.choice(spots)
    new = rng.choice(["1e308", "-1e308", ".inf", "-.inf", ".nan", "-1", "-999999", "9" * 400, "1.0e+400", "0"])
    return text[: m.start()] + new + text[m.end():]


def binary_junk(rng: random.Random, text: str) -> bytes:
    data = text.encode()
    at = rng.randrange(0, len(data) + 1)
    junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
    if rng.random() < 0.3:
        junk = b"\x00" + junk
    return data[:at] + junk + data[at:]


def deep_nesting(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    cands = [i for i in _content_lines(lines) if VALUE.match(lines[i])]
    depth = rng.choice([150, 1200, 5000])
    nest = "[" * depth + "]" * depth if rng.random() < 0.5 else "{a: " * depth + "1" + "}" * depth
    if not cands:
        return nest
    i = rng.choice(cands)
    m = VALUE.match(lines[i])
    assert m is not None
    lines[i] = m.group(1) + nest
    return "\n".join(lines)


def unknown_key(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    cands = [i for i in _content_lines(lines) if VALUE.match(lines[i]) and not lines[i].lstrip().startswith("-")]
    if not cands:
        return "bogus_key: 1\n" + text
    i = rng.choice(cands)
    indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
    lines.insert(i + 1, f"{indent}bogus_key_{rng.randrange(100)}: {rng.choice(JUNK_VALUES)}")
    return "\n".join(lines)


def wrong_name(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    cands = [i for i in _content_lines(lines) if WORD.search(lines[i])]
    i = rng.choice(cands)
    words = list(WORD.finditer(lines[i]))
    m = rng.choice(words)
    lines[i] = lines[i][: m.start()] + rng.choice(["Nonexistent", "nowhere_xyz", "Torsoo", "right_kneee"]) + \
        lines[i][m.end():]
    return "\n".join(lines)


def duplicate_line(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    i = rng.choice(_content_lines(lines))
    lines.insert(i, lines[i])
    return "\n".join(lines)


def drop_line(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    del lines[rng.choice(_content_lines(lines))]
    return "\n".join(lines)


def bad_indent(rng: random.Random, text: str) -> str:
    lines = _lines(text)
    i = rng.choice(_content_lines(lines))
    lines[i] = (" " * rng.choice([1, 3, 7])) + lines[i] if rng.random() < 0.6 else lines[i].lstrip()
    return "\n".join(lines)


MUTATIONS = [truncate, type_swap, bad_number, binary_junk, deep_nesting, unknown_key, wrong_name, duplicate_line,
             drop_line, bad_indent]


def mutate(rng: random.Random, text: str) -> tuple[str, bytes]:
    """(the mutation's name, the mutated file's bytes)."""
    op = MUTATIONS[rng.randrange(len(MUTATIONS))]
    out = op(rng, text)
    return op.__name__, out if isinstance(out, bytes) else out.encode()
