// Declared node parameters: a name bound to a member variable, with its type, default and doc.
// Validated at configure like gambol/params.py: an unknown or ill-typed param is a ParamError naming it.
#pragma once

#include "gambol/wire.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace gambol {

/// A configuration that cannot be used (bad node config file, refused params). The node exits with 2.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A parameter that is unknown, of the wrong type or out of range.
class ParamError : public ConfigError {
 public:
  using ConfigError::ConfigError;
};

/// Optional constraints of a parameter (reported by --describe where the Python side knows them).
struct ParamOptions {
  std::optional<double> min;     ///< numbers (and every item of a list of numbers)
  std::optional<double> max;
  std::vector<Value> choices;    ///< the value must be one of these
  bool required = false;         ///< the launch file must give it
  /// A list of exactly this many items (`--describe`: "length"; set with Node::param_options after declaring,
  /// e.g. from a generated params struct: com_offset is x, y).
  std::optional<std::size_t> length;
  std::string length_doc;   ///< what a wrong count is told (default: "expected N items")
  /// A dict whose values are numbers, each within value_min..value_max (`--describe`: "values": {type, min, max}).
  bool number_values = false;
  std::optional<double> value_min;
  std::optional<double> value_max;
};

/// Shorthands: param("expiry", expiry_, "doc", gambol::at_least(0.0)).
inline ParamOptions at_least(double lo) {
  ParamOptions o;
  o.min = lo;
  return o;
}
inline ParamOptions between(double lo, double hi) {
  ParamOptions o;
  o.min = lo;
  o.max = hi;
  return o;
}
inline ParamOptions one_of(std::vector<Value> choices) {
  ParamOptions o;
  o.choices = std::move(choices);
  return o;
}
inline ParamOptions required() {
  ParamOptions o;
  o.required = true;
  return o;
}

/// gambol/suggest.py's did_you_mean: `` (did you mean 'expiry'?)`` or "" when no known name is close
/// (difflib.get_close_matches, case-insensitive, cutoff 0.6, at most 3, best first).
inline std::string did_you_mean(const std::string& name, const std::vector<std::string>& known) {
  auto lower = [](std::string t) {
    for (auto& c : t) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return t;
  };
  // difflib.SequenceMatcher(None, a=candidate, b=word).ratio(): matching blocks by longest common substring,
  // the earliest in a (then in b) on ties, recursively left and right of it (no junk: the strings are short)
  struct Ratio {
    const std::string &a, &b;
    std::size_t matches(std::size_t alo, std::size_t ahi, std::size_t blo, std::size_t bhi) const {
      std::size_t bi = alo, bj = blo, k = 0;
      for (std::size_t i = alo; i < ahi; ++i)
        for (std::size_t j = blo; j < bhi; ++j) {
          std::size_t n = 0;
          while (i + n < ahi && j + n < bhi && a[i + n] == b[j + n]) ++n;
          if (n > k) bi = i, bj = j, k = n;
        }
      if (k == 0) return 0;
      return k + matches(alo, bi, blo, bj) + matches(bi + k, ahi, bj + k, bhi);
    }
  };
  const std::string word = lower(name);
  std::vector<std::pair<double, std::string>> scored;   // (score, lower-case name)
  std::vector<std::pair<std::string, std::string>> by_lower;
  for (const auto& k : known) {
    const std::string l = lower(k);
    bool seen = false;
    for (const auto& [bl, orig] : by_lower) seen = seen || bl == l;
    if (seen) continue;
    by_lower.emplace_back(l, k);
    const std::size_t total = l.size() + word.size();
    // difflib's real_quick_ratio, an upper bound: names of very different lengths are never close (and a
    // megabyte-long unknown name costs nothing)
    if (total && 2.0 * static_cast<double>(std::min(l.size(), word.size())) / static_cast<double>(total) < 0.6)
      continue;
    const double r = total ? 2.0 * static_cast<double>(Ratio{l, word}.matches(0, l.size(), 0, word.size())) /
                                 static_cast<double>(total)
                           : 1.0;
    if (r >= 0.6) scored.emplace_back(r, l);
  }
  std::sort(scored.begin(), scored.end(), [](const auto& x, const auto& y) { return x > y; });   // heapq.nlargest
  if (scored.size() > 3) scored.resize(3);
  if (scored.empty()) return "";
  std::string out = " (did you mean ";
  for (std::size_t i = 0; i < scored.size(); ++i) {
    for (const auto& [bl, orig] : by_lower)
      if (bl == scored[i].second) out += (i ? " or '" : "'") + orig + "'";
  }
  return out + "?)";
}

