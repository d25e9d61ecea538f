// gambol wire primitives: msgpack reading and writing of schema fields, validated like gambol/codec.py.
//
// Controller authors do not use this file directly: include "gambol/codec.hpp" (decode / encode)
// or "gambol/node.hpp". The generated "gambol/messages.hpp" builds on these primitives.
#pragma once

#ifndef MSGPACK_NO_BOOST
#define MSGPACK_NO_BOOST
#endif
#include <msgpack.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <deque>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gambol {

/// A free-form value (schema types map, maps, any; params; config). Keeps the order of map keys so
/// a decoded message re-encodes to the same bytes. msgpack bin becomes a json binary value.
using Value = nlohmann::ordered_json;

/// The field types of messages/schema.yaml.
enum class FieldType { Int, Float, Bool, Str, F64s, Strs, Ints, Map, Maps, Any };

inline const char* type_name(FieldType t) {
  switch (t) {
    case FieldType::Int: return "int";
    case FieldType::Float: return "float";
    case FieldType::Bool: return "bool";
    case FieldType::Str: return "str";
    case FieldType::F64s: return "f64s";
    case FieldType::Strs: return "strs";
    case FieldType::Ints: return "ints";
    case FieldType::Map: return "map";
    case FieldType::Maps: return "maps";
    case FieldType::Any: return "any";
  }
  return "?";
}

/// A payload that does not match the schema. field() names the offending field ("" = the payload).
class DecodeError : public std::runtime_error {
 public:
  DecodeError(std::string topic, std::string field, std::string reason)
      : std::runtime_error(format(topic, field, reason)),
        topic_(std::move(topic)), field_(std::move(field)), reason_(std::move(reason)) {}
  const std::string& topic() const noexcept { return topic_; }
  const std::string& field() const noexcept { return field_; }
  const std::string& reason() const noexcept { return reason_; }

 private:
  static std::string format(const std::string& topic, const std::string& field, const std::string& reason) {
    std::string where = field.empty() ? std::string("payload") : "field '" + field + "'";
    return "topic '" + topic + "': " + where + ": " + reason;
  }
  std::string topic_, field_, reason_;
};

