"""The docs match the product, cheaply (no sim runs): every relative link and image of README.md and docs/*.md
resolves, every `gambol SUBCOMMAND` they name is one `gambol --help` lists, every `gambol bench NAME` a
benchmark and every `gambol launch NAME` a shipped launch file."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import cli

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
IMG_TAG = re.compile(r"<img\b[^>]*\bsrc=\"([^\"]+)\"")
# a command: `gambol` (or .venv/bin/gambol), global options, then the sub-command word
COMMAND = re.compile(r"(?:\.venv/bin/)?gambol((?:\s+--debug|\s+--project\s+\S+)*)\s+([a-z][a-z_-]*)((?:\s+\S+)?)")
# the docs' own examples of a mistyped name and its error (docs/cli.md)
WRONG_ON_PURPOSE = {"plya"}


def relative_targets(text: str) -> list[str]:
    out = []
    for m in [*LINK.finditer(text), *IMG_TAG.finditer(text)]:
        target = m.group(1).split("#")[0]
        if target and not re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target):   # http:, mailto:, ...
            out.append(target)
    return out


def broken_links(md: Path) -> list[str]:
    return [t for t in relative_targets(md.read_text(encoding="utf-8")) if not (md.parent / t).exists()]


def command_texts(text: str) -> list[tuple[int, str]]:
    """(line, text) of each command a reader would type: a code span starting with gambol, or a line of a fenced
    block starting with it (after an optional `$ `) or after `&&`, `;`, `|`."""
    out = []
    fenced = False
    prose: list[tuple[int, str]] = []    # the lines since the last fence: a code span may go on to the next line

    def spans() -> None:
        if prose:
            block = "\n".join(line for _, line in prose)
            out.extend((prose[0][0] + block.count("\n", 0, m.start()), " ".join(m.group(1).split()))
                       for m in re.finditer(r"`((?:\.venv/bin/)?gambol\s[^`]*)`", block))
            prose.clear()

    for no, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            spans()
            fenced = not fenced
            continue
        if not fenced:
            prose.append((no, line))
            continue
        for part in re.split(r"&&|;|\|(?![a-z-]*\])", line):   # not the `|` of an option's choices
            part = part.strip()
            part = part[2:] if part.startswith("$ ") else part
            if re.match(r"(?:\.venv/bin/)?gambol\s", part):
                out.append((no, part))
    spans()
    return sorted(out)


def named(text: str) -> list[tuple[int, str, str]]:
    """(line, sub-command, the word after it) of each command in a doc."""
    out = []
    for no, cmd in command_texts(text):
        m = COMMAND.match(cmd)
        if m:
            out.append((no, m.group(2), m.group(3).strip()))
    return out


def listed_subcommands() -> set[str]:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "--help"], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    m = re.search(r"\{([a-z_,-]+)\}", out.stdout)
    assert m, out.stdout
    return set(m.group(1).split(","))


@pytest.mark.parametrize("md", DOCS, ids=lambda p: p.name)
def test_relative_links_and_images_resolve(md: Path) -> None:
    assert broken_links(md) == [], f"{md.relative_to(ROOT)}: links to missing files"


def test_the_link_check_sees_a_missing_file(tmp_path: Path) -> None:
    (tmp_path / "img").mkdir()
    (tmp_path / "img" / "here.png").write_bytes(b"")
    md = tmp_path / "x.md"
    md.write_text("![a](img/here.png) [b](img/gone.png) [c](https://example.org/x) [d](#anchor)\n"
                  '<img src="img/gone2.png"> [e](here.md#part)\n')
    assert broken_links(md) == ["img/gone.png", "here.md", "img/gone2.png"]


def test_every_subcommand_the_docs_name_exists() -> None:
    subs = listed_subcommands()
    missing = [f"{md.relative_to(ROOT)}:{no}: gambol {sub}" for md in DOCS
               for no, sub, _ in named(md.read_text(encoding="utf-8")) if sub not in subs]
    assert missing == []


def test_the_subcommand_check_sees_a_missing_one() -> None:
    text = ("Run `gambol launch play` or `gambol --project p\npose show Wave`.\n\n```\n$ gambol frobnicate x\n"
            "python3 -m venv .venv && .venv/bin/gambol launch play\ngambol node list | topic list\n```\n"
            "`gambol ...`, gambol is prose, `gambol::Node`, `gambol/cli.py`\n")
    assert sorted(sub for _, sub, _ in named(text)) == ["frobnicate", "launch", "launch", "node", "pose"]
    assert "frobnicate" not in listed_subcommands()


def test_every_benchmark_and_launch_name_the_docs_use_exists() -> None:
    benches = set(cli.bench_names())
    shipped = set(cli.shipped_launch_files())
    wrong = []
    for md in DOCS:
        for no, sub, arg in named(md.read_text(encoding="utf-8")):
            word = arg.strip("`'\"")
            if not re.fullmatch(r"[a-z][a-z0-9_]*", word) or word in WRONG_ON_PURPOSE:
                continue   # a placeholder (FILE, NAME|FILE), an option, a path
            if (sub == "bench" and word not in benches) or (sub == "launch" and word not in shipped):
                wrong.append(f"{md.relative_to(ROOT)}:{no}: gambol {sub} {word}")
    assert wrong == []


def test_a_module_of_bench_without_run_is_no_benchmark(capsys: pytest.CaptureFixture[str]) -> None:
    """bench/report_tables.py is a script: `gambol bench report_tables` was an AttributeError (exit 1)."""
    names = cli.bench_names()
    assert {"bus", "sim", "push", "getup", "input", "walk", "studio", "demos", "scale", "batch"} <= set(names)
    assert "report_tables" not in names and "tick_parts" not in names
    assert cli.main(["bench", "report_tables", "--quick"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gambol bench: unknown benchmark 'report_tables' (known: batch, bus, ")
    assert "Error" not in err and "report_tables," not in err