namespace detail {

/// The Python type name of a json value, for messages that read like gambol/params.py's.
inline const char* py_name(const Value& v) {
  switch (v.type()) {
    case Value::value_t::null: return "NoneType";
    case Value::value_t::boolean: return "bool";
    case Value::value_t::number_integer:
    case Value::value_t::number_unsigned: return "int";
    case Value::value_t::number_float: return "float";
    case Value::value_t::string: return "str";
    case Value::value_t::array: return "list";
    case Value::value_t::object: return "dict";
    default: return "value";
  }
}

[[noreturn]] inline void bad(const std::string& name, const std::string& expected, const Value& got,
                             const std::string& where = "") {
  std::string text = got.dump();
  if (text.size() > 60) text = text.substr(0, 57) + "...";
  throw ParamError("param '" + name + "': " + where + "expected " + expected + ", got " + py_name(got) + " (" +
                   text + ")");
}

inline void check_range(const std::string& name, double v, const ParamOptions& o, const std::string& where = "") {
  if (o.min && v < *o.min)
    throw ParamError("param '" + name + "': " + where + Value(v).dump() + " is below the minimum " +
                     Value(*o.min).dump());
  if (o.max && v > *o.max)
    throw ParamError("param '" + name + "': " + where + Value(v).dump() + " is above the maximum " +
                     Value(*o.max).dump());
}

inline std::int64_t as_int(const std::string& name, const Value& v, const std::string& where = "") {
  if (v.is_number_integer() && !(v.is_number_unsigned() && v.get<std::uint64_t>() > INT64_MAX))
    return v.get<std::int64_t>();
  bad(name, "int", v, where);
}
inline double as_float(const std::string& name, const Value& v, const std::string& where = "") {
  if (v.is_number()) return v.get<double>();  // ints are widened, bools are not numbers in json
  bad(name, "float", v, where);
}

// One overload per supported C++ type: its type name for --describe, and reading it from json.
inline const char* type_of(const std::int64_t*) { return "int"; }
inline const char* type_of(const int*) { return "int"; }
inline const char* type_of(const double*) { return "float"; }
inline const char* type_of(const bool*) { return "bool"; }
inline const char* type_of(const std::string*) { return "str"; }
inline const char* type_of(const std::vector<std::string>*) { return "list"; }
inline const char* type_of(const std::vector<double>*) { return "list"; }
inline const char* type_of(const std::vector<std::int64_t>*) { return "list"; }

inline void read(const std::string& n, const Value& v, std::int64_t& out, const ParamOptions& o) {
  out = as_int(n, v);
  check_range(n, static_cast<double>(out), o);
}
inline void read(const std::string& n, const Value& v, int& out, const ParamOptions& o) {
  std::int64_t x = as_int(n, v);
  if (x < INT32_MIN || x > INT32_MAX) throw ParamError("param '" + n + "': " + v.dump() + " does not fit an int");
  check_range(n, static_cast<double>(x), o);
  out = static_cast<int>(x);
}
inline void read(const std::string& n, const Value& v, double& out, const ParamOptions& o) {
  out = as_float(n, v);
  check_range(n, out, o);
}
inline void read(const std::string& n, const Value& v, bool& out, const ParamOptions&) {
  if (!v.is_boolean()) bad(n, "bool", v);
  out = v.get<bool>();
}
inline void read(const std::string& n, const Value& v, std::string& out, const ParamOptions&) {
  if (!v.is_string()) bad(n, "str", v);
  out = v.get<std::string>();
}
inline void check_length(const std::string& n, const Value& v, const ParamOptions& o) {
  if (o.length && v.size() != *o.length) {
    std::string text = v.dump();
    if (text.size() > 60) text = text.substr(0, 57) + "...";
    const std::string what = o.length_doc.empty() ? "expected " + std::to_string(*o.length) + " items" : o.length_doc;
    throw ParamError("param '" + n + "': " + what + "; got " + text);
  }
}

inline void read(const std::string& n, const Value& v, std::vector<std::string>& out, const ParamOptions& o) {
  if (!v.is_array()) bad(n, "list", v);
  check_length(n, v, o);
  out.clear();
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_string()) bad(n, "str", v[i], "item " + std::to_string(i) + ": ");
    out.push_back(v[i].get<std::string>());
  }
}
inline void read(const std::string& n, const Value& v, std::vector<double>& out, const ParamOptions& o) {
  if (!v.is_array()) bad(n, "list", v);
  check_length(n, v, o);
  out.clear();
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string where = "item " + std::to_string(i) + ": ";
    out.push_back(as_float(n, v[i], where));
    check_range(n, out.back(), o, where);
  }
}
inline void read(const std::string& n, const Value& v, std::vector<std::int64_t>& out, const ParamOptions& o) {
  if (!v.is_array()) bad(n, "list", v);
  check_length(n, v, o);
  out.clear();
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string where = "item " + std::to_string(i) + ": ";
    out.push_back(as_int(n, v[i], where));
    check_range(n, static_cast<double>(out.back()), o, where);
  }
}

}  // namespace detail