/// A message that cannot be encoded (a value that does not fit its field's type).
class EncodeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace wire {

/// One field of a kind, as the schema declares it.
struct FieldSpec {
  const char* name;
  FieldType type;
  bool required;
  bool finite = false;  ///< schema `finite: true`: NaN and +-inf are refused (float, f64s)
};

/// A value that is not finite as Python's repr writes it (the refusals read like gambol/codec.py's).
inline std::string nonfinite_repr(double d) { return std::isnan(d) ? "nan" : d > 0 ? "inf" : "-inf"; }

/// Strict UTF-8 (no overlongs, no surrogates, nothing above U+10FFFF), as Python's decoder.
inline bool valid_utf8(const char* data, std::size_t n) {
  const auto* s = reinterpret_cast<const unsigned char*>(data);
  std::size_t i = 0;
  while (i < n) {
    unsigned char c = s[i];
    if (c < 0x80) { ++i; continue; }
    std::size_t len;
    unsigned lo = 0x80, hi = 0xBF;  // allowed range of the first continuation byte
    if (c >= 0xC2 && c <= 0xDF) len = 2;
    else if (c == 0xE0) { len = 3; lo = 0xA0; }
    else if (c >= 0xE1 && c <= 0xEC) len = 3;
    else if (c == 0xED) { len = 3; hi = 0x9F; }
    else if (c >= 0xEE && c <= 0xEF) len = 3;
    else if (c == 0xF0) { len = 4; lo = 0x90; }
    else if (c >= 0xF1 && c <= 0xF3) len = 4;
    else if (c == 0xF4) { len = 4; hi = 0x8F; }
    else return false;
    if (i + len > n) return false;
    if (s[i + 1] < lo || s[i + 1] > hi) return false;
    for (std::size_t k = 2; k < len; ++k)
      if (s[i + k] < 0x80 || s[i + k] > 0xBF) return false;
    i += len;
  }
  return true;
}

/// The Python type name a msgpack value decodes to, for error messages that read like the Python codec's.
inline const char* py_type(const msgpack::object& o) {
  switch (o.type) {
    case msgpack::type::NIL: return "NoneType";
    case msgpack::type::BOOLEAN: return "bool";
    case msgpack::type::POSITIVE_INTEGER:
    case msgpack::type::NEGATIVE_INTEGER: return "int";
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64: return "float";
    case msgpack::type::STR: return "str";
    case msgpack::type::BIN: return "bytes";
    case msgpack::type::ARRAY: return "list";
    case msgpack::type::MAP: return "dict";
    case msgpack::type::EXT: return "ExtType";
  }
  return "?";
}

inline bool is_int(const msgpack::object& o) {
  return o.type == msgpack::type::POSITIVE_INTEGER || o.type == msgpack::type::NEGATIVE_INTEGER;
}

inline std::string_view as_view(const msgpack::object& o) {
  if (o.type == msgpack::type::STR) return {o.via.str.ptr, o.via.str.size};
  return {o.via.bin.ptr, o.via.bin.size};
}

/// Deepest nesting accepted in a payload (Python's unpacker refuses deep nesting too).
inline constexpr std::size_t kMaxDepth = 512;

/// Reads one payload: unpacks it, checks it the way msgpack-python (raw=False, strict_map_key) does,
/// then the header, then (through read / finish) the fields of its kind in schema order, then
/// undeclared fields; the first problem found is thrown as DecodeError, exactly as gambol/codec.py.
class Reader {
 public:
  Reader(std::string_view topic, const char* data, std::size_t size) : topic_(topic) {
    try {
      std::size_t off = 0;
      // Every element takes at least one byte, every map entry two: sizes beyond that are garbage,
      // refuse them before msgpack allocates for them.
      msgpack::unpack_limit limit(size, size / 2 + 1, size, size, size, kMaxDepth);
      handle_ = msgpack::unpack(
          data, size, off, [](msgpack::type::object_type, std::size_t, void*) { return true; }, nullptr, limit);
      if (off != size) throw std::runtime_error("extra data after the first object");
    } catch (const std::exception& e) {
      fail("", std::string("not msgpack (") + e.what() + ")");
    }
    const msgpack::object& root = handle_.get();
    check_strict(root, 0);
    if (root.type != msgpack::type::MAP) fail("", std::string("expected a map, got ") + py_type(root));
    entries_.reserve(root.via.map.size);
    for (std::uint32_t i = 0; i < root.via.map.size; ++i) {
      const auto& kv = root.via.map.ptr[i];
      std::string_view key = as_view(kv.key);
      if (kv.key.type == msgpack::type::BIN) {
        // Python keeps a bytes key as bytes: it never equals a field name, and it is an undeclared field.
        bin_keys_.push_back("b'" + std::string(key) + "'");
        key = bin_keys_.back();
      }
      auto it = std::find_if(entries_.begin(), entries_.end(), [&](const auto& e) { return e.first == key; });
      if (it != entries_.end()) it->second = &kv.val;  // a repeated key: the last one wins, as in a dict
      else entries_.emplace_back(key, &kv.val);
    }
    kind_ = header_str("kind");
    seq_ = header_int("seq");
    stamp_ = header_float("stamp");
    source_ = header_str("source");
  }

  const std::string& topic() const { return topic_; }
  const std::string& kind() const { return kind_; }
  std::int64_t seq() const { return seq_; }
  double stamp() const { return stamp_; }
  const std::string& source() const { return source_; }

  [[noreturn]] void unknown_kind() const { fail("kind", "unknown message kind '" + kind_ + "'"); }
  [[noreturn]] void fail(const std::string& field, const std::string& reason) const {
    throw DecodeError(topic_, field, reason);
  }

  /// Fill a message of kind T: header, fields in schema order, then refuse undeclared fields.
  template <class T>
  T finish(T m) {
    m.seq = seq_;
    m.stamp = stamp_;
    m.source = source_;
    matched_ = 0;
    read_fields(*this, m);
    if (matched_ + 4 != entries_.size()) {
      std::vector<std::string_view> extra;
      for (const auto& e : entries_) {
        bool known = e.first == "kind" || e.first == "seq" || e.first == "stamp" || e.first == "source";
        for (const auto& f : T::fields()) known = known || e.first == f.name;
        if (!known) extra.push_back(e.first);
      }
      std::sort(extra.begin(), extra.end());
      fail(std::string(extra.empty() ? std::string_view() : extra.front()), "not a field of " + kind_);
    }
    check_sizes(*this, m);  // generated per kind (messages.hpp): the schema's `size` / `multiple_of`
    return m;
  }

