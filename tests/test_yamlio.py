"""gambol.yamlio on its two loader bases: libyaml (the fast path) must not change what a file means or how an error
in it is worded. Good documents give the same values and the same file:line bookkeeping on both bases; a bad one
gives the pure-Python SafeLoader's message, word for word, whichever base is tried first."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import pytest

from gambol import yamlio
from gambol.yamlio import LineDict, LineList, YamlError, loads, loads_with

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p for p in ROOT.glob("**/*.y*ml") if ".git" not in p.parts and "build" not in p.parts)
needs_libyaml = pytest.mark.skipif(yamlio.FAST_BASE is None, reason="PyYAML without libyaml")

GOOD = [
    "",
    "# only a comment\n",
    "a: 1\nb: [1, 2.5, -3]\nc: {d: x, e: ~}\n",
    "on: 1\noff: 2\nyes: 3\n'no': 4\nn: [on, yes]\n",          # word keys stay words; values are YAML 1.1 booleans
    "name: Stand\njoints:\n  knee: {angle: 5, ks: 200}\n  hip: -10\n",
    "- a\n- - b\n  - c\n-\n  d: 1\n",
    "x: &a {p: 1}\ny: *a\nz: !!str 12\nw: 0x1f\nv: 1e3\nu: .inf\nt: 2001-12-14\n",
    "text: |\n  two\n  lines\nfolded: >-\n  one\n  line\nq: 'it''s'\nr: \"tab\\tescape\"\n",
    "a:\r\n  b: 1\r\n  c:\r\n    - 2\r\n",
    "flow: {a: [1, {b: 2}],\n  c: [3,\n   4]}\n",
    "%YAML 1.1\n---\nk: v\n...\n",
    "a: é\nb: \U0001f600\n",
]

# where the two parsers disagree (libyaml accepting what PyYAML refuses or reads otherwise): yamlio.loads leaves
# texts holding these characters to the reference parser
DISAGREE = [
    "a: 1\nb:\t2\n",                         # a tab after a colon: white space to libyaml
    "a: [x\ty]\n",
    "a: {x ?y: 1}\n",                        # `?` inside a flow plain scalar: a character to libyaml
    "a: [b?c]\n",
    "a: 1\n\ufeffb: 2\n",                    # a byte-order mark inside the text: skipped by libyaml
    "\ufeffa: 1\n",
]

BAD = [
    "a: 1\n\tb: 2\n",                       # tab indentation
    "a: [1, 2\nb: 3\n",                      # unclosed flow sequence
    "a: {b: 1\n",
    "a: 'open\nb: 2\n",                      # unclosed quote
    "a: b: c\n",
    "a: 1\na: 2\n",                          # duplicate key
    "a:\n  b: 1\n  b: 2\n",
    "{[a, b]: 1}\n",                         # unhashable key
    "a: 1\n---\nb: 2\n",                     # two documents
    "a: *nowhere\n",
    "a: !custom x\n",
    'a: "\\q"\n',
    "- a\nb: 1\n",
    "a:\n  - 1\n - 2\n",
    "a: 1\n b: 2\n",
    "%YAML 2.0\n---\na: 1\n",
    "a: |\n  x\n y\n",
    "a: \x07\n",                             # non-printable character
    "a: \ud800\n",                           # lone surrogate (libyaml cannot even encode it)
    "a: [1, 2]]\n",
    "@a: 1\n",
    "a: `x`\n",
    "&a a: 1\nb: *a\nc: [*a, *b]\n",
    "<<: {a: 1}\nb: 2\n",                     # merge keys are not supported
]


def snapshot(obj: Any) -> Any:
    """Values with their types and every file:line the LineDict / LineList bookkeeping holds."""
    if isinstance(obj, LineDict):
        return ("map", obj.file, obj.line, [(repr(k), obj.lines[k], snapshot(v)) for k, v in obj.items()])
    if isinstance(obj, LineList):
        return ("seq", obj.file, obj.line, list(obj.lines), [snapshot(v) for v in obj])
    if isinstance(obj, float) and math.isnan(obj):
        return ("float", "nan")
    return (type(obj).__name__, repr(obj))


def outcome(parse, text: str) -> tuple[str, Any]:
    try:
        return "ok", snapshot(parse(text))
    except YamlError as exc:
        return "error", str(exc)


def reference(text: str) -> tuple[str, Any]:
    return outcome(lambda t: loads_with(yamlio.REFERENCE_BASE, t, "doc.yaml"), text)


def public(text: str) -> tuple[str, Any]:
    return outcome(lambda t: loads(t, "doc.yaml"), text)


@needs_libyaml
@pytest.mark.parametrize("text", GOOD + [p.read_text() for p in SHIPPED], ids=lambda t: repr(t[:30]))
def test_good_documents_mean_the_same_on_both_bases(text: str) -> None:
    want = reference(text)
    assert want[0] == "ok", want
    assert outcome(lambda t: loads_with(yamlio.FAST_BASE, t, "doc.yaml"), text) == want
    assert public(text) == want


def test_shipped_files_are_all_found() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in SHIPPED}
    assert "launch/hold.yaml" in names and "gambol/assets/characters/humanoid/character.yaml" in names
    assert any(n.startswith("gambol/assets/characters/humanoid/poses/") for n in names)


@pytest.mark.parametrize("text", BAD, ids=repr)
def test_bad_documents_keep_the_reference_message(text: str) -> None:
    want = reference(text)
    assert want[0] == "error", want
    assert want[1].startswith("doc.yaml:"), want
    assert public(text) == want


@pytest.mark.parametrize("text", DISAGREE, ids=repr)
def test_where_the_parsers_disagree_the_reference_decides(text: str) -> None:
    assert public(text) == reference(text)


def test_messages_word_for_word() -> None:
    # pinned, so that a change of parser shows up here and not in a user's terminal
    cases = {
        "a: 1\n\tb: 2\n": "doc.yaml:2: found character '\\t' that cannot start any token",
        "a: [1, 2\nb: 3\n": "doc.yaml:2: expected ',' or ']', but got ':'",
        "a: b: c\n": "doc.yaml:1: mapping values are not allowed here",
        "a:\n  b: 1\n  b: 2\n": "doc.yaml:3: duplicate key 'b'",
        "{[a, b]: 1}\n": "doc.yaml:1: unhashable key",
        "a: *nowhere\n": "doc.yaml:1: found undefined alias 'nowhere'",
        "a: 1\n---\nb: 2\n": "doc.yaml:2: but found another document",
    }
    for text, message in cases.items():
        with pytest.raises(YamlError) as err:
            loads(text, "doc.yaml")
        assert str(err.value) == message, text


def _mutations(seed: int, count: int) -> list[str]:
    """Shipped files with a few characters inserted, deleted or replaced: mostly broken, many still valid."""
    sources = [p.read_text() for p in SHIPPED if "poses" in p.parts or p.parent.name == "launch"]
    pieces = [":", " ", "  ", "-", "- ", "\n", "\n  ", "'", '"', "{", "}", "[", "]", ",", "#", " #", "&a ", "*a",
              "!!str ", "?", "? ", "|", ">", "%", "---\n", "...\n", "on", "~", "\\", "@", "`", "\r", "\r\n",
              "\x85", "\u2028", "!", "<<: ", ": ", "é", "\t", "\ufeff", "\x00", "0x1f", ".inf", "2001-12-14"]
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        text = rng.choice(sources)
        for _ in range(rng.randint(1, 3)):
            k = rng.randrange(len(text) + 1)
            op = rng.random()
            if op < 0.5:
                text = text[:k] + rng.choice(pieces) + text[k:]
            elif op < 0.8:
                text = text[:k] + text[k + rng.randint(1, 5):]
            else:
                text = text[:k] + rng.choice(pieces) + text[k + 1:]
        out.append(text)
    return out


@needs_libyaml
def test_mutated_files_give_the_reference_outcome() -> None:
    # (tens of thousands of such documents agreed when the fast path was added; this keeps a fixed sample)
    texts = _mutations(seed=7, count=400)
    outcomes = [(reference(t), public(t)) for t in texts]
    assert {want[0] for want, _ in outcomes} == {"ok", "error"}  # the sample holds both kinds
    for text, (want, got) in zip(texts, outcomes, strict=True):
        assert got == want, text


def test_without_libyaml_the_reference_parses(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(yamlio, "FAST_BASE", None)
    assert public(GOOD[4]) == reference(GOOD[4])
    assert public(BAD[0]) == reference(BAD[0])


def test_plain_refuses_an_alias_bomb_naming_where() -> None:
    """A few lines of aliases name 10**8 values: copying them took `gambol launch` 41 s and 2.3 GB (a params
    file) before it could say anything. plain() refuses past a million values, naming where."""
    from gambol.yamlio import plain

    text = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 8))
    doc = loads(text, "bomb.yaml")
    with pytest.raises(YamlError, match=r"^bomb.yaml:8: sim.a7: more than 1000000 values \(YAML aliases"):
        plain(doc["a7"], "bomb.yaml:8: sim.a7")
    assert plain(doc["a4"]) == [[[[[1] * 10] * 10] * 10] * 10] * 10    # 10**5 values: an honest file's size
