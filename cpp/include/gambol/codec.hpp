// gambol codec: decode and encode the messages of messages/schema.yaml (header-only).
//
//   gambol::msg::AnyMessage m = gambol::decode("state", payload);          // any kind, validated
//   auto s = gambol::decode_as<gambol::msg::State>("state", payload);       // this kind or DecodeError
//   std::string bytes = gambol::encode(pose_target);                        // canonical bytes
//
// Decoding validates exactly like gambol/codec.py and throws gambol::DecodeError naming the topic and
// the field; encoding writes the header (kind, seq, stamp, source) and then every field in schema
// order, so a canonical payload re-encodes to identical bytes.
#pragma once

#include "gambol/messages.hpp"  // generated from messages/schema.yaml at build time
#include "gambol/wire.hpp"

#include <string>
#include <string_view>
#include <type_traits>
#include <variant>

namespace gambol {

/// Decode and validate one payload of any kind.
inline msg::AnyMessage decode(std::string_view topic, const void* data, std::size_t size) {
  wire::Reader r(topic, static_cast<const char*>(data), size);
  return wire::decode_kind(r);
}
inline msg::AnyMessage decode(std::string_view topic, std::string_view payload) {
  return decode(topic, payload.data(), payload.size());
}

/// True when `kind` names a kind of the schema.
inline bool is_kind(std::string_view kind) {
  for (auto k : msg::kKindNames)
    if (k == kind) return true;
  return false;
}

/// Decode a payload that must be of kind T (another known kind fails on field 'kind').
template <class T>
T decode_as(std::string_view topic, const void* data, std::size_t size) {
  wire::Reader r(topic, static_cast<const char*>(data), size);
  if (r.kind() != T::kKind) {
    if (!is_kind(r.kind())) r.unknown_kind();
    r.fail("kind", "expected " + std::string(T::kKind) + " on this topic, got " + r.kind());
  }
  return r.finish(T{});
}
template <class T>
T decode_as(std::string_view topic, std::string_view payload) {
  return decode_as<T>(topic, payload.data(), payload.size());
}

/// Encode one message with the header it carries (m.seq, m.stamp, m.source).
template <class T, class = std::enable_if_t<!std::is_same_v<std::decay_t<T>, msg::AnyMessage>>>
std::string encode(const T& m) {
  wire::Writer w(T::kKind, m.seq, m.stamp, m.source, T::fields().size());
  wire::write_fields(w, m);
  return w.take();
}
inline std::string encode(const msg::AnyMessage& m) {
  return std::visit([](const auto& x) { return encode(x); }, m);
}

/// The kind name of a message.
template <class T, class = std::enable_if_t<!std::is_same_v<std::decay_t<T>, msg::AnyMessage>>>
std::string_view kind_of(const T&) {
  return T::kKind;
}
inline std::string_view kind_of(const msg::AnyMessage& m) {
  return std::visit([](const auto& x) { return std::decay_t<decltype(x)>::kKind; }, m);
}

/// The header fields of any message.
inline std::int64_t seq_of(const msg::AnyMessage& m) { return std::visit([](const auto& x) { return x.seq; }, m); }
inline double stamp_of(const msg::AnyMessage& m) { return std::visit([](const auto& x) { return x.stamp; }, m); }
inline const std::string& source_of(const msg::AnyMessage& m) {
  return std::visit([](const auto& x) -> const std::string& { return x.source; }, m);
}

/// A message as json: header then fields, f64s as lists of numbers (the form of messages/vectors/*.json).
template <class T, class = std::enable_if_t<!std::is_same_v<std::decay_t<T>, msg::AnyMessage>>>
Value to_json(const T& m) {
  Value j = Value::object();
  j["kind"] = std::string(T::kKind);
  j["seq"] = m.seq;
  j["stamp"] = m.stamp;
  j["source"] = m.source;
  wire::fields_to_json(j, m);
  return j;
}
inline Value to_json(const msg::AnyMessage& m) {
  return std::visit([](const auto& x) { return to_json(x); }, m);
}

}  // namespace gambol