  /// A field of n values against the schema's size (k values, or k per name of `ref`, which has ref_n; k 0:
  /// none) and multiple_of; an empty value passes when empty_ok. Refused as gambol/codec.py refuses it.
  void check_size(const char* name, std::size_t n, std::size_t k, const char* ref, std::size_t ref_n,
                  std::size_t multiple_of, bool empty_ok) const {
    if (n == 0 && empty_ok) return;
    if (k > 0) {
      const std::size_t want = ref ? k * ref_n : k;
      if (n != want) {
        std::string per = ref ? " (" + std::to_string(k) + " per name of '" + ref + "', which has " +
                                    std::to_string(ref_n) + ")"
                              : "";
        fail(name, std::to_string(n) + " values, expected " + std::to_string(want) + per);
      }
    }
    if (multiple_of > 1 && n % multiple_of)
      fail(name, std::to_string(n) + " values, not a multiple of " + std::to_string(multiple_of));
  }

  template <class Out>
  void read(const FieldSpec& f, Out& out) {
    const msgpack::object* o = find(f.name);
    if (o == nullptr) {
      if (f.required) fail(f.name, "missing required field of " + kind_);
      return;  // the struct already holds the schema default
    }
    ++matched_;
    convert(f, *o, out);
  }

 private:
  const msgpack::object* find(std::string_view key) const {
    for (const auto& e : entries_)
      if (e.first == key) return e.second;
    return nullptr;
  }

  // msgpack-python with raw=False and strict_map_key refuses invalid UTF-8 and non-str/bytes map keys
  // anywhere in the payload: the payload as a whole is "not msgpack".
  void check_strict(const msgpack::object& o, std::size_t depth) const {
    if (depth > kMaxDepth) fail("", "not msgpack (nested too deeply)");
    switch (o.type) {
      case msgpack::type::STR:
        if (!valid_utf8(o.via.str.ptr, o.via.str.size)) fail("", "not msgpack (a str is not valid UTF-8)");
        break;
      case msgpack::type::ARRAY:
        for (std::uint32_t i = 0; i < o.via.array.size; ++i) check_strict(o.via.array.ptr[i], depth + 1);
        break;
      case msgpack::type::MAP:
        for (std::uint32_t i = 0; i < o.via.map.size; ++i) {
          const auto& kv = o.via.map.ptr[i];
          if (kv.key.type != msgpack::type::STR && kv.key.type != msgpack::type::BIN)
            fail("", std::string("not msgpack (a map key is ") + py_type(kv.key) + ", not str)");
          check_strict(kv.key, depth + 1);
          check_strict(kv.val, depth + 1);
        }
        break;
      default: break;
    }
  }

  const msgpack::object& header(const char* name) const {
    const msgpack::object* o = find(name);
    if (o == nullptr) fail(name, "missing header field");
    return *o;
  }
  std::string header_str(const char* name) const {
    const auto& o = header(name);
    if (o.type != msgpack::type::STR) fail(name, std::string("expected str, got ") + py_type(o));
    return std::string(as_view(o));
  }
  std::int64_t header_int(const char* name) const {
    FieldSpec f{name, FieldType::Int, true};
    std::int64_t v = 0;
    convert(f, header(name), v);
    return v;
  }
  double header_float(const char* name) const {
    FieldSpec f{name, FieldType::Float, true, true};  // the stamp: schema header `finite: true`
    double v = 0;
    convert(f, header(name), v);
    return v;
  }

  [[noreturn]] void wrong(const FieldSpec& f, const msgpack::object& o) const {
    fail(f.name, std::string("expected ") + type_name(f.type) + ", got " + py_type(o));
  }

