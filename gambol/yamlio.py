"""YAML that remembers where things are, so errors can name file and line."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml


class LineDict(dict):
    """A mapping from a YAML file; ``line_of(key)`` is the 1-based line of that key."""

    file: str = "?"
    line: int = 0
    lines: dict[Any, int]

    def line_of(self, key: Any) -> int:
        return self.lines.get(key, self.line)

    def where(self, key: Any = None) -> str:
        return f"{self.file}:{self.line if key is None else self.line_of(key)}"


class LineList(list):
    file: str = "?"
    line: int = 0
    lines: list[int]

    def line_of(self, index: int) -> int:
        return self.lines[index] if 0 <= index < len(self.lines) else self.line

    def where(self, index: int | None = None) -> str:
        return f"{self.file}:{self.line if index is None else self.line_of(index)}"


_WORD_BOOLS = {"on", "off", "yes", "no", "y", "n"}
# Deeper YAML is refused, naming the line: the shipped files nest a few levels; a 5000-deep file would
# otherwise end in a RecursionError (PyYAML's composer recurses per level; libyaml stops at 1000).
MAX_DEPTH = 100


class YamlError(ValueError):
    """Bad YAML or bad content, with ``file:line`` in the message."""


# libyaml's parser (yaml.CSafeLoader) builds the same node graph as the pure-Python one about 10x faster (the
# pose library of a character is parsed before a controller's first tick). Its error texts and marks differ,
# though ("did not find expected key" against PyYAML's "expected <block end>, but found ..."), so it is only the
# fast path: whatever it refuses is parsed again by the pure-Python SafeLoader, whose result or error is the one
# returned (see `loads`). tests/test_yamlio.py checks that both bases agree, line bookkeeping included.
REFERENCE_BASE: type = yaml.SafeLoader
FAST_BASE: type | None = getattr(yaml, "CSafeLoader", None) if getattr(yaml, "__with_libyaml__", False) else None


# YAML 1.1 (PyYAML) reads a float only with a dot and a signed exponent: `1.0e+300` is a number, `1e300`,
# `1.5e3` and `1e-3` are strings. YAML 1.2 (and every user) reads them all as numbers: so do we, in every file
# and `--set` value (a param that wants a number then gets one; before, the same value was refused as a string).
EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


def _loader(file: str, base: type = REFERENCE_BASE) -> type:
    """A loader class on ``base`` (SafeLoader or CSafeLoader) that builds LineDict / LineList for ``file``."""

    class Loader(base):  # type: ignore[misc, valid-type]  # base is one of two loader classes, chosen at run time
        pass

    depth = [0]

    def deeper(node: yaml.Node) -> None:
        depth[0] += 1
        if depth[0] > MAX_DEPTH:
            raise YamlError(f"{file}:{node.start_mark.line + 1}: nested deeper than {MAX_DEPTH} levels")

    def mapping(loader: yaml.constructor.SafeConstructor, node: yaml.MappingNode) -> LineDict:
        deeper(node)
        try:
            return _mapping(loader, node)
        finally:
            depth[0] -= 1

    def sequence(loader: yaml.constructor.SafeConstructor, node: yaml.SequenceNode) -> LineList:
        deeper(node)
        try:
            return _sequence(loader, node)
        finally:
            depth[0] -= 1

    def _mapping(loader: yaml.constructor.SafeConstructor, node: yaml.MappingNode) -> LineDict:
        d = LineDict()
        d.file, d.line, d.lines = file, node.start_mark.line + 1, {}
        for knode, vnode in node.value:
            # a plain scalar has style None from PyYAML's parser and '' from libyaml's
            if isinstance(knode, yaml.ScalarNode) and not knode.style and knode.value.lower() in _WORD_BOOLS:
                key: Any = knode.value  # YAML 1.1 would make `on:` the key True; as a key it is always a word
            else:
                key = loader.construct_object(knode, deep=True)
            try:
                hash(key)
            except TypeError:
                raise YamlError(f"{file}:{knode.start_mark.line + 1}: unhashable key") from None
            if key in d:
                raise YamlError(f"{file}:{knode.start_mark.line + 1}: duplicate key {key!r}")
            d[key] = loader.construct_object(vnode, deep=True)
            d.lines[key] = knode.start_mark.line + 1
        return d

    def _sequence(loader: yaml.constructor.SafeConstructor, node: yaml.SequenceNode) -> LineList:
        lst = LineList(loader.construct_object(v, deep=True) for v in node.value)
        lst.file, lst.line = file, node.start_mark.line + 1
        lst.lines = [v.start_mark.line + 1 for v in node.value]
        return lst

    def integer(loader: yaml.constructor.SafeConstructor, node: yaml.ScalarNode) -> int:
        try:
            return base.construct_yaml_int(loader, node)
        except ValueError:  # over Python's 4300-digit limit for int(str): no number a file of ours means
            raise YamlError(f"{file}:{node.start_mark.line + 1}: an integer of {len(node.value)} digits is not a "
                            "number this file can mean") from None

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", EXPONENT_FLOAT, list("-+0123456789."))
    Loader.add_constructor("tag:yaml.org,2002:int", integer)
    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, sequence)
    return Loader


def loads_with(base: type, text: str, file: str = "<string>") -> Any:
    """Parse with one loader base only (no fallback); errors as `YamlError` naming ``file:line``."""
    try:
        return yaml.load(text, Loader=_loader(file, base))  # noqa: S506 - a SafeLoader / CSafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else 0
        raise YamlError(f"{file}:{line}: {exc.problem or exc}") from None
    except yaml.reader.ReaderError as exc:  # a byte that is no YAML text: a binary file, most often
        ch = exc.character
        shown = f"{ch:#04x}" if isinstance(ch, int) else repr(ch)
        raise YamlError(f"{file}: not a YAML text file (character {shown} at position {exc.position})") from None
    except yaml.YAMLError as exc:
        raise YamlError(f"{file}: {exc}") from None
    except RecursionError:  # the composer recurses per level: found deeper than the nesting limit
        raise YamlError(f"{file}:{_too_deep_line(text)}: nested deeper than {MAX_DEPTH} levels") from None


def _too_deep_line(text: str) -> int:
    """The line where ``text`` first nests deeper than MAX_DEPTH (the event parser does not recurse)."""
    depth = 0
    try:
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_DEPTH:
                    return ev.start_mark.line + 1
            elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
    except (yaml.YAMLError, RecursionError):
        pass
    return 1


# Characters around which the two parsers disagree on what is valid YAML, libyaml accepting what PyYAML refuses:
# a tab as white space (`key:<TAB>1`, `a<TAB>b`), a byte-order mark inside the text, and `?` within a plain
# scalar of a flow collection (`{why? x: 1}`). A text holding any of them is left to the reference parser, so
# that it is still refused with the same words. (None of the shipped YAML files holds one.)
_REFERENCE_ONLY = ("\t", "?", "\ufeff")


def loads(text: str, file: str = "<string>") -> Any:
    if FAST_BASE is not None and not any(c in text for c in _REFERENCE_ONLY):
        try:
            return loads_with(FAST_BASE, text, file)
        except Exception:  # not an answer yet: the reference parser decides (and words the error)
            pass
    return loads_with(REFERENCE_BASE, text, file)


# The largest YAML file `load` reads (launch files, params files, poses, sequences): the shipped ones are a few
# kB, a whole pose library well under 1 MiB. Bigger is a mistake (a log, a disk image), refused before reading.
MAX_FILE_BYTES = 16 * 1024 * 1024


def read_text_file(path: str | Path, max_bytes: int = MAX_FILE_BYTES, what: str = "YAML") -> str:
    """The text of a regular file of at most ``max_bytes``. A FIFO, a device (/dev/zero), a socket or a folder
    is refused without reading (a FIFO would block, a device never end), and so is a bigger file, naming it."""
    import os
    import stat

    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise YamlError(f"{p}: cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise YamlError(f"{p}: a folder, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode)
                or stat.S_ISBLK(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise YamlError(f"{p}: {kind}, not a {what} file (only regular files are read)")
    if st.st_size > max_bytes:
        raise YamlError(f"{p}: {st.st_size} bytes, more than a {what} file may hold ({max_bytes // (1024 * 1024)} "
                        "MiB)")
    try:
        with open(p, "rb") as f:   # no more than the cap, even if the file grows meanwhile
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise YamlError(f"{p}: cannot read: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise YamlError(f"{p}: more than a {what} file may hold ({max_bytes // (1024 * 1024)} MiB)")
    try:
        # universal newlines, as Path.read_text: a CRLF file parses (and counts lines) as before
        return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError as exc:
        raise YamlError(f"{p}: not a YAML text file (byte {exc.object[exc.start]:#04x} at {exc.start} is not "
                        "UTF-8)") from None


def load(path: str | Path) -> Any:
    p = Path(path)
    try:
        text = read_text_file(p)
    except OSError as exc:
        raise YamlError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise YamlError(f"{p}: not a YAML text file (byte {exc.object[exc.start]:#04x} at {exc.start} is not "
                        "UTF-8)") from None
    return loads(text, str(p))


# values one plain() copy may hold: YAML aliases let a few lines name 10**8 values (a "billion laughs" file took
# `gambol launch` 41 s and 2.3 GB before it could say what was wrong); no honest file comes near
MAX_PLAIN_VALUES = 1_000_000


def plain(obj: Any, where: str = "", max_values: int = MAX_PLAIN_VALUES) -> Any:
    """Strip the line bookkeeping (for JSON, msgpack); more than ``max_values`` values is a YamlError naming
    ``where`` (aliases expanding)."""
    budget = [max_values]

    def walk(x: Any) -> Any:
        budget[0] -= 1
        if budget[0] < 0:
            raise YamlError(f"{where or 'YAML'}: more than {max_values} values (YAML aliases expanding?)")
        if isinstance(x, dict):
            return {k: walk(v) for k, v in x.items()}
        if isinstance(x, list):
            return [walk(v) for v in x]
        return x

    return walk(obj)
