#!/usr/bin/env python3
"""Generate the C++ message types (gambol/messages.hpp) from messages/schema.yaml.

Run by CMake at build time: ``gen_messages.py SCHEMA.yaml OUT.hpp``. The schema is the one definition
of every message; this turns each kind into a plain struct plus the code that reads and writes it in
schema order, so the C++ codec validates and encodes exactly like ``gambol/codec.py``.

Errors in the schema are reported as ``FILE:LINE: message`` (the YAML is read with line tracking).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

HEADER = ("kind", "seq", "stamp", "source")
CPP_TYPES = {
    "int": "std::int64_t",
    "float": "double",
    "bool": "bool",
    "str": "std::string",
    "f64s": "std::vector<double>",
    "strs": "std::vector<std::string>",
    "ints": "std::vector<std::int64_t>",
    "map": "::gambol::Value",
    "maps": "std::vector<::gambol::Value>",
    "any": "::gambol::Value",
}
FIELD_TYPE_ENUM = {
    "int": "Int", "float": "Float", "bool": "Bool", "str": "Str", "f64s": "F64s",
    "strs": "Strs", "ints": "Ints", "map": "Map", "maps": "Maps", "any": "Any",
}
# C++ keywords and names the generated structs use themselves: a field with such a name would not compile.
RESERVED = {
    "alignas", "alignof", "and", "asm", "auto", "bitand", "bitor", "bool", "break", "case", "catch", "char",
    "class", "compl", "const", "constexpr", "continue", "decltype", "default", "delete", "do", "double",
    "else", "enum", "explicit", "export", "extern", "false", "float", "for", "friend", "goto", "if",
    "inline", "int", "long", "mutable", "namespace", "new", "noexcept", "not", "nullptr", "operator", "or",
    "private", "protected", "public", "register", "return", "short", "signed", "sizeof", "static",
    "struct", "switch", "template", "this", "throw", "true", "try", "typedef", "typeid", "typename",
    "union", "unsigned", "using", "virtual", "void", "volatile", "while", "xor", "kKind", "kFields",
}


class SchemaError(Exception):
    pass


@dataclass
class FieldDef:
    name: str
    type: str
    required: bool
    default: Any
    doc: str
    finite: bool = False                      # `finite: true`: NaN and +-inf refused
    size: tuple[int, str | None] | None = None  # `size`: (K, NAME) K per name of NAME, (N, None) exactly N
    multiple_of: int = 0                      # `multiple_of`: a whole number of groups of this many values

    @property
    def empty_ok(self) -> bool:
        """An optional field whose default is empty may be empty whatever its size says (as gambol/codec.py)."""
        return not self.required and self.default in ("", None, [])


def _value_checks(fd: dict[str, Any], ftype: str, line: int, where: str, what: str) -> tuple[bool, Any, int]:
    """A field's `finite`, `size` and `multiple_of` (messages/schema.yaml), checked as gambol/codec.py does."""
    finite = fd.get("finite", False)
    if finite not in (True, False) or (finite and ftype not in ("float", "f64s")):
        raise SchemaError(f"{where}:{line}: {what}: finite must be true or false, on a float or f64s field")
    size, raw = None, fd.get("size")
    if raw is not None:
        if ftype not in ("f64s", "ints", "strs"):
            raise SchemaError(f"{where}:{line}: {what}: size is for f64s, ints and strs fields")
        if isinstance(raw, str):
            size = (1, raw)
        elif isinstance(raw, int) and not isinstance(raw, bool) and raw > 0:
            size = (raw, None)
        elif (isinstance(raw, list) and len(raw) == 2 and isinstance(raw[0], int) and not isinstance(raw[0], bool)
              and raw[0] > 0 and isinstance(raw[1], str)):
            size = (raw[0], raw[1])
        else:
            raise SchemaError(f"{where}:{line}: {what}: size must be N, NAME or [K, NAME], got {raw!r}")
    mult = fd.get("multiple_of", 0)
    if isinstance(mult, bool) or not isinstance(mult, int) or mult < 0:
        raise SchemaError(f"{where}:{line}: {what}: multiple_of must be a positive integer")
    return bool(finite), size, mult


@dataclass
class KindDef:
    name: str
    doc: str
    fields: list[FieldDef]