/// One declared parameter.
class Param {
 public:
  virtual ~Param() = default;
  const std::string& name() const { return name_; }
  const std::string& doc() const { return doc_; }
  const ParamOptions& options() const { return options_; }
  virtual const char* type() const = 0;
  const Value& default_value() const { return default_; }
  /// Validate `v` and store it in the bound variable; throws ParamError naming the param.
  void set(const Value& v) {
    if (!options_.choices.empty() &&
        std::find(options_.choices.begin(), options_.choices.end(), v) == options_.choices.end()) {
      Value all = Value::array();
      for (const auto& c : options_.choices) all.push_back(c);
      throw ParamError("param '" + name_ + "': " + v.dump() + " is not one of " + all.dump());
    }
    store(v);
  }
  Value describe() const {
    Value d = Value::object();
    d["type"] = type();
    d["default"] = default_;
    d["doc"] = doc_;
    if (!options_.choices.empty()) {
      d["choices"] = Value::array();
      for (const auto& c : options_.choices) d["choices"].push_back(c);
    }
    if (options_.required) d["required"] = true;
    if (options_.min) d["min"] = *options_.min;
    if (options_.max) d["max"] = *options_.max;
    if (options_.length) d["length"] = *options_.length;
    if (options_.number_values) {
      Value values = Value::object();
      values["type"] = "float";
      if (options_.value_min) values["min"] = *options_.value_min;
      if (options_.value_max) values["max"] = *options_.value_max;
      d["values"] = values;
    }
    return d;
  }

 protected:
  Param(std::string name, std::string doc, ParamOptions o, Value dflt)
      : name_(std::move(name)), doc_(std::move(doc)), options_(std::move(o)), default_(std::move(dflt)) {}
  virtual void store(const Value& v) = 0;

 private:
  std::string name_, doc_;
  ParamOptions options_;
  Value default_;
  friend class ParamSet;   // ParamSet::options: constraints added after the declaration
};