  std::int64_t to_int(const FieldSpec& f, const msgpack::object& o, const msgpack::object& whole) const {
    if (o.type == msgpack::type::NEGATIVE_INTEGER) return o.via.i64;
    if (o.type != msgpack::type::POSITIVE_INTEGER) wrong(f, whole);
    if (o.via.u64 > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
      fail(f.name, "int " + std::to_string(o.via.u64) + " is out of the signed 64-bit range");
    return static_cast<std::int64_t>(o.via.u64);
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::int64_t& out) const { out = to_int(f, o, o); }

  void convert(const FieldSpec& f, const msgpack::object& o, double& out) const {
    switch (o.type) {
      case msgpack::type::FLOAT32:
      case msgpack::type::FLOAT64:
        out = o.via.f64;
        if (f.finite && !std::isfinite(out)) fail(f.name, nonfinite_repr(out) + " is not finite");
        return;
      case msgpack::type::POSITIVE_INTEGER: out = static_cast<double>(o.via.u64); return;  // widened
      case msgpack::type::NEGATIVE_INTEGER: out = static_cast<double>(o.via.i64); return;
      default: wrong(f, o);
    }
  }

  void convert(const FieldSpec& f, const msgpack::object& o, bool& out) const {
    if (o.type != msgpack::type::BOOLEAN) wrong(f, o);
    out = o.via.boolean;
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::string& out) const {
    if (o.type != msgpack::type::STR) wrong(f, o);
    out.assign(o.via.str.ptr, o.via.str.size);
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::vector<double>& out) const {
    if (o.type != msgpack::type::BIN) fail(f.name, std::string("expected f64s (bin), got ") + py_type(o));
    std::size_t n = o.via.bin.size;
    if (n % 8 != 0) fail(f.name, "f64s length " + std::to_string(n) + " is not a multiple of 8");
    out.resize(n / 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    for (std::size_t i = 0; i < n / 8; ++i) {
      unsigned char b[8];
      for (int k = 0; k < 8; ++k) b[k] = static_cast<unsigned char>(o.via.bin.ptr[i * 8 + 7 - k]);
      std::memcpy(&out[i], b, 8);
    }
#else
    if (n) std::memcpy(out.data(), o.via.bin.ptr, n);  // the wire is little-endian float64, like this host
#endif
    if (f.finite)
      for (std::size_t i = 0; i < out.size(); ++i)
        if (!std::isfinite(out[i]))
          fail(f.name, "value " + std::to_string(i) + " of " + std::to_string(out.size()) + " is " +
                           nonfinite_repr(out[i]) + ", not finite");
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::vector<std::string>& out) const {
    if (o.type != msgpack::type::ARRAY) wrong(f, o);
    out.clear();
    out.reserve(o.via.array.size);
    for (std::uint32_t i = 0; i < o.via.array.size; ++i) {
      const auto& e = o.via.array.ptr[i];
      if (e.type != msgpack::type::STR) wrong(f, o);
      out.emplace_back(e.via.str.ptr, e.via.str.size);
    }
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::vector<std::int64_t>& out) const {
    if (o.type != msgpack::type::ARRAY) wrong(f, o);
    out.clear();
    out.reserve(o.via.array.size);
    for (std::uint32_t i = 0; i < o.via.array.size; ++i) {
      const auto& e = o.via.array.ptr[i];
      if (!is_int(e)) wrong(f, o);
      out.push_back(to_int(f, e, o));
    }
  }

  void convert(const FieldSpec& f, const msgpack::object& o, Value& out) const {
    if (f.type == FieldType::Map) {
      if (o.type != msgpack::type::MAP) wrong(f, o);
      for (std::uint32_t i = 0; i < o.via.map.size; ++i)
        if (o.via.map.ptr[i].key.type != msgpack::type::STR) wrong(f, o);
    }
    out = to_value(f, o);
  }

  void convert(const FieldSpec& f, const msgpack::object& o, std::vector<Value>& out) const {
    if (o.type != msgpack::type::ARRAY) wrong(f, o);
    out.clear();
    out.reserve(o.via.array.size);
    for (std::uint32_t i = 0; i < o.via.array.size; ++i) {
      const auto& e = o.via.array.ptr[i];
      if (e.type != msgpack::type::MAP) wrong(f, o);
      out.push_back(to_value(f, e));
    }
  }

  Value to_value(const FieldSpec& f, const msgpack::object& o) const {
    switch (o.type) {
      case msgpack::type::NIL: return nullptr;
      case msgpack::type::BOOLEAN: return o.via.boolean;
      case msgpack::type::POSITIVE_INTEGER: return o.via.u64;
      case msgpack::type::NEGATIVE_INTEGER: return o.via.i64;
      case msgpack::type::FLOAT32:
      case msgpack::type::FLOAT64: return o.via.f64;
      case msgpack::type::STR: return std::string(o.via.str.ptr, o.via.str.size);
      case msgpack::type::BIN: {
        const auto* p = reinterpret_cast<const std::uint8_t*>(o.via.bin.ptr);
        return Value::binary(std::vector<std::uint8_t>(p, p + o.via.bin.size));
      }
      case msgpack::type::ARRAY: {
        Value a = Value::array();
        for (std::uint32_t i = 0; i < o.via.array.size; ++i) a.push_back(to_value(f, o.via.array.ptr[i]));
        return a;
      }
      case msgpack::type::MAP: {
        Value m = Value::object();
        for (std::uint32_t i = 0; i < o.via.map.size; ++i) {
          const auto& kv = o.via.map.ptr[i];
          // Python would keep a bytes key inside a nested map; a json object cannot hold one.
          if (kv.key.type != msgpack::type::STR) fail(f.name, "map keys must be str (bytes key inside the value)");
          m[std::string(kv.key.via.str.ptr, kv.key.via.str.size)] = to_value(f, kv.val);
        }
        return m;
      }
      case msgpack::type::EXT: fail(f.name, "msgpack ext values are not supported");
    }
    fail(f.name, "unknown msgpack type");
  }

  std::string topic_;
  msgpack::object_handle handle_;
  std::deque<std::string> bin_keys_;  // stable storage for the names of bytes keys
  std::vector<std::pair<std::string_view, const msgpack::object*>> entries_;
  std::string kind_, source_;
  std::int64_t seq_ = 0;
  double stamp_ = 0.0;
  std::size_t matched_ = 0;
};

/// Writes one message: the header, then every field (defaults included) in schema order, the way
/// msgpack-python packs it (compact ints, float64 always, str8 / bin8 where they fit).
class Writer {
 public:
  Writer(std::string_view kind, std::int64_t seq, double stamp, const std::string& source, std::size_t nfields)
      : pk_(buf_) {
    pk_.pack_map(static_cast<std::uint32_t>(4 + nfields));
    key("kind");
    str("kind", kind);
    key("seq");
    pk_.pack_int64(seq);
    key("stamp");
    f64(stamp);
    key("source");
    str("source", source);
  }

  std::string take() const { return std::string(buf_.data(), buf_.size()); }

  void write(const FieldSpec& f, std::int64_t v) { key(f.name); pk_.pack_int64(v); }
  void write(const FieldSpec& f, double v) { key(f.name); f64(v); }
  void write(const FieldSpec& f, bool v) {
    key(f.name);
    if (v) pk_.pack_true(); else pk_.pack_false();
  }
  void write(const FieldSpec& f, const std::string& v) { key(f.name); str(f.name, v); }
  void write(const FieldSpec& f, const std::vector<double>& v) {
    key(f.name);
    const std::size_t n = v.size() * 8;
    if (n > std::numeric_limits<std::uint32_t>::max()) throw EncodeError(std::string(f.name) + ": f64s too long");
    pk_.pack_bin(static_cast<std::uint32_t>(n));
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    for (double d : v) {
      unsigned char b[8], r[8];
      std::memcpy(b, &d, 8);
      for (int k = 0; k < 8; ++k) r[k] = b[7 - k];
      pk_.pack_bin_body(reinterpret_cast<const char*>(r), 8);
    }
#else
    pk_.pack_bin_body(reinterpret_cast<const char*>(v.data()), static_cast<std::uint32_t>(n));
#endif
  }
  void write(const FieldSpec& f, const std::vector<std::string>& v) {
    key(f.name);
    pk_.pack_array(static_cast<std::uint32_t>(v.size()));
    for (const auto& s : v) str(f.name, s);
  }
  void write(const FieldSpec& f, const std::vector<std::int64_t>& v) {
    key(f.name);
    pk_.pack_array(static_cast<std::uint32_t>(v.size()));
    for (auto i : v) pk_.pack_int64(i);
  }
  void write(const FieldSpec& f, const Value& v) {
    if (f.type == FieldType::Map && !v.is_object())
      throw EncodeError(std::string("field '") + f.name + "': expected map, got " + v.type_name());
    key(f.name);
    value(f.name, v);
  }
  void write(const FieldSpec& f, const std::vector<Value>& v) {
    key(f.name);
    pk_.pack_array(static_cast<std::uint32_t>(v.size()));
    for (const auto& m : v) {
      if (!m.is_object())
        throw EncodeError(std::string("field '") + f.name + "': expected maps (a list of maps), got a " +
                          m.type_name());
      value(f.name, m);
    }
  }

 private:
  // Always float64 (0xcb), as msgpack-python packs a float. msgpack-cxx 4's pack_double writes an
  // integral double as an int (and -0.0 as 0), which would change both the bytes and the type.
  void f64(double d) {
    std::uint64_t bits;
    std::memcpy(&bits, &d, 8);
    char b[9];
    b[0] = static_cast<char>(0xcb);
    for (int k = 0; k < 8; ++k) b[1 + k] = static_cast<char>((bits >> (56 - 8 * k)) & 0xff);
    buf_.write(b, 9);
  }

  void key(std::string_view k) {
    pk_.pack_str(static_cast<std::uint32_t>(k.size()));
    pk_.pack_str_body(k.data(), static_cast<std::uint32_t>(k.size()));
  }
  void str(const char* field, std::string_view s) {
    if (!valid_utf8(s.data(), s.size()))
      throw EncodeError(std::string("field '") + field + "': a str is not valid UTF-8");
    key(s);
  }
  void value(const char* field, const Value& v) {
    switch (v.type()) {
      case Value::value_t::null: pk_.pack_nil(); return;
      case Value::value_t::boolean:
        if (v.get<bool>()) pk_.pack_true(); else pk_.pack_false();
        return;
      case Value::value_t::number_integer: pk_.pack_int64(v.get<std::int64_t>()); return;
      case Value::value_t::number_unsigned: pk_.pack_uint64(v.get<std::uint64_t>()); return;
      case Value::value_t::number_float: f64(v.get<double>()); return;
      case Value::value_t::string: str(field, v.get_ref<const std::string&>()); return;
      case Value::value_t::binary: {
        const auto& b = v.get_binary();
        pk_.pack_bin(static_cast<std::uint32_t>(b.size()));
        pk_.pack_bin_body(reinterpret_cast<const char*>(b.data()), static_cast<std::uint32_t>(b.size()));
        return;
      }
      case Value::value_t::array:
        pk_.pack_array(static_cast<std::uint32_t>(v.size()));
        for (const auto& e : v) value(field, e);
        return;
      case Value::value_t::object:
        pk_.pack_map(static_cast<std::uint32_t>(v.size()));
        for (const auto& [k, e] : v.items()) {
          str(field, k);
          value(field, e);
        }
        return;
      case Value::value_t::discarded: break;
    }
    throw EncodeError(std::string("field '") + field + "': a discarded json value cannot be encoded");
  }

  msgpack::sbuffer buf_;
  msgpack::packer<msgpack::sbuffer> pk_;
};

// Field values as json (the form of messages/vectors/*.json: f64s as lists of numbers).
inline Value to_value(std::int64_t v) { return v; }
inline Value to_value(double v) { return v; }
inline Value to_value(bool v) { return v; }
inline Value to_value(const std::string& v) { return v; }
inline Value to_value(const std::vector<double>& v) { return Value(v); }
inline Value to_value(const std::vector<std::string>& v) { return Value(v); }
inline Value to_value(const std::vector<std::int64_t>& v) { return Value(v); }
inline Value to_value(const Value& v) { return v; }
inline Value to_value(const std::vector<Value>& v) {
  Value a = Value::array();
  for (const auto& e : v) a.push_back(e);
  return a;
}

}  // namespace wire
}  // namespace gambol