def _plain(node: yaml.Node) -> Any:
    return yaml.safe_load(yaml.serialize(node))


def _mapping(node: yaml.Node, path: str, where: str) -> list[tuple[str, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise SchemaError(f"{where}:{node.start_mark.line + 1}: {path} must be a mapping")
    out = []
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise SchemaError(f"{where}:{k.start_mark.line + 1}: {path}: keys must be names")
        out.append((k.value, v))
    return out


def _identifier(name: str, line: int, where: str, what: str) -> None:
    if not name.isidentifier() or not name.isascii():
        raise SchemaError(f"{where}:{line}: {what} '{name}' is not a valid C++ identifier")
    if name in RESERVED:
        raise SchemaError(f"{where}:{line}: {what} '{name}' is a reserved word in the generated C++")


@dataclass
class TopicDef:
    name: str
    kind: str
    policy: str
    hwm: int
    max_bytes: int
    burst: int


@dataclass
class Extras:
    """The schema's layer names and topic table (read as gambol/codec.py reads them)."""

    layers: list[str]
    defaults: TopicDef
    topics: list[TopicDef]
    character_topics: list[str] = field(default_factory=list)   # docs/multi.md: CHARACTER/TOPIC


TOPIC_KEYS = ("kind", "policy", "hwm", "max_bytes", "burst")


def _topic(name: str, node: yaml.Node, where: str, kinds: set[str]) -> TopicDef:
    line = node.start_mark.line + 1
    row = _plain(node)
    if not isinstance(row, dict) or set(row) != set(TOPIC_KEYS):
        raise SchemaError(f"{where}:{line}: topic {name}: needs exactly {', '.join(TOPIC_KEYS)}")
    if row["kind"] and row["kind"] not in kinds:
        raise SchemaError(f"{where}:{line}: topic {name}: unknown kind {row['kind']!r}")
    if row["policy"] not in ("latest", "queued"):
        raise SchemaError(f"{where}:{line}: topic {name}: policy must be latest or queued")
    for k in ("hwm", "max_bytes", "burst"):
        if isinstance(row[k], bool) or not isinstance(row[k], int) or not 0 < row[k] < 2**31:
            raise SchemaError(f"{where}:{line}: topic {name}: {k} must be a positive integer below 2**31")
    return TopicDef(name, row["kind"] or "", row["policy"], row["hwm"], row["max_bytes"], row["burst"])


def load_extras(path: Path, kinds: list[KindDef]) -> Extras:
    where = str(path)
    top = dict(_mapping(yaml.compose(path.read_text()), "the schema", where))
    for key in ("layers", "topic_defaults", "topics"):
        if key not in top:
            raise SchemaError(f"{where}:1: no '{key}' section")
    layers = _plain(top["layers"])
    if not isinstance(layers, list) or not layers or not all(isinstance(x, str) and x for x in layers):
        raise SchemaError(f"{where}:{top['layers'].start_mark.line + 1}: layers must be a non-empty list of names")
    for x in layers:
        _identifier(x, top["layers"].start_mark.line + 1, where, "layer")
    names = {k.name for k in kinds}
    defaults = _topic("topic_defaults", top["topic_defaults"], where, names)
    topics = [_topic(n, v, where, names) for n, v in _mapping(top["topics"], "topics", where)]
    char = _plain(top["character_topics"]) if "character_topics" in top else []
    known = {t.name for t in topics}
    if not isinstance(char, list) or not all(isinstance(x, str) and x in known for x in char):
        raise SchemaError(f"{where}:1: character_topics must be a list of topics of the table")
    return Extras(layers, defaults, topics, list(char))


def load_schema(path: Path) -> list[KindDef]:
    where = str(path)
    root = yaml.compose(path.read_text())
    if root is None:
        raise SchemaError(f"{where}:1: empty schema")
    top = dict(_mapping(root, "the schema", where))
    if "kinds" not in top:
        raise SchemaError(f"{where}:1: no 'kinds' section")
    kinds: list[KindDef] = []
    for kname, knode in _mapping(top["kinds"], "kinds", where):
        kline = knode.start_mark.line + 1
        _identifier(kname, kline, where, "kind")
        kd = dict(_mapping(knode, f"kind {kname}", where))
        doc = _plain(kd["doc"]) if "doc" in kd else ""
        fields: list[FieldDef] = []
        if "fields" in kd and not (isinstance(kd["fields"], yaml.ScalarNode) and kd["fields"].value in ("", "~")):
            for fname, fnode in _mapping(kd["fields"], f"{kname}.fields", where):
                fline = fnode.start_mark.line + 1
                _identifier(fname, fline, where, f"field {kname}.")
                if fname in HEADER:
                    raise SchemaError(f"{where}:{fline}: {kname}.{fname}: '{fname}' is a header field")
                fd = _plain(fnode)
                if not isinstance(fd, dict) or "type" not in fd:
                    raise SchemaError(f"{where}:{fline}: {kname}.{fname} needs a 'type'")
                if fd["type"] not in CPP_TYPES:
                    raise SchemaError(f"{where}:{fline}: {kname}.{fname}: unknown type {fd['type']!r} "
                                      f"(known: {', '.join(CPP_TYPES)})")
                required = "default" not in fd
                finite, size, mult = _value_checks(fd, fd["type"], fline, where, f"{kname}.{fname}")
                fields.append(FieldDef(fname, fd["type"], required, fd.get("default"), str(fd.get("doc", "")),
                                       finite, size, mult))
        types = {f.name: f.type for f in fields}
        for f in fields:
            if f.size is not None and f.size[1] is not None and types.get(f.size[1]) != "strs":
                raise SchemaError(f"{where}:{kline}: {kname}.{f.name}: size names {f.size[1]!r}, not a strs field "
                                  f"of {kname}")
        kinds.append(KindDef(kname, str(doc), fields))
    return kinds


def cpp_string(s: str) -> str:
    return json.dumps(s, ensure_ascii=True)  # a JSON string literal is a valid C++ string literal here


def comment(text: str) -> str:
    return text.replace("*/", "* /").replace("\n", " ")


def default_initializer(f: FieldDef, where: str) -> str:
    """What goes inside the braces of a field's default member initializer (list defaults: the elements)."""
    t, d = f.type, f.default
    if f.required:
        return {"int": "0", "float": "0.0", "bool": "false", "map": "::gambol::Value::object()",
                "any": "nullptr"}.get(t, "")
    bad = SchemaError(f"{where}: field {f.name}: default {d!r} does not fit type {t}")
    if t == "int":
        if isinstance(d, bool) or not isinstance(d, int):
            raise bad
        return str(d)
    if t == "float":
        if isinstance(d, bool) or not isinstance(d, int | float):
            raise bad
        return repr(float(d))
    if t == "bool":
        if not isinstance(d, bool):
            raise bad
        return "true" if d else "false"
    if t == "str":
        if not isinstance(d, str):
            raise bad
        return cpp_string(d) if d else ""
    if t == "f64s":
        if d in ("", None):
            return ""
        if not isinstance(d, list):
            raise bad
        return ", ".join(repr(float(x)) for x in d)
    if t == "strs":
        if not isinstance(d, list) or not all(isinstance(x, str) for x in d):
            raise bad
        return ", ".join(cpp_string(x) for x in d)
    if t == "ints":
        if not isinstance(d, list):
            raise bad
        return ", ".join(str(int(x)) for x in d)
    if t == "map":
        if d in ({}, None):
            return "::gambol::Value::object()"
        if not isinstance(d, dict):
            raise bad
        return f"::gambol::Value::parse({cpp_string(json.dumps(d))})"
    if t == "maps":
        if d in ([], None):
            return ""
        raise SchemaError(f"{where}: field {f.name}: only an empty default is supported for maps")
    # any
    return f"::gambol::Value::parse({cpp_string(json.dumps(d))})"


def generate_extras(ex: Extras) -> list[str]:
    """Layer names and the topic table, in namespace gambol::msg."""
    out = ["/// Control layers of PoseTarget.layer, lowest priority first (schema `layers`)."]
    out.append(f"inline constexpr std::array<std::string_view, {len(ex.layers)}> kLayerNames{{{{"
               + ", ".join(cpp_string(x) for x in ex.layers) + "}};")
    for x in ex.layers:
        out.append(f"inline constexpr std::string_view kLayer{x[:1].upper()}{x[1:]} = {cpp_string(x)};")
    out.append("")
    out.append("/// One row of the schema's topic table (docs/protocol.md section 6).")
    out.append("struct TopicSpec {")
    out.append("  std::string_view name;")
    out.append("  std::string_view kind;  ///< \"\" = any kind")
    out.append("  bool latest;            ///< latest-value (else queued)")
    out.append("  int hwm;                ///< ZeroMQ high-water mark per connection (messages)")
    out.append("  std::int64_t max_bytes; ///< largest payload accepted")
    out.append("  int burst;              ///< messages per publisher handled per realtime tick (the sim's budget)")
    out.append("};")

    def row(t: TopicDef, name: str) -> str:
        return (f"TopicSpec{{{cpp_string(name)}, {cpp_string(t.kind)}, {'true' if t.policy == 'latest' else 'false'}, "
                f"{t.hwm}, {t.max_bytes}, {t.burst}}}")

    out.append(f"inline constexpr TopicSpec kTopicDefaults = {row(ex.defaults, '')};")
    out.append(f"inline constexpr std::array<TopicSpec, {len(ex.topics)}> kTopics{{{{")
    for t in ex.topics:
        out.append(f"    {row(t, t.name)},")
    out.append("}};")
    out.append("/// Topics that exist once per character as `CHARACTER/TOPIC` (schema `character_topics`, docs/multi.md).")  # noqa: E501
    out.append(f"inline constexpr std::array<std::string_view, {len(ex.character_topics)}> kCharacterTopics{{{{")
    for t in ex.character_topics:
        out.append(f"    {cpp_string(t)},")
    out.append("}};")
    out.append("inline bool is_character_topic(std::string_view name) {")
    out.append("  for (const auto& t : kCharacterTopics)")
    out.append("    if (t == name) return true;")
    out.append("  return false;")
    out.append("}")
    out.append("/// The table row of `name` (a character's `red/state` has the row of `state`), or the defaults (named")
    out.append("/// `name`) for a topic not in the table.")
    out.append("inline TopicSpec topic_spec(std::string_view name) {")
    out.append("  for (const auto& t : kTopics)")
    out.append("    if (t.name == name) return t;")
    out.append("  if (auto slash = name.find('/'); slash != std::string_view::npos && slash > 0 &&")
    out.append("      is_character_topic(name.substr(slash + 1))) {")
    out.append("    for (auto t : kTopics)")
    out.append("      if (t.name == name.substr(slash + 1)) {")
    out.append("        t.name = name;")
    out.append("        return t;")
    out.append("      }")
    out.append("  }")
    out.append("  TopicSpec d = kTopicDefaults;")
    out.append("  d.name = name;")
    out.append("  return d;")
    out.append("}")
    out.append("")
    return out


def generate(kinds: list[KindDef], schema_name: str, extras: Extras | None = None) -> str:
    out: list[str] = []
    w = out.append
    w(f"// Generated from {schema_name} by cpp/tools/gen_messages.py. Do not edit: edit the schema.")
    w("#pragma once")
    w("")
    w('#include "gambol/wire.hpp"')
    w("")
    w("#include <array>")
    w("#include <cstdint>")
    w("#include <string>")
    w("#include <string_view>")
    w("#include <variant>")
    w("#include <vector>")
    w("")
    w("namespace gambol::msg {")
    w("")
    for k in kinds:
        w(f"/// {comment(k.doc)}")
        w(f"struct {k.name} {{")
        w(f"  static constexpr std::string_view kKind = {cpp_string(k.name)};")
        w("  // Header: seq and source are set by Node::publish; stamp too unless the caller passes one.")
        w("  std::int64_t seq = 0;")
        w("  double stamp = 0.0;")
        w("  std::string source;")
        for f in k.fields:
            init = default_initializer(f, f"{schema_name}: {k.name}")
            req = "required" if f.required else f"optional, default {json.dumps(f.default)}"
            doc = f" {comment(f.doc)}" if f.doc else ""
            w(f"  /// {f.type} ({req}).{doc}")
            # `= value` rather than braces: `Value x{Value::object()}` would be a json array holding {}.
            if not init:
                w(f"  {CPP_TYPES[f.type]} {f.name}{{}};")
            elif f.type in ("f64s", "strs", "ints"):
                w(f"  {CPP_TYPES[f.type]} {f.name} = {{{init}}};")
            else:
                w(f"  {CPP_TYPES[f.type]} {f.name} = {init};")
        w(f"  static const std::array<::gambol::wire::FieldSpec, {len(k.fields)}>& fields();")
        w("};")
        w("")
    # Field tables.
    for k in kinds:
        w(f"inline const std::array<::gambol::wire::FieldSpec, {len(k.fields)}>& {k.name}::fields() {{")
        w(f"  static const std::array<::gambol::wire::FieldSpec, {len(k.fields)}> table{{{{")
        for f in k.fields:
            w(f"      {{{cpp_string(f.name)}, ::gambol::FieldType::{FIELD_TYPE_ENUM[f.type]}, "
              f"{'true' if f.required else 'false'}, {'true' if f.finite else 'false'}}},")
        w("  }};")
        w("  return table;")
        w("}")
        w("")
    names = ", ".join(k.name for k in kinds)
    w("/// Any message of the schema.")
    w(f"using AnyMessage = std::variant<{names}>;")
    w("")
    w("/// Names of all kinds, in schema order.")
    w(f"inline constexpr std::array<std::string_view, {len(kinds)}> kKindNames{{{{"
      + ", ".join(cpp_string(k.name) for k in kinds) + "}};")
    w("")
    if extras is not None:
        out.extend(generate_extras(extras))
    w("}  // namespace gambol::msg")
    w("")
    w("namespace gambol::wire {")
    w("")
    # Per-kind read/write/json: overloads found by the templates in codec.hpp.
    for k in kinds:
        w(f"inline void read_fields(Reader& r, msg::{k.name}& m) {{")
        if not k.fields:
            w("  (void)r; (void)m;")
        for i, f in enumerate(k.fields):
            w(f"  r.read(msg::{k.name}::fields()[{i}], m.{f.name});")
        w("}")
        w("/// The schema's sizes (`size`, `multiple_of`), after every field's type, in schema order.")
        w(f"inline void check_sizes(const Reader& r, const msg::{k.name}& m) {{")
        sized = [f for f in k.fields if f.size is not None or f.multiple_of > 1]
        if not sized:
            w("  (void)r; (void)m;")
        for f in sized:
            kk, ref = f.size if f.size is not None else (0, None)
            ref_arg = f"{cpp_string(ref)}, m.{ref}.size()" if ref else "nullptr, 0"
            w(f"  r.check_size({cpp_string(f.name)}, m.{f.name}.size(), {kk}, {ref_arg}, {f.multiple_of}, "
              f"{'true' if f.empty_ok else 'false'});")
        w("}")
        w(f"inline void write_fields(Writer& w, const msg::{k.name}& m) {{")
        if not k.fields:
            w("  (void)w; (void)m;")
        for i, f in enumerate(k.fields):
            w(f"  w.write(msg::{k.name}::fields()[{i}], m.{f.name});")
        w("}")
        w(f"inline void fields_to_json(::gambol::Value& j, const msg::{k.name}& m) {{")
        if not k.fields:
            w("  (void)j; (void)m;")
        for f in k.fields:
            w(f"  j[{cpp_string(f.name)}] = to_value(m.{f.name});")
        w("}")
        w("")
    w("/// Decode the fields of the kind named in the header; throws DecodeError naming topic and field.")
    w("inline msg::AnyMessage decode_kind(Reader& r) {")
    w("  const std::string& kind = r.kind();")
    for k in kinds:
        w(f"  if (kind == msg::{k.name}::kKind) return r.finish(msg::{k.name}{{}});")
    w("  r.unknown_kind();")
    w("}")
    w("")
    w("}  // namespace gambol::wire")
    w("")
    return "\n".join(out)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print("usage: gen_messages.py SCHEMA.yaml OUT.hpp", file=sys.stderr)
        return 2
    schema, target = Path(argv[1]), Path(argv[2])
    try:
        kinds = load_schema(schema)
        text = generate(kinds, "messages/" + schema.name, load_extras(schema, kinds))
    except SchemaError as exc:
        print(f"gen_messages: {exc}", file=sys.stderr)
        return 1
    except yaml.YAMLError as exc:
        print(f"gen_messages: {schema}: {exc}", file=sys.stderr)
        return 1
    target.parent.mkdir(parents=True, exist_ok=True)
    if not target.exists() or target.read_text() != text:  # keep the mtime when nothing changed
        tmp = target.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(target)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