/// A parameter bound to a variable of type T (the variable's value at declaration is the default).
template <class T>
class BoundParam final : public Param {
 public:
  BoundParam(std::string name, T& target, std::string doc, ParamOptions o)
      : Param(std::move(name), std::move(doc), std::move(o), Value(target)), target_(&target) {}
  const char* type() const override { return detail::type_of(static_cast<const T*>(nullptr)); }

 private:
  void store(const Value& v) override {
    T tmp{};
    detail::read(name(), v, tmp, options());
    *target_ = std::move(tmp);
  }
  T* target_;
};

/// A free-form parameter (type "dict", "list" or "any") kept as json.
template <>
class BoundParam<Value> final : public Param {
 public:
  BoundParam(std::string name, Value& target, std::string doc, ParamOptions o)
      : Param(std::move(name), std::move(doc), std::move(o), target), target_(&target),
        type_(target.is_object() ? "dict" : target.is_array() ? "list" : "any") {}
  const char* type() const override { return type_; }

 private:
  void store(const Value& v) override {
    if (std::string(type_) == "dict" && !v.is_object()) detail::bad(name(), "dict", v);
    if (std::string(type_) == "list" && !v.is_array()) detail::bad(name(), "list", v);
    if (v.is_array()) detail::check_length(name(), v, options());
    if (options().number_values && v.is_object())
      for (const auto& [k, x] : v.items()) {
        const std::string where = "'" + k + "': ";
        detail::as_float(name(), x, where);
        ParamOptions range;
        range.min = options().value_min;
        range.max = options().value_max;
        detail::check_range(name(), x.get<double>(), range, where);
      }
    *target_ = v;
  }
  Value* target_;
  const char* type_;
};

/// The declared parameters of a node, in declaration order.
class ParamSet {
 public:
  template <class T>
  void declare(const std::string& name, T& target, const std::string& doc, ParamOptions o = {}) {
    for (const auto& p : params_)
      if (p->name() == name) throw std::logic_error("param '" + name + "' declared twice");
    params_.push_back(std::make_unique<BoundParam<T>>(name, target, doc, std::move(o)));
  }

  /// Apply the params of the node config: unknown, ill-typed, out-of-range or missing-required is a ParamError.
  void apply(const Value& given) {
    if (given.is_null()) return apply(Value::object());
    if (!given.is_object()) throw ParamError("'params' must be a mapping, got " + std::string(detail::py_name(given)));
    std::vector<std::string> unknown;
    for (const auto& [k, v] : given.items())
      if (find(k) == nullptr) unknown.push_back(k);
    if (!unknown.empty()) {
      std::sort(unknown.begin(), unknown.end());
      std::vector<std::string> known;
      for (const auto& p : params_) known.push_back(p->name());
      std::sort(known.begin(), known.end());
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      std::string shown = unknown.front();   // (a megabyte-long key is not echoed whole)
      if (shown.size() > 80) shown = shown.substr(0, 77) + "...";
      throw ParamError("unknown param '" + shown + "'" + did_you_mean(unknown.front(), known) +
                       " (known: " + (list.empty() ? "none" : list) + ")");
    }
    for (const auto& p : params_) {
      if (given.contains(p->name())) p->set(given.at(p->name()));
      else if (p->options().required) throw ParamError("param '" + p->name() + "' is required");
    }
  }

  Value describe() const {
    Value d = Value::object();
    for (const auto& p : params_) d[p->name()] = p->describe();
    return d;
  }

  /// The options of a declared param, to add constraints after its declaration (std::logic_error if unknown).
  ParamOptions& options(const std::string& name) {
    for (const auto& p : params_)
      if (p->name() == name) return p->options_;
    throw std::logic_error("no param '" + name + "' declared");
  }

  const Param* find(const std::string& name) const {
    for (const auto& p : params_)
      if (p->name() == name) return p.get();
    return nullptr;
  }

 private:
  std::vector<std::unique_ptr<Param>> params_;
};

}  // namespace gambol
