// gambol node runtime (header-only): one process on the bus, speaking docs/protocol.md.
//
// A node subclasses gambol::Node, declares in its constructor what it has (params bound to members,
// inputs with typed callbacks, outputs), and overrides the lifecycle hooks it needs:
//
//   class Echo : public gambol::Node {
//    public:
//     Echo() : Node("echo pings back") {
//       param("gain", gain_, "how much");
//       subscribe<gambol::msg::Ping>("ping", [this](const gambol::msg::Ping& p) { publish("pong", p); });
//       advertise("pong");
//     }
//    private:
//     double gain_ = 1.0;
//   };
//   GAMBOL_NODE_MAIN(Echo)
//
// Lifecycle (after ros2_control): params are validated and stored -> on_configure() -> sockets,
// handshake -> on_activate() -> callbacks / on_timer() while running -> on_deactivate() ->
// on_shutdown(). SIGINT/SIGTERM end the loop; the node then publishes a last heartbeat
// ("finalizing"), writes RUN_DIR/stats/ID.json and exits 0. Bad config or params: exit 2.
//
// The loop is single-threaded: callbacks, timers and hooks never run concurrently.
#pragma once

#include "gambol/codec.hpp"
#include "gambol/link.h"
#include "gambol/params.hpp"

#include <zmq.hpp>
#include <zmq_addon.hpp>

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/signalfd.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <thread>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace gambol {

// ------------------------------------------------------------------------------------------------
// Topic policies (docs/protocol.md section 6)

enum class Policy { Latest, Queued };

inline const char* policy_name(Policy p) { return p == Policy::Latest ? "latest" : "queued"; }

/// The policy of a topic from the schema's topic table (messages/schema.yaml `topics`, generated into
/// gambol::msg::kTopics); a topic not in the table is queued.
inline Policy default_policy(const std::string& topic) {
  return msg::topic_spec(topic).latest ? Policy::Latest : Policy::Queued;
}

/// A seq jump of more than this is no plausible loss: it counts as one gap of at most this many lost
/// messages and becomes the new baseline, so a hostile or corrupt counter cannot overflow `dropped`.
inline constexpr std::int64_t kMaxGap = std::int64_t{1} << 32;
/// Lockstep: messages held for a later State at most (gambol/node.py PENDING_LIMIT).
inline constexpr std::size_t kPendingLimit = 4096;

/// (source, seq) from the first bytes of a msgpack payload whose map starts with the header fields (the
/// encoders write them first), as gambol/bus.py's _peek_header: used for an oversized payload, which is
/// never decoded, so that the next message does not count it a second time as a gap.
inline std::optional<std::pair<std::string, std::int64_t>> peek_header(const unsigned char* p, std::size_t n) {
  std::size_t i = 0;
  auto have = [&](std::size_t k) { return i + k <= n; };
  auto be = [&](std::size_t k) {
    std::uint64_t v = 0;
    for (std::size_t j = 0; j < k; ++j) v = (v << 8) | p[i + j];
    i += k;
    return v;
  };
  if (!have(1)) return std::nullopt;
  std::size_t entries = 0;
  const unsigned char m = p[i++];
  if ((m & 0xf0) == 0x80) entries = m & 0x0f;
  else if (m == 0xde && have(2)) entries = be(2);
  else if (m == 0xdf && have(4)) entries = be(4);
  else return std::nullopt;
  auto str = [&](std::string& out) -> bool {
    if (!have(1)) return false;
    const unsigned char b = p[i++];
    std::size_t len;
    if ((b & 0xe0) == 0xa0) len = b & 0x1f;
    else if (b == 0xd9 && have(1)) len = be(1);
    else if (b == 0xda && have(2)) len = be(2);
    else if (b == 0xdb && have(4)) len = be(4);
    else return false;
    if (!have(len)) return false;
    out.assign(reinterpret_cast<const char*>(p + i), len);
    i += len;
    return true;
  };
  auto skip_scalar = [&]() -> bool {  // the header's other values: a str, an int or a float
    if (!have(1)) return false;
    const unsigned char b = p[i];
    std::string ignored;
    if ((b & 0xe0) == 0xa0 || b == 0xd9 || b == 0xda || b == 0xdb) return str(ignored);
    ++i;
    if (b <= 0x7f || b >= 0xe0) return true;
    const std::size_t k = b == 0xcc || b == 0xd0 ? 1 : b == 0xcd || b == 0xd1 ? 2 : b == 0xce || b == 0xd2 || b == 0xca ? 4
                          : b == 0xcf || b == 0xd3 || b == 0xcb ? 8 : 0;
    if (k == 0 || !have(k)) return false;
    i += k;
    return true;
  };
  std::optional<std::string> source;
  std::optional<std::int64_t> seq;
  for (std::size_t e = 0; e < std::min<std::size_t>(entries, 4); ++e) {
    std::string key;
    if (!str(key)) return std::nullopt;
    if (key == "source") {
      std::string v;
      if (!str(v)) return std::nullopt;
      source = v;
    } else if (key == "seq") {
      if (!have(1)) return std::nullopt;
      const unsigned char b = p[i++];
      std::uint64_t v;
      if (b <= 0x7f) v = b;
      else if (b == 0xcc && have(1)) v = be(1);
      else if (b == 0xcd && have(2)) v = be(2);
      else if (b == 0xce && have(4)) v = be(4);
      else if (b == 0xcf && have(8)) v = be(8);
      else return std::nullopt;
      if (v == 0 || v >= (std::uint64_t{1} << 63)) return std::nullopt;
      seq = static_cast<std::int64_t>(v);
    } else if (!skip_scalar()) {
      return std::nullopt;
    }
  }
  if (!source || !seq) return std::nullopt;
  return std::make_pair(*source, *seq);
}

// ------------------------------------------------------------------------------------------------
// Logging: "LEVEL id: message" on stderr, the format of the Python nodes. GAMBOL_LOG sets the level.

enum class LogLevel { Debug = 10, Info = 20, Warning = 30, Error = 40 };

inline LogLevel log_level_from_env() {
  const char* e = std::getenv("GAMBOL_LOG");
  std::string s = e ? e : "INFO";
  std::transform(s.begin(), s.end(), s.begin(), ::toupper);
  if (s == "DEBUG") return LogLevel::Debug;
  if (s == "WARNING" || s == "WARN") return LogLevel::Warning;
  if (s == "ERROR") return LogLevel::Error;
  return LogLevel::Info;
}

/// `link`: the node is loaded in process (gambol/link.h): the line goes to the host's log instead of stderr.
inline void log_line(LogLevel level, const std::string& who, const std::string& text,
                     const gambol_link* link = nullptr) {
  static const LogLevel threshold = log_level_from_env();
  if (level < threshold) return;
  if (link) {  // a C string crosses: a NUL in the text would cut the rest of the line off, so it is written \x00
    if (text.find('\0') == std::string::npos) {
      link->log(link->ctx, static_cast<int>(level), who.c_str(), text.c_str());
    } else {
      std::string t;
      for (char c : text) t += c == '\0' ? std::string("\\x00") : std::string(1, c);
      link->log(link->ctx, static_cast<int>(level), who.c_str(), t.c_str());
    }
    return;
  }
  const char* name = level == LogLevel::Debug ? "DEBUG" : level == LogLevel::Info ? "INFO"
                     : level == LogLevel::Warning ? "WARNING" : "ERROR";
  std::string line = std::string(name) + " " + who + ": " + text + "\n";
  std::fwrite(line.data(), 1, line.size(), stderr);  // one write per line: lines of nodes do not interleave
  std::fflush(stderr);
}

// ------------------------------------------------------------------------------------------------
// Node configuration (docs/protocol.md section 3)

/// CURVE keys of a graph that crosses hosts (gambol/keys.py; docs/protocol.md): every publisher is a CURVE
/// server with the graph's server keypair, every subscriber a client with this host's client keypair, and a
/// publisher admits only the clients in `allowed` (plus this host's own client key). Z85 text, 40 characters.
struct CurveKeys {
  std::string server_public, server_secret, client_public, client_secret;
  std::vector<std::string> allowed;  ///< z85 public keys of admitted clients

  /// Binary (32-byte) keys the ZAP handler admits.
  std::set<std::string> admitted() const {
    std::set<std::string> out;
    for (const auto* k : {&client_public}) out.insert(decode(*k));
    for (const auto& k : allowed) out.insert(decode(k));
    return out;
  }

  static std::string decode(const std::string& z85) {
    std::string bin(32, '\0');
    if (z85.size() != 40 || !zmq_z85_decode(reinterpret_cast<uint8_t*>(bin.data()), z85.c_str()))
      throw std::invalid_argument("not a 40-character Z85 CURVE key");
    return bin;
  }
};

struct NodeConfig {
  std::string file;  ///< where it was read from, for messages
  std::string id;
  std::string run_dir;
  Value params = Value::object();
  std::string bind;
  std::vector<std::string> publishes;
  std::vector<std::pair<std::string, std::vector<std::string>>> subscribe;  ///< topic -> endpoints
  std::vector<std::pair<std::string, std::string>> peers;                   ///< node id -> endpoint
  std::vector<std::pair<std::string, std::int64_t>> expect;                 ///< topic -> subscribers
  bool lockstep = false;
  bool lockstep_participant = false;  ///< this node acks ticks and honours barriers
  std::vector<std::string> lockstep_participants;
  double heartbeat_s = 0.2;
  double peer_timeout_s = 1.0;
  double handshake_timeout_s = 20.0;
  double lockstep_timeout_s = 2.0;
  std::map<std::string, Policy> policies;  ///< overrides of topic policies (launch file)
  std::optional<CurveKeys> curve;          ///< none: no CURVE security
  std::vector<int> cpus;                   ///< CPUs for the main thread (launch file / lockstep placement)
  std::vector<int> io_cpus;                ///< CPUs for ZeroMQ's I/O threads (lockstep placement)
  std::string priority = "auto";           ///< launch key priority: auto | normal | realtime (docs/nodes.md)
  std::string character;                   ///< bound to one character (docs/multi.md): its topics' namespace
  Value raw;                               ///< the whole document

  static NodeConfig parse(const Value& j, const std::string& file) {
    auto fail = [&](const std::string& key, const std::string& what) -> void {
      throw ConfigError("node config " + file + ": '" + key + "' " + what);
    };
    if (!j.is_object()) throw ConfigError("node config " + file + ": expected a JSON object");
    NodeConfig c;
    c.file = file;
    c.raw = j;
    auto str = [&](const char* key, std::string& out, bool required) {
      if (!j.contains(key) || j.at(key).is_null()) {
        if (required) fail(key, "is missing");
        return;
      }
      if (!j.at(key).is_string()) fail(key, "must be a string");
      out = j.at(key).get<std::string>();
    };
    auto num = [&](const char* key, double& out) {
      if (!j.contains(key) || j.at(key).is_null()) return;
      if (!j.at(key).is_number() || j.at(key).get<double>() <= 0) fail(key, "must be a number > 0");
      out = j.at(key).get<double>();
    };
    auto strings = [&](const Value& v, const std::string& key) {
      std::vector<std::string> out;
      if (!v.is_array()) fail(key, "must be a list of strings");
      for (const auto& e : v) {
        if (!e.is_string()) fail(key, "must be a list of strings");
        out.push_back(e.get<std::string>());
      }
      return out;
    };
    str("id", c.id, true);
    if (c.id.empty()) fail("id", "must not be empty");
    str("run_dir", c.run_dir, false);
    if (c.run_dir.empty()) c.run_dir = ".";
    str("bind", c.bind, false);
    str("character", c.character, false);
    str("priority", c.priority, false);
    if (j.contains("params") && !j.at("params").is_null()) {
      if (!j.at("params").is_object()) fail("params", "must be a mapping");
      c.params = j.at("params");
    }
    if (j.contains("publishes") && !j.at("publishes").is_null()) c.publishes = strings(j.at("publishes"), "publishes");
    if (j.contains("subscribe") && !j.at("subscribe").is_null()) {
      if (!j.at("subscribe").is_object()) fail("subscribe", "must map topics to lists of endpoints");
      for (const auto& [t, eps] : j.at("subscribe").items()) c.subscribe.emplace_back(t, strings(eps, "subscribe." + t));
    }
    if (j.contains("peers") && !j.at("peers").is_null()) {
      if (!j.at("peers").is_object()) fail("peers", "must map node ids to endpoints");
      for (const auto& [p, ep] : j.at("peers").items()) {
        if (!ep.is_string()) fail("peers." + p, "must be an endpoint string");
        c.peers.emplace_back(p, ep.get<std::string>());
      }
    }
    if (j.contains("expect") && !j.at("expect").is_null()) {
      if (!j.at("expect").is_object()) fail("expect", "must map topics to subscriber counts");
      for (const auto& [t, n] : j.at("expect").items()) {
        if (!n.is_number_integer() || n.get<std::int64_t>() < 0) fail("expect." + t, "must be an integer >= 0");
        c.expect.emplace_back(t, n.get<std::int64_t>());
      }
    }
    if (j.contains("lockstep") && !j.at("lockstep").is_null()) {
      if (!j.at("lockstep").is_boolean()) fail("lockstep", "must be true or false");
      c.lockstep = j.at("lockstep").get<bool>();
    }
    if (j.contains("lockstep_participants") && !j.at("lockstep_participants").is_null())
      c.lockstep_participants = strings(j.at("lockstep_participants"), "lockstep_participants");
    if (j.contains("lockstep_participant") && !j.at("lockstep_participant").is_null()) {
      if (!j.at("lockstep_participant").is_boolean()) fail("lockstep_participant", "must be true or false");
      c.lockstep_participant = j.at("lockstep_participant").get<bool>();
    } else {
      // Without the explicit flag: a lockstep node takes part unless a participant list leaves it out.
      const auto& ps = c.lockstep_participants;
      c.lockstep_participant = ps.empty() || std::find(ps.begin(), ps.end(), c.id) != ps.end();
    }
    auto cpu_list = [&](const char* key, std::vector<int>& out) {
      if (!j.contains(key) || j.at(key).is_null()) return;
      const Value& v = j.at(key);
      if (!v.is_array()) fail(key, "must be a list of CPU numbers");
      for (const auto& e : v) {
        if (!e.is_number_integer() || e.get<std::int64_t>() < 0 || e.get<std::int64_t>() >= CPU_SETSIZE)
          fail(key, "must be a list of CPU numbers");
        out.push_back(static_cast<int>(e.get<std::int64_t>()));
      }
    };
    cpu_list("cpus", c.cpus);
    cpu_list("io_cpus", c.io_cpus);
    num("heartbeat_s", c.heartbeat_s);
    num("peer_timeout_s", c.peer_timeout_s);
    num("handshake_timeout_s", c.handshake_timeout_s);
    num("lockstep_timeout_s", c.lockstep_timeout_s);
    if (j.contains("policies") && !j.at("policies").is_null()) {
      if (!j.at("policies").is_object()) fail("policies", "must map topics to latest | queued");
      for (const auto& [t, p] : j.at("policies").items()) {
        if (p == "latest" || p == "latest-value") c.policies[t] = Policy::Latest;
        else if (p == "queued") c.policies[t] = Policy::Queued;
        else fail("policies." + t, "must be latest or queued");
      }
    }
    if (j.contains("curve") && !j.at("curve").is_null() && !(j.at("curve").is_boolean() && !j.at("curve").get<bool>())) {
      const Value& cv = j.at("curve");
      if (!cv.is_object()) fail("curve", "must be an object of keys (gambol keys DIR makes them)");
      CurveKeys k;
      auto key = [&](const char* name, std::string& out) {
        if (!cv.contains(name) || !cv.at(name).is_string()) fail(std::string("curve.") + name, "is missing");
        out = cv.at(name).get<std::string>();
        try {
          CurveKeys::decode(out);
        } catch (const std::invalid_argument& e) {
          fail(std::string("curve.") + name, e.what());
        }
      };
      key("server_public", k.server_public);
      key("server_secret", k.server_secret);
      key("client_public", k.client_public);
      key("client_secret", k.client_secret);
      if (cv.contains("allowed_clients")) {
        const Value& a = cv.at("allowed_clients");
        if (!a.is_array()) fail("curve.allowed_clients", "must be a list of public keys");
        for (std::size_t i = 0; i < a.size(); ++i) {
          const std::string where = "curve.allowed_clients[" + std::to_string(i) + "]";
          if (!a[i].is_string()) fail(where, "must be a Z85 public key");
          try {
            CurveKeys::decode(a[i].get<std::string>());
          } catch (const std::invalid_argument& e) {
            fail(where, e.what());
          }
          k.allowed.push_back(a[i].get<std::string>());
        }
      }
      c.curve = std::move(k);
    }
    return c;
  }

  static NodeConfig load(const std::string& path) {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) throw ConfigError("node config " + path + ": is a folder, not a file");
    std::ifstream in(path);
    if (!in) throw ConfigError("node config " + path + ": cannot read it: " + std::strerror(errno));
    std::stringstream ss;
    ss << in.rdbuf();
    Value j;
    try {
      j = Value::parse(ss.str());
    } catch (const nlohmann::json::parse_error& e) {
      // Python's json writes a non-finite float as NaN / Infinity, which is not JSON: name the key it was under
      const std::string text = ss.str();
      const std::size_t at = e.byte > 0 ? std::min<std::size_t>(e.byte - 1, text.size()) : 0;
      std::size_t tok = at;
      while (tok > 0 && std::isalpha(static_cast<unsigned char>(text[tok - 1]))) --tok;
      if (tok > 0 && text[tok - 1] == '-') --tok;
      for (const char* word : {"NaN", "Infinity", "-Infinity"}) {
        if (text.compare(tok, std::strlen(word), word) != 0) continue;
        std::string key;
        const std::size_t colon = text.rfind("\":", tok);
        if (colon != std::string::npos) {
          const std::size_t open = text.rfind('"', colon - 1);
          if (open != std::string::npos) key = text.substr(open + 1, colon - open - 1);
        }
        throw ConfigError("node config " + path + ": " + (key.empty() ? "a value" : "'" + key + "'") + " holds " +
                          word + ", a non-finite number JSON cannot carry (give a finite number)");
      }
      throw ConfigError("node config " + path + ": not JSON: " + e.what());
    } catch (const nlohmann::json::exception& e) {   // out_of_range: a number like 1e400
      throw ConfigError("node config " + path + ": not JSON: " + e.what());
    }
    return parse(j, path);
  }

  const std::vector<std::string>* endpoints_of(const std::string& topic) const {
    for (const auto& [t, eps] : subscribe)
      if (t == topic) return &eps;
    return nullptr;
  }
};

// ------------------------------------------------------------------------------------------------
// Counters per topic (the keys of gambol/bus.py's TopicStats)

struct TopicStats {
  std::int64_t published = 0;
  std::int64_t received = 0;
  std::int64_t dropped = 0;     ///< gaps in seq + malformed payloads
  std::int64_t superseded = 0;  ///< latest-value messages replaced by a newer one before delivery
  std::int64_t duplicates = 0;
  std::int64_t malformed = 0;
  std::int64_t restarts = 0;    ///< a publisher started again (its seq went back): the new baseline
  std::int64_t gaps = 0;        ///< seq jumps (each counted in dropped with its size, at most kMaxGap)
  std::int64_t oversize = 0;    ///< payloads over the topic's max_bytes, dropped undecoded (also in dropped)
  std::int64_t forged = 0;      ///< a source that is not the connection's sender (also in dropped)
  std::int64_t throttled = 0;   ///< the sim's per-tick burst budget (the Python sim only; always 0 here)

  Value to_json() const {
    Value j = Value::object();
    j["published"] = published;
    j["received"] = received;
    j["dropped"] = dropped;
    j["superseded"] = superseded;
    j["duplicates"] = duplicates;
    j["malformed"] = malformed;
    j["restarts"] = restarts;
    j["gaps"] = gaps;
    j["oversize"] = oversize;
    j["forged"] = forged;
    j["throttled"] = throttled;
    return j;
  }
};

/// Sequence bookkeeping per (sender, topic), docs/protocol.md section 5. The sender is checked by the
/// connection the message came on (Node::accept) before it gets here.
class SeqTracker {
 public:
  /// Count one valid message; false when it is a duplicate (to be ignored). A jump forward is a counted gap,
  /// a step back a restart; either way the new baseline, so no seq can block the sender's later messages.
  bool accept(const std::string& source, const std::string& topic, std::int64_t seq, TopicStats& st) {
    if (!track(source, topic, seq, st)) return false;
    ++st.received;
    return true;
  }
  /// Whether ``seq`` is the one that comes next from this sender (a baseline exists and seq follows it).
  bool next_is(const std::string& source, const std::string& topic, std::int64_t seq) const {
    auto it = last_.find(std::make_pair(source, topic));
    return it != last_.end() && seq == it->second + 1;
  }
  /// The bookkeeping without counting a delivery (a dropped message whose seq is seen: Node::track_dropped).
  bool track(const std::string& source, const std::string& topic, std::int64_t seq, TopicStats& st) {
    auto key = std::make_pair(source, topic);
    auto it = last_.find(key);
    if (it != last_.end()) {
      const std::int64_t last = it->second;
      if (seq == last + 1) {
      } else if (seq > last) {
        ++st.gaps;
        st.dropped += std::min<std::int64_t>(seq - last - 1, kMaxGap);
      } else if (seq == last) {
        ++st.duplicates;  // a latest-value re-send to a newcomer that this receiver had already
        return false;
      } else {
        ++st.restarts;  // the publisher restarted (or its counter went back)
      }
      it->second = seq;
    } else {
      last_.emplace(std::move(key), seq);  // the first message sets the baseline: nothing counted as lost
    }
    return true;
  }
  /// The last seq seen from source on topic, 0 if none.
  std::int64_t last(const std::string& source, const std::string& topic) const {
    auto it = last_.find({source, topic});
    return it == last_.end() ? 0 : it->second;
  }

 private:
  std::map<std::pair<std::string, std::string>, std::int64_t> last_;
};

// ------------------------------------------------------------------------------------------------
// The node

/// A received, validated message.
/// Thrown out of a linked node's wait when the host kills it (GAMBOL_LINK_KILLED): its life ends at once.
struct Killed {};

struct Received {
  std::string topic;
  msg::AnyMessage msg;
  std::string source;
  std::int64_t seq = 0;
  double stamp = 0.0;
};

class Node {
 public:
  explicit Node(std::string doc = "") : doc_(std::move(doc)) {}
  virtual ~Node() {
    stop_zap();  // a run that failed half-way (a bind refused) may leave the ZAP thread running
    if (sigfd_ >= 0) ::close(sigfd_);
  }
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  /// The whole life of the process: arguments, --describe, config, params, run. Returns the exit code.
  int main(int argc, char** argv) {
    block_signals();  // before any thread exists, so ZeroMQ's threads never take SIGINT/SIGTERM
    die_with_parent();
    return life(argc, argv);
  }

  /// The same life, loaded in process (gambol/link.h): the link instead of sockets, signals and the parent's
  /// death (the host's: a stop or a kill comes as `wait`'s answer); the process's CPUs and priority are the
  /// host's too.
  int main_linked(int argc, char** argv, const gambol_link* link) {
    link_ = link;
    try {
      return life(argc, argv);
    } catch (const Killed&) {
      return -9;
    } catch (...) {  // a `throw 42` out of the node's code: it would cross into the host and abort the whole run
      log_line(LogLevel::Error, id_.empty() ? std::string("node") : id_,
               "fatal: an exception that is not a std::exception (the node's code threw it)", link_);
      return 1;
    }
  }

  /// gambol_link_push: a message from the host, taken by the next poll_once as a socket's would be.
  void link_push(std::string endpoint, std::string topic, int frames, std::string payload) {
    link_inbox_.push_back({std::move(endpoint), std::move(topic), static_cast<std::size_t>(std::max(frames, 0)),
                           std::move(payload)});
  }

 private:
  int life(int argc, char** argv) {
    std::string config_path;
    bool describe_only = false;
    const std::string prog = argc > 0 ? std::filesystem::path(argv[0]).filename().string() : "node";
    for (int i = 1; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "--describe") describe_only = true;
      else if (a == "--config" && i + 1 < argc) config_path = argv[++i];
      else if (a == "--config") {
        std::cerr << prog << ": --config needs a FILE (usage: " << prog << " [--config FILE] [--describe])\n";
        return 2;
      }
      else if (a.rfind("--config=", 0) == 0) config_path = a.substr(9);
      else if (a == "--help" || a == "-h") {
        std::cout << "usage: " << prog << " [--config FILE] [--describe]\n"
                  << "  " << doc_ << "\n  The config file may also be named by GAMBOL_NODE_CONFIG (docs/protocol.md).\n";
        return 0;
      } else {
        std::cerr << prog << ": unknown argument '" << a << "' (usage: " << prog << " [--config FILE] [--describe])\n";
        return 2;
      }
    }
    if (describe_only) {
      std::cout << describe().dump() << std::endl;
      return 0;
    }
    if (config_path.empty()) {
      const char* env = std::getenv("GAMBOL_NODE_CONFIG");
      if (env) config_path = env;
    }
    if (config_path.empty()) {
      log_line(LogLevel::Error, prog, "no config (set GAMBOL_NODE_CONFIG or pass --config FILE)", link_);
      return 2;
    }
    try {
      cfg_ = NodeConfig::load(config_path);
    } catch (const ConfigError& e) {
      log_line(LogLevel::Error, prog, e.what(), link_);
      return 2;
    }
    id_ = cfg_.id;
    try {
      params_.apply(cfg_.params);
    } catch (const ParamError& e) {
      log_error(std::string("bad params: ") + e.what());
      return 2;
    }
    try {
      on_configure();
    } catch (const std::exception& e) {
      log_error(std::string("configure failed: ") + e.what());
      return 2;
    }
    try {
      return run();
    } catch (const Killed&) {
      throw;
    } catch (const std::exception& e) {
      log_error(std::string("fatal: ") + e.what());
      return 1;
    }
  }

 public:
  /// What --describe prints (docs/protocol.md section 3, plus the keys gambol/node.py adds).
  Value describe() const {
    Value d = Value::object();
    d["params"] = params_.describe();
    Value inputs = Value::array(), required = Value::array(), outputs = Value::array(), pol = Value::object();
    for (const auto& in : inputs_) {
      inputs.push_back(in.topic);
      if (in.required) required.push_back(in.topic);
    }
    for (const auto& [t, p] : outputs_) {
      outputs.push_back(t);
      pol[t] = policy_name(p);
    }
    d["inputs"] = inputs;
    d["required_inputs"] = required;
    d["outputs"] = outputs;
    d["policies"] = pol;
    d["lockstep"] = true;
    d["doc"] = doc_;
    d["language"] = "c++";
    return d;
  }

 protected:
  using Clock = std::chrono::steady_clock;

  // --- declarations (call them in the constructor) -------------------------------------------

  /// Declare a param bound to `storage`; its current value is the default. T: int, std::int64_t,
  /// double, bool, std::string, std::vector<std::string|double|std::int64_t>, or gambol::Value
  /// (an object: type "dict", an array: "list", else "any").
  template <class T>
  void param(const std::string& name, T& storage, const std::string& doc, ParamOptions options = {}) {
    params_.declare(name, storage, doc, std::move(options));
  }

  /// The options of a declared param, to constrain it after its declaration (a generated params struct's:
  /// `param_options("com_offset").length = 2;`); `--describe` reports them, so `gambol launch` can too.
  ParamOptions& param_options(const std::string& name) { return params_.options(name); }

  /// Declare an input topic whose messages must be of kind M (another kind counts as dropped).
  template <class M>
  void subscribe(const std::string& topic, std::function<void(const M&)> callback, bool required = true) {
    add_input(topic, std::string(M::kKind), required,
              [cb = std::move(callback)](const Received& r) { cb(std::get<M>(r.msg)); });
  }

  /// Declare an input topic taking any kind.
  void subscribe_any(const std::string& topic, std::function<void(const Received&)> callback, bool required = true) {
    add_input(topic, "", required, std::move(callback));
  }

  /// Declare an output topic (policy: the protocol's default for the topic unless given).
  void advertise(const std::string& topic) { advertise(topic, default_policy(topic)); }
  void advertise(const std::string& topic, Policy policy) {
    for (auto& o : outputs_)
      if (o.first == topic) {
        o.second = policy;
        return;
      }
    outputs_.emplace_back(topic, policy);
  }

  /// Call on_timer() at this rate (wall clock); 0 turns it off.
  void set_rate(double hz) { period_s_ = hz > 0 ? 1.0 / hz : 0.0; }

  /// Whether the node activates itself after the handshake (else it waits, "inactive").
  void set_autostart(bool on) { autostart_ = on; }
  /// Asked once, after the handshake (ReactiveController answers with its `active` param).
  virtual bool start_active() const { return autostart_; }

  // --- lifecycle hooks ------------------------------------------------------------------------

  /// Params are validated and stored. Throw (e.g. ParamError) to refuse: the process exits 2.
  virtual void on_configure() {}
  /// The bus is up and the expected subscribers are there; publishing is allowed from here on.
  virtual void on_activate() {}
  /// Stop acting (a command, or shutdown). Publishing is still allowed.
  virtual void on_deactivate() {}
  /// set_rate() ticks; now = monotonic wall seconds.
  virtual void on_timer(double now) { (void)now; }
  /// A message on a subscribed topic that has no callback (e.g. a topic only the launch file wires).
  virtual void on_message(const Received& r) { (void)r; }
  /// Last hook: after the final heartbeat, before the stats file is written and the sockets close.
  virtual void on_shutdown() {}
  /// Base classes add their figures to the stats file's "report" here (nodes use report() directly).
  virtual void add_to_report(Value& r) { (void)r; }
  /// A peer has been silent for peer_timeout_s / is heard again.
  virtual void on_peer_lost(const std::string& peer) { (void)peer; }
  virtual void on_peer_back(const std::string& peer) { (void)peer; }

  // --- services -------------------------------------------------------------------------------

  /// Publish a message; sets m.seq and m.source, and m.stamp to `stamp` or else the latest sim time.
  /// Returns the seq. Only from on_activate() on (the handshake must be over).
  template <class M>
  std::int64_t publish(const std::string& topic, M m, std::optional<double> stamp = std::nullopt) {
    if (!can_publish()) throw std::logic_error("publish('" + topic + "') before the bus is up: publish from on_activate() on");
    const std::string w = wire(topic);  // bound to a character: `targets` goes out as `red/targets`
    m.seq = ++seq_out_[w];
    m.source = id_;
    m.stamp = stamp ? *stamp : sim_time_;
    send_raw(w, encode(m));
    return m.seq;
  }

  /// Publish an Event on `events` (the supervisor copies it into the run report).
  void event(const std::string& kind, Value data = Value::object()) {
    if (!can_publish()) {
      log_info("event " + kind + " " + data.dump());
      return;
    }
    msg::Event ev;
    ev.event = kind;
    ev.t = sim_time_;
    ev.data = Value::object();
    ev.data["node"] = id_;
    for (const auto& [k, v] : data.items()) ev.data[k] = v;
    publish("events", std::move(ev));
  }

  /// Log an error and publish it as an `error` event.
  void report_error(const std::string& message, Value data = Value::object()) {
    log_error(message);
    data["message"] = message;
    event("error", std::move(data));
  }

  /// Lifecycle transition active <-> inactive (calls on_activate / on_deactivate).
  void set_active(bool on) {
    if (on == active_) return;
    try {
      if (on) {
        active_ = true;
        status_ = "active";
        on_activate();
      } else {
        active_ = false;
        status_ = "inactive";
        on_deactivate();
      }
    } catch (const std::exception& e) {
      active_ = false;
      status_ = "inactive";
      count_callback_error(std::string(on ? "on_activate" : "on_deactivate") + " raised: " + e.what(), "");
    }
  }

  bool active() const { return active_; }
  const std::string& id() const { return id_; }
  const NodeConfig& config() const { return cfg_; }
  /// Simulation time of the latest State received (0 before the first).
  double sim_time() const { return sim_time_; }
  /// True when this node takes part in lockstep (acks ticks, honours barriers).
  bool lockstep() const { return cfg_.lockstep && cfg_.lockstep_participant; }
  /// Monotonic wall seconds.
  static double now() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }
  /// End the loop (as SIGTERM does).
  void stop() { stop_ = true; }
  /// Node-specific results, written into the stats file under "report".
  Value& report() { return report_; }
  const TopicStats& stats(const std::string& topic) { return stats_[topic]; }
  /// Did we hear anything from this peer within peer_timeout_s?
  bool peer_alive(const std::string& peer) const {
    auto it = peers_.find(peer);
    return it != peers_.end() && !it->second.lost;
  }

  void log_debug(const std::string& t) const { log_line(LogLevel::Debug, id_, t, link_); }
  void log_info(const std::string& t) const { log_line(LogLevel::Info, id_, t, link_); }
  void log_warning(const std::string& t) const { log_line(LogLevel::Warning, id_, t, link_); }
  void log_error(const std::string& t) const { log_line(LogLevel::Error, id_, t, link_); }

 private:
  struct Input {
    std::string topic;
    std::string kind;  // "" = any
    bool required;
    std::function<void(const Received&)> callback;
  };
  struct Peer {
    double last_heard = 0;
    bool lost = false;
  };
  /// One SUB socket per publisher endpoint: the connection a message comes in on says who sent it.
  struct Conn {
    std::string endpoint;
    std::string peer;  ///< the node the config names for this endpoint; "" = not named (a tool)
    std::unique_ptr<zmq::socket_t> sock;
    std::set<std::string> topics;
    /// ZeroMQ's socket monitor of `sock` (disconnects, retries: check_connections); closed before `sock`
    std::unique_ptr<zmq::socket_t> mon;
    std::optional<double> down_since;   ///< a disconnect with no retry seen since
    std::int64_t cuts = 0;              ///< times ZeroMQ closed it for good and this node reconnected it
    ~Conn() {
      if (mon && sock) zmq_socket_monitor(sock->handle(), nullptr, 0);
      mon.reset();
    }
    Conn() = default;
    Conn(Conn&&) = default;
    Conn& operator=(Conn&&) = default;
  };

  void add_input(const std::string& topic, std::string kind, bool required, std::function<void(const Received&)> cb) {
    for (const auto& in : inputs_)
      if (in.topic == topic) throw std::logic_error("input '" + topic + "' declared twice");
    inputs_.push_back({topic, std::move(kind), required, std::move(cb)});
  }

  const Input* input(const std::string& topic) const {
    for (const auto& in : inputs_)
      if (in.topic == topic) return &in;
    return nullptr;
  }

  Policy policy(const std::string& topic) const {
    auto it = cfg_.policies.find(local(topic));
    if (it != cfg_.policies.end()) return it->second;
    for (const auto& [t, p] : outputs_)
      if (wire(t) == topic) return p;
    return default_policy(topic);
  }

  /// docs/multi.md: a node bound to a character (config `character`) names its topics plainly (`state`);
  /// on the wire, and in everything the runtime counts or names (stats, seqs, barriers), they are `red/state`.
  std::string wire(const std::string& topic) const {
    if (cfg_.character.empty() || !msg::is_character_topic(topic)) return topic;
    return cfg_.character + "/" + topic;
  }
  std::string local(const std::string& topic) const {
    const std::string& ns = cfg_.character;
    if (ns.empty() || topic.size() <= ns.size() + 1 || topic.compare(0, ns.size(), ns) != 0 || topic[ns.size()] != '/')
      return topic;
    std::string rest = topic.substr(ns.size() + 1);
    return msg::is_character_topic(rest) ? rest : topic;
  }

  // --- signals: blocked in every thread, read through a signalfd in the poll loop --------------
  /// End with the supervisor, whatever the phase: the kernel sends SIGTERM at its death (PR_SET_PDEATHSIG,
  /// read through the signalfd like any SIGTERM); a supervisor that died before this call is caught by
  /// comparing getppid with GAMBOL_SUPERVISOR_PID (also checked in the handshake, see parent_gone).
  void die_with_parent() {
    ::prctl(PR_SET_PDEATHSIG, SIGTERM, 0, 0, 0);
    if (parent_gone()) std::_Exit(128 + SIGTERM);
  }

  static bool parent_gone() {
    const char* want = std::getenv("GAMBOL_SUPERVISOR_PID");
    if (!want || !*want) return false;
    char* end = nullptr;
    const long pid = std::strtol(want, &end, 10);
    return end && *end == '\0' && pid > 0 && static_cast<long>(::getppid()) != pid;
  }

  void block_signals() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    if (sigfd_ < 0) sigfd_ = signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
  }

  void read_signals() {
    signalfd_siginfo si;
    while (::read(sigfd_, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
      log_info(std::string("got ") + (si.ssi_signo == SIGINT ? "SIGINT" : "SIGTERM") + ", stopping");
      stop_ = true;
    }
  }

  // --- sockets --------------------------------------------------------------------------------
  void open_sockets() {
    if (link_) {  // in process: the connections without sockets (they name the endpoints and peers), no XPUB
      if (cfg_.bind.empty() && !outputs_.empty())
        throw ConfigError("node config " + cfg_.file + ": 'bind' is missing but this node publishes");
      wire_connections(false);
      link_open_ = true;  // from here on it may publish, as a process once its XPUB is bound
      return;
    }
    ctx_ = std::make_unique<zmq::context_t>(1);
    // before the first socket: the I/O thread starts with it (lockstep placement keeps it off the sim's CPU)
    for (int cpu : cfg_.io_cpus) zmq_ctx_set(ctx_->handle(), ZMQ_THREAD_AFFINITY_CPU_ADD, cpu);
    if (cfg_.bind.empty() && !outputs_.empty())
      throw ConfigError("node config " + cfg_.file + ": 'bind' is missing but this node publishes");
    if (cfg_.curve && !cfg_.bind.empty()) start_zap(*cfg_.curve);
    if (!cfg_.bind.empty()) {
      pub_ = std::make_unique<zmq::socket_t>(*ctx_, zmq::socket_type::xpub);
      pub_->set(zmq::sockopt::xpub_verbose, 1);
      // one socket carries every topic of this node: its mark is the largest of the topics it publishes
      int sndhwm = 0;
      for (const char* t : {"events", "_hb", "_ack"}) sndhwm = std::max(sndhwm, msg::topic_spec(t).hwm);
      for (const auto& [t, p] : outputs_) sndhwm = std::max(sndhwm, msg::topic_spec(t).hwm);
      pub_->set(zmq::sockopt::sndhwm, sndhwm);
      pub_->set(zmq::sockopt::linger, 200);
      if (cfg_.curve) {
        pub_->set(zmq::sockopt::curve_server, 1);
        pub_->set(zmq::sockopt::curve_publickey, cfg_.curve->server_public);
        pub_->set(zmq::sockopt::curve_secretkey, cfg_.curve->server_secret);
      }
      try {
        pub_->bind(cfg_.bind);
      } catch (const zmq::error_t& e) {
        throw std::runtime_error("cannot bind " + cfg_.bind + ": " + e.what());
      }
    }
    wire_connections(true);
  }

  /// The config's subscriptions: one connection per publisher endpoint (with its SUB socket unless linked).
  void wire_connections(bool sockets) {
    // topics per endpoint first: a connection's options (RCVHWM from its topics) are set before it connects
    std::vector<std::pair<std::string, std::vector<std::string>>> by_ep;
    auto topics_of = [&](const std::string& ep) -> std::vector<std::string>& {
      for (auto& [e, ts] : by_ep)
        if (e == ep) return ts;
      by_ep.emplace_back(ep, std::vector<std::string>{});
      return by_ep.back().second;
    };
    for (const auto& [topic, eps] : cfg_.subscribe) {
      for (const auto& ep : eps) topics_of(ep).push_back(topic);
      subscribe_topic(topic);
      if (!input(local(topic)) && topic != "_hb")
        log_warning("the config wires topic '" + topic + "', which this node does not declare (on_message gets it)");
    }
    for (const auto& [peer, ep] : cfg_.peers) {
      topics_of(ep).push_back("_hb");  // heartbeats of every peer (liveness)
      peers_[peer] = Peer{};
      named_.insert(peer);
    }
    if (!cfg_.peers.empty()) subscribe_topic("_hb");
    for (auto& [ep, ts] : by_ep) {
      Conn c;
      c.endpoint = ep;
      for (const auto& [peer, pep] : cfg_.peers)
        if (pep == ep) c.peer = peer;
      if (!sockets) {
        c.topics.insert(ts.begin(), ts.end());
        conns_.push_back(std::move(c));
        continue;
      }
      int hwm = 0;
      for (const auto& t : ts) hwm = std::max(hwm, msg::topic_spec(t).hwm);
      c.sock = std::make_unique<zmq::socket_t>(*ctx_, zmq::socket_type::sub);
      c.sock->set(zmq::sockopt::rcvhwm, hwm);
      // the hard ceiling: ZeroMQ refuses a frame over it unallocated but closes the connection for good (a
      // protocol error is not retried); the topics' own max_bytes are checked in accept() (counted, no cut)
      c.sock->set(zmq::sockopt::maxmsgsize, msg::kTopicDefaults.max_bytes);
      c.sock->set(zmq::sockopt::linger, 0);
      // a peer that binds after this connects is retried every 10 ms (the first lockstep tick waits for it);
      // one that stays away backs off to 1 s (as the Python bus does)
      c.sock->set(zmq::sockopt::reconnect_ivl, 10);
      c.sock->set(zmq::sockopt::reconnect_ivl_max, 1000);
      if (cfg_.curve) {
        c.sock->set(zmq::sockopt::curve_serverkey, cfg_.curve->server_public);
        c.sock->set(zmq::sockopt::curve_publickey, cfg_.curve->client_public);
        c.sock->set(zmq::sockopt::curve_secretkey, cfg_.curve->client_secret);
      }
      for (const auto& t : ts)
        if (c.topics.insert(t).second) c.sock->set(zmq::sockopt::subscribe, t);
      // a frame over ZMQ_MAXMSGSIZE makes libzmq close the connection and not reconnect (the sender would be
      // cut off for the rest of the run, nothing counted): its monitor says so (check_connections)
      const std::string mon_ep = "inproc://gambol-conn-monitor-" + std::to_string(conns_.size());
      if (zmq_socket_monitor(c.sock->handle(), mon_ep.c_str(),
                             ZMQ_EVENT_DISCONNECTED | ZMQ_EVENT_CONNECT_RETRIED | ZMQ_EVENT_HANDSHAKE_SUCCEEDED) == 0) {
        c.mon = std::make_unique<zmq::socket_t>(*ctx_, zmq::socket_type::pair);
        c.mon->set(zmq::sockopt::linger, 0);
        c.mon->connect(mon_ep);
      }
      c.sock->connect(ep);
      conns_.push_back(std::move(c));
    }
    for (const auto& in : inputs_)
      if (in.required && !cfg_.endpoints_of(wire(in.topic)))
        log_warning("input '" + in.topic + "' is not wired to any publisher");
  }

  /// The ZAP handler (RFC 27) of this process's CURVE publisher: admits the clients whose public key is
  /// allowed, refuses (and logs) any other. It runs in a thread of its own because libzmq asks it from its
  /// I/O thread while the node's loop may be busy; it only reads `admitted`, fixed before it starts.
  void start_zap(const CurveKeys& keys) {
    zap_admitted_ = keys.admitted();
    zap_sock_ = std::make_unique<zmq::socket_t>(*ctx_, zmq::socket_type::rep);
    zap_sock_->set(zmq::sockopt::linger, 0);
    zap_sock_->bind("inproc://zeromq.zap.01");  // bound before the publisher exists: no peer goes unchecked
    zap_thread_ = std::thread([this] {
      zmq::socket_t& rep = *zap_sock_;
      while (!zap_stop_.load()) {
        zmq::pollitem_t item{rep.handle(), 0, ZMQ_POLLIN, 0};
        try {
          zmq::poll(&item, 1, std::chrono::milliseconds(100));
          if (!(item.revents & ZMQ_POLLIN)) continue;
          std::vector<zmq::message_t> req;
          if (!zmq::recv_multipart(rep, std::back_inserter(req), zmq::recv_flags::dontwait)) continue;
          // version, request id, domain, address, identity, mechanism, credentials...
          const bool curve = req.size() >= 7 && req[5].to_string() == "CURVE";
          const bool ok = curve && zap_admitted_.count(req[6].to_string()) > 0;
          if (!ok) zap_refused_.fetch_add(1);
          std::vector<zmq::const_buffer> reply = {
              zmq::buffer(req.size() > 0 ? req[0].to_string_view() : std::string_view("1.0")),
              zmq::buffer(req.size() > 1 ? req[1].to_string_view() : std::string_view("")),
              zmq::str_buffer("200"), zmq::str_buffer("OK"), zmq::str_buffer(""), zmq::str_buffer("")};
          if (!ok) {
            reply[2] = zmq::str_buffer("400");
            reply[3] = zmq::str_buffer("unknown CURVE key");
          }
          zmq::send_multipart(rep, reply);
        } catch (const zmq::error_t&) {
          return;  // the context is going away
        }
      }
    });
  }

  void stop_zap() {
    if (!zap_thread_.joinable()) return;
    zap_stop_.store(true);
    zap_thread_.join();
    zap_sock_.reset();
    if (zap_refused_.load() > 0)
      log_warning("refused " + std::to_string(zap_refused_.load()) + " CURVE peer(s) with an unknown public key");
  }

  void subscribe_topic(const std::string& topic) {
    if (!subscribed_.insert(topic).second) return;
    stats_[topic];
  }

  /// Whether this node has a publisher: its XPUB, or the link of a node loaded in process with a `bind`.
  bool can_publish() const { return pub_ != nullptr || (link_ != nullptr && link_open_ && !cfg_.bind.empty()); }

  void send_raw(const std::string& topic, const std::string& payload) {
    if (link_) {
      link_->send(link_->ctx, topic.data(), topic.size(), payload.data(), payload.size());
    } else {
      pub_->send(zmq::buffer(topic), zmq::send_flags::sndmore);
      pub_->send(zmq::buffer(payload), zmq::send_flags::none);
    }
    ++stats_[topic].published;
    if (policy(topic) == Policy::Latest) last_payload_[topic] = payload;
  }

  /// Subscription notices: count them (handshake); re-send the last value of a latest-value topic.
  void service_xpub() {
    if (!pub_) return;
    while (true) {
      zmq::message_t note;
      if (!pub_->recv(note, zmq::recv_flags::dontwait)) return;
      if (note.size() == 0) continue;
      const auto* b = static_cast<const unsigned char*>(note.data());
      std::string topic(reinterpret_cast<const char*>(b + 1), note.size() - 1);
      if (b[0] == 1) {
        ++subscriptions_[topic];
        auto it = last_payload_.find(topic);
        if (it != last_payload_.end()) {  // a late joiner gets the current value at once
          pub_->send(zmq::buffer(topic), zmq::send_flags::sndmore);
          pub_->send(zmq::buffer(it->second), zmq::send_flags::none);
        }
      } else if (b[0] == 0) {
        auto& n = subscriptions_[topic];
        n = std::max<std::int64_t>(0, n - 1);
      }
    }
  }

  /// Wait for the signal fd, the XPUB (and the connections unless only_xpub); return what they had.
  std::vector<Received> poll_once(double timeout_s, bool only_xpub = false) {
    if (link_) return poll_link(timeout_s, only_xpub);
    std::vector<zmq::pollitem_t> items;
    items.push_back({nullptr, sigfd_, ZMQ_POLLIN, 0});
    if (pub_) items.push_back({pub_->handle(), 0, ZMQ_POLLIN, 0});
    const std::size_t first_conn = items.size();
    if (!only_xpub)
      for (auto& c : conns_) items.push_back({c.sock->handle(), 0, ZMQ_POLLIN, 0});
    const auto ms = std::chrono::milliseconds(static_cast<long>(std::max(0.0, timeout_s) * 1000.0 + 0.999));
    try {
      zmq::poll(items.data(), items.size(), ms);
    } catch (const zmq::error_t& e) {
      if (e.num() != EINTR) throw;
      return {};
    }
    if (items[0].revents & ZMQ_POLLIN) read_signals();
    if (pub_ && (items[1].revents & ZMQ_POLLIN)) service_xpub();
    std::vector<Received> out;
    for (std::size_t i = first_conn; i < items.size(); ++i)
      if (items[i].revents & ZMQ_POLLIN) drain(conns_[i - first_conn], out);
    return out;
  }

  /// Read everything a connection has; latest-value topics keep only the newest per (source, topic).
  void drain(Conn& conn, std::vector<Received>& out) {
    Batch batch;
    const double t = now();
    for (int i = 0; i < 100000; ++i) {
      std::vector<zmq::message_t> frames;
      auto got = zmq::recv_multipart(*conn.sock, std::back_inserter(frames), zmq::recv_flags::dontwait);
      if (!got) break;
      if (frames.empty()) continue;
      take(batch, accept(frames[0].to_string(), frames.size(), frames.back().data(), frames.back().size(), t, conn));
    }
    batch.into(out);
  }

  /// What one connection gave in one read: latest-value topics keep only the newest per (source, topic).
  struct Batch {
    std::vector<std::optional<Received>> items;
    std::map<std::pair<std::string, std::string>, std::size_t> latest_at;
    void into(std::vector<Received>& out) {
      for (auto& r : items)
        if (r) out.push_back(std::move(*r));
    }
  };

  void take(Batch& batch, std::optional<Received> r) {
    if (!r) return;
    if (policy(wire(r->topic)) == Policy::Latest) {
      auto key = std::make_pair(r->source, r->topic);
      auto it = batch.latest_at.find(key);
      if (it != batch.latest_at.end()) {
        batch.items[it->second].reset();
        ++stats_[wire(r->topic)].superseded;
      }
      batch.latest_at[key] = batch.items.size();
    }
    batch.items.push_back(std::move(r));
  }

  /// poll_once for a node loaded in process: the host's wait, then what it pushed, per connection as drain
  /// reads a socket (the host's mail on an endpoint this node has no connection to is not its: dropped unread,
  /// as a SUB socket never receives it).
  std::vector<Received> poll_link(double timeout_s, bool only_xpub) {
    const int answer = link_->wait(link_->ctx, this, std::max(0.0, timeout_s), only_xpub ? 0 : 1);
    if (answer == GAMBOL_LINK_KILLED) throw Killed{};
    if (answer == GAMBOL_LINK_STOP && !stop_) {
      log_info("asked to stop, stopping");
      stop_ = true;
    }
    std::vector<Received> out;
    if (link_inbox_.empty()) return out;
    std::vector<LinkMail> mail;
    mail.swap(link_inbox_);
    const double t = now();
    for (auto& c : conns_) {
      Batch batch;
      for (const auto& m : mail)
        if (m.endpoint == c.endpoint)
          take(batch, accept(m.topic, m.frames, m.payload.data(), m.payload.size(), t, c));
      batch.into(out);
    }
    return out;
  }

  /// Check one message (its topic frame, how many frames it came in, the last frame's bytes) as received on
  /// `conn`: the message, or nothing (counted).
  std::optional<Received> accept(const std::string& topic, std::size_t nframes, const void* data, std::size_t size,
                                 double t, const Conn& conn) {
    if (!subscribed_.count(topic)) return std::nullopt;  // a prefix match of a longer name: not ours, not a drop
    if (nframes != 2) {
      count_malformed(topic, "topic '" + topic + "': expected 2 frames, got " + std::to_string(nframes));
      return std::nullopt;
    }
    const msg::TopicSpec spec = msg::topic_spec(topic);
    auto& st = stats_[topic];
    if (static_cast<std::int64_t>(size) > spec.max_bytes) {
      ++st.oversize;
      count_bad(st, "topic '" + topic + "': payload of " + std::to_string(size) +
                        " bytes is over the topic's max_bytes " + std::to_string(spec.max_bytes), st.oversize);
      track_dropped(data, size, topic, conn, st);
      return std::nullopt;
    }
    Received r;
    r.topic = topic;
    try {
      r.msg = decode(topic, data, size);
    } catch (const DecodeError& e) {
      count_malformed(topic, e.what());
      track_dropped(data, size, topic, conn, st);
      return std::nullopt;
    }
    const Input* in = input(local(topic));
    const std::string want = in && !in->kind.empty() ? in->kind : std::string(spec.kind);
    if (!want.empty() && kind_of(r.msg) != want) {
      count_malformed(topic, DecodeError(topic, "kind", "expected " + want + " on this topic, got " +
                                                            std::string(kind_of(r.msg))).what());
      track_dropped(data, size, topic, conn, st);
      return std::nullopt;
    }
    r.source = source_of(r.msg);
    r.seq = seq_of(r.msg);
    r.stamp = std::visit([](const auto& x) { return x.stamp; }, r.msg);
    // identity: a peer's connection carries only that peer's messages; an unnamed one no configured peer's
    if (conn.peer.empty() ? named_.count(r.source) > 0 : r.source != conn.peer) {
      ++st.forged;
      count_bad(st, "topic '" + topic + "': a message claiming source '" + r.source + "' came from " +
                        (conn.peer.empty() ? conn.endpoint : "'" + conn.peer + "'") + ": dropped", st.forged);
      return std::nullopt;
    }
    if (r.seq < 1) {
      count_malformed(topic, "topic '" + topic + "': field 'seq': " + std::to_string(r.seq) + " is not in 1 .. 2**63-1");
      return std::nullopt;
    }
    auto& peer = peers_[r.source];
    peer.last_heard = t;
    if (peer.lost) {
      peer.lost = false;
      log_info("peer '" + r.source + "' is back");
      on_peer_back(r.source);
    }
    if (!seqs_.accept(r.source, topic, r.seq, st)) return std::nullopt;
    r.topic = local(topic);  // the node's own name for it (its callbacks); counted above under the wire name
    return r;
  }

  /// A message dropped as oversize or malformed, sent by the connection's own peer, whose header names the seq
  /// that comes next: tracked, so the next message shows no gap for it (counted once, as what it was). Any other
  /// seq it names is not believed: a broken message must not move the baseline (gambol/bus.py's too).
  void track_dropped(const void* data, std::size_t size, const std::string& topic, const Conn& conn, TopicStats& st) {
    auto head = peek_header(static_cast<const unsigned char*>(data), std::min<std::size_t>(size, 256));
    if (head && !conn.peer.empty() && head->first == conn.peer && seqs_.next_is(head->first, topic, head->second))
      seqs_.track(head->first, topic, head->second, st);
  }

  void count_bad(TopicStats& st, const std::string& reason, std::int64_t n) {
    ++st.dropped;
    if (n <= 5 || n % 1000 == 0) log_warning(reason + " (" + std::to_string(n) + " so far)");
    bus_errors_.push_back(reason);
    if (bus_errors_.size() > 50) bus_errors_.pop_front();
  }

  void count_malformed(const std::string& topic, const std::string& reason) {
    auto& st = stats_[topic];
    ++st.malformed;
    ++st.dropped;
    if (st.malformed <= 5 || st.malformed % 1000 == 0)
      log_warning("dropped a malformed message (" + std::to_string(st.malformed) + " so far): " + reason);
    bus_errors_.push_back(reason);
    if (bus_errors_.size() > 50) bus_errors_.pop_front();
  }

  void count_callback_error(const std::string& message, const std::string& topic) {
    ++callback_errors_;
    log_error(message);
    if (callback_errors_ <= 20 && can_publish()) {
      Value d = Value::object();
      d["message"] = message;
      if (!topic.empty()) d["topic"] = topic;
      try {
        event("error", d);
      } catch (const std::exception&) {
      }
    }
  }

  // --- delivery -------------------------------------------------------------------------------
  void dispatch(const Received& r) {
    if (r.topic == "_hb") return;  // liveness only (already noted)
    if (r.topic == "state") {
      if (const auto* s = std::get_if<msg::State>(&r.msg)) sim_time_ = s->time;
    }
    try {
      const Input* in = input(r.topic);
      if (in) in->callback(r);
      else on_message(r);
    } catch (const std::exception& e) {
      count_callback_error("callback on topic '" + r.topic + "' raised: " + e.what(), r.topic);
    }
  }

  void route(std::vector<Received>& batch) {
    if (lockstep()) {
      // Everything of the batch is pending before any state of it is delivered (as gambol/node.py does).
      std::vector<Received> states;
      for (auto& r : batch) {
        if (r.topic == "_hb") continue;
        if (r.topic == "state" && std::holds_alternative<msg::State>(r.msg)) states.push_back(std::move(r));
        else pending_.push_back(std::move(r));
      }
      for (auto& st : states) deliver_lockstep_state(std::move(st));
      return;
    }
    for (auto& r : batch) {
      if (r.topic != "_hb") dispatch(r);
    }
  }

  /// More messages held for later States than an honest graph makes (a sender stamping far ahead, a flood):
  /// the ones stamped furthest ahead are dropped and counted, so the wait list cannot grow without bound
  /// (as gambol/node.py's _drop_far_ahead).
  void drop_far_ahead() {
    std::stable_sort(pending_.begin(), pending_.end(),
                     [](const Received& a, const Received& b) { return a.stamp < b.stamp; });
    const std::size_t extra = pending_.size() - kPendingLimit;
    const Received& first = pending_[kPendingLimit];
    const double from = first.stamp;
    const std::string who = first.source, topic = first.topic;
    for (std::size_t i = kPendingLimit; i < pending_.size(); ++i) ++stats_[wire(pending_[i].topic)].dropped;
    pending_.resize(kPendingLimit);
    held_dropped_ += static_cast<std::int64_t>(extra);
    if (held_dropped_ == static_cast<std::int64_t>(extra) || held_dropped_ % 1000 < static_cast<std::int64_t>(extra))
      log_warning("lockstep: over " + std::to_string(kPendingLimit) + " messages held for later states: dropped the " +
                  std::to_string(extra) + " stamped furthest ahead (from t=" + std::to_string(from) + ", e.g. '" + who +
                  "' on " + topic + "; " + std::to_string(held_dropped_) + " so far)");
  }

  /// Lockstep: wait for what the state's barrier says was published before it, deliver that in
  /// (source, topic, seq) order, then the state, then ack the tick.
  void deliver_lockstep_state(Received state) {
    std::deque<Received> states;
    states.push_back(std::move(state));
    while (!states.empty() && !stop_) {
      Received st = std::move(states.front());
      states.pop_front();
      const auto& s = std::get<msg::State>(st.msg);
      struct Want {
        std::string source, topic;
        std::int64_t seq;
      };
      std::vector<Want> wanted;
      if (s.barrier.is_object()) {
        for (const auto& [src, topics] : s.barrier.items()) {
          if (src == id_ || !topics.is_object()) continue;
          for (const auto& [topic, seq] : topics.items())
            if (topic != "state" && subscribed_.count(topic) && seq.is_number_integer())
              wanted.push_back({src, topic, seq.get<std::int64_t>()});
        }
      }
      auto missing = [&] {
        std::vector<std::string> out;
        for (const auto& w : wanted)
          if (seqs_.last(w.source, w.topic) < w.seq) out.push_back(w.source + "/" + w.topic + "#" + std::to_string(w.seq));
        return out;
      };
      const double deadline = now() + cfg_.lockstep_timeout_s;
      while (!stop_) {
        auto miss = missing();
        if (miss.empty()) break;
        if (now() > deadline) {
          std::string list;
          for (const auto& m : miss) list += (list.empty() ? "" : ", ") + m;
          log_warning("lockstep barrier: still missing " + list + " at tick " + std::to_string(s.tick));
          break;
        }
        auto more = poll_once(0.02);
        housekeeping(now());  // heartbeats go on while we wait, so peers do not think us dead
        for (auto& r : more) {
          if (r.topic == "_hb") continue;
          if (r.topic == "state" && std::holds_alternative<msg::State>(r.msg)) states.push_back(std::move(r));
          else pending_.push_back(std::move(r));
        }
      }
      std::stable_sort(pending_.begin(), pending_.end(), [](const Received& a, const Received& b) {
        return std::tie(a.source, a.topic, a.seq) < std::tie(b.source, b.topic, b.seq);
      });
      // Only what was made before this state belongs to it; a message stamped at its time (another
      // participant's answer to it) waits for the next state, wherever it arrived.
      std::vector<Received> now_due, later;
      for (auto& r : pending_) (r.stamp < s.time ? now_due : later).push_back(std::move(r));
      pending_.swap(later);
      if (pending_.size() > kPendingLimit) drop_far_ahead();
      for (const auto& r : now_due) dispatch(r);
      dispatch(st);
      msg::Ack ack;
      ack.tick = s.tick;
      ack.published = Value::object();
      for (const auto& [topic, seq] : seq_out_)
        if (!topic.empty() && topic[0] != '_') ack.published[topic] = seq;
      publish("_ack", std::move(ack));
    }
  }

  // --- phases ---------------------------------------------------------------------------------
  void handshake() {
    const double deadline = now() + cfg_.handshake_timeout_s;
    while (!stop_) {
      Value short_by = Value::object();
      if (link_)   // in process: the host counts the subscribers (no XPUB notices)
        for (const auto& [topic, n] : cfg_.expect)
          subscriptions_[topic] = link_->subscribers(link_->ctx, topic.data(), topic.size());
      for (const auto& [topic, n] : cfg_.expect) {
        auto have = subscriptions_[topic];
        if (have < n) short_by[topic] = n - have;
      }
      if (short_by.empty()) {
        log_debug("handshake complete");
        return;
      }
      const double left = deadline - now();
      if (left <= 0 || !can_publish()) {
        log_warning("handshake timed out; subscribers missing per topic: " + short_by.dump());
        return;
      }
      if (!link_ && parent_gone()) {
        log_info("the supervisor is gone; stopping");
        stop_ = true;
        return;
      }
      poll_once(std::min(0.05, left), /*only_xpub=*/true);
    }
  }

  void heartbeat() {
    if (!can_publish()) return;
    msg::Heartbeat hb;
    hb.node = id_;
    hb.pid = static_cast<std::int64_t>(::getpid());
    hb.status = status_;
    hb.topics = stats_json();
    publish("_hb", std::move(hb));
  }

  /// Heartbeats and peer liveness; called from the loop and while waiting for a lockstep barrier.
  void housekeeping(double t) {
    check_peers(t);
    check_connections(t);
    if (running_ && t >= next_hb_) {
      heartbeat();
      next_hb_ = t + cfg_.heartbeat_s;
    }
  }

  /// gambol/bus.py check_connections: a connection ZeroMQ closed for good (a disconnect its monitor reported
  /// with no retry after it, at the check before this one) is counted (`connection_cuts`), logged, connected
  /// again; what the sender sent meanwhile shows as a gap on its next message. At most every 0.2 s.
  void check_connections(double t) {
    if (t < next_conn_check_) return;
    next_conn_check_ = t + 0.2;
    for (auto& c : conns_) {
      if (!c.mon) continue;
      while (true) {
        std::vector<zmq::message_t> frames;
        std::optional<std::size_t> got;
        try {
          got = zmq::recv_multipart(*c.mon, std::back_inserter(frames), zmq::recv_flags::dontwait);
        } catch (const zmq::error_t&) {
          break;
        }
        if (!got) break;
        std::uint16_t ev = 0;
        if (!frames.empty() && frames[0].size() >= 2) std::memcpy(&ev, frames[0].data(), 2);
        if (ev == ZMQ_EVENT_DISCONNECTED) c.down_since = t;
        else c.down_since.reset();   // ZeroMQ retries by itself, or the connection is up
      }
      if (c.down_since && *c.down_since < t) {   // down since an earlier check: cut for good
        c.down_since.reset();
        ++c.cuts;
        ++connection_cuts_;
        const std::string who = c.peer.empty() ? "an unnamed publisher" : "'" + c.peer + "'";
        const std::string reason = "the connection from " + who + " (" + c.endpoint +
                                   ") was closed by ZeroMQ: a message over the " +
                                   std::to_string(msg::kTopicDefaults.max_bytes) +
                                   " byte ceiling (ZMQ_MAXMSGSIZE) or a protocol error; reconnected, the message is "
                                   "dropped and what " + who + " sent meanwhile is counted as a gap";
        if (c.cuts == 1 || c.cuts % 100 == 0) log_warning(reason + " (" + std::to_string(c.cuts) + " so far)");
        bus_errors_.push_back(reason);
        if (bus_errors_.size() > 50) bus_errors_.pop_front();
        try {
          c.sock->disconnect(c.endpoint);
        } catch (const zmq::error_t&) {   // ZeroMQ already forgot it
        }
        c.sock->connect(c.endpoint);   // the SUB sends its subscriptions again on the new connection
      }
    }
  }

  void check_peers(double t) {
    for (auto& [id, p] : peers_) {
      if (p.lost || t - p.last_heard <= cfg_.peer_timeout_s) continue;
      p.lost = true;
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.1f", t - p.last_heard);
      log_warning("peer '" + id + "' lost (silent for " + buf + " s)");
      try {
        on_peer_lost(id);
      } catch (const std::exception& e) {
        count_callback_error(std::string("on_peer_lost raised: ") + e.what(), "");
      }
    }
  }

  Value stats_json() const {
    Value j = Value::object();
    for (const auto& [t, s] : stats_) j[t] = s.to_json();
    return j;
  }

  void write_stats() {
    namespace fs = std::filesystem;
    Value d = Value::object();
    d["node"] = id_;
    d["pid"] = static_cast<std::int64_t>(::getpid());
    // the run that wrote it: the supervisor's report ignores a stats file another run left in the run dir
    if (const char* run = std::getenv("GAMBOL_RUN_ID")) d["run_id"] = std::string(run);
    d["topics"] = stats_json();
    d["callback_errors"] = callback_errors_;
    if (connection_cuts_) {   // as gambol/node.py's `bus`: only when a peer misbehaved
      Value bus = Value::object();
      bus["connection_cuts"] = connection_cuts_;
      d["bus"] = bus;
      report_["bus"] = bus;
    }
    if (held_dropped_) {  // as gambol/node.py: only when some were dropped (honest reports stay as they were)
      d["held_dropped"] = held_dropped_;
      report_["held_dropped"] = held_dropped_;
    }
    Value errs = Value::array();
    for (std::size_t i = bus_errors_.size() > 10 ? bus_errors_.size() - 10 : 0; i < bus_errors_.size(); ++i)
      errs.push_back(bus_errors_[i]);
    d["bus_errors"] = errs;
    d["priority"] = priority_;
    if (placed_cpus_.empty()) d["cpus"] = nullptr;
    else {
      Value cpus = Value::array();
      for (int c : placed_cpus_) cpus.push_back(static_cast<std::int64_t>(c));
      d["cpus"] = cpus;
    }
    if (!report_.is_null() && !report_.empty()) d["report"] = report_;
    try {
      fs::path dir = fs::path(cfg_.run_dir) / "stats";
      fs::create_directories(dir);
      fs::path tmp = dir / ("." + id_ + ".json.tmp");
      {
        std::ofstream out(tmp);
        out << d.dump() << "\n";
        if (!out) throw std::runtime_error("write failed");
      }
      fs::rename(tmp, dir / (id_ + ".json"));
    } catch (const std::exception& e) {
      log_error(std::string("cannot write the stats file: ") + e.what());
    }
  }

  /// The main thread on the CPUs of config key `cpus`; after open_sockets, so ZeroMQ's I/O threads (and the
  /// ZAP thread) keep the whole machine: sched_setaffinity(0, ...) moves only the calling thread.
  void place_main_thread() {
    if (cfg_.cpus.empty()) return;
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : cfg_.cpus) CPU_SET(c, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) {
      log_error("cannot run on the CPUs of config key cpus (" + std::string(std::strerror(errno)) +
                "); the OS places this node");
      return;
    }
    placed_cpus_ = cfg_.cpus;
  }

  /// Real-time scheduling (SCHED_RR 10, every thread) when the launch file or GAMBOL_PRIORITY say
  /// `realtime` (gambol.node.apply_priority; C++ nodes are controllers, not on the live input path, so `auto`
  /// is normal here). A system that refuses: normal priority and one line.
  void apply_priority() {
    const char* env = std::getenv("GAMBOL_PRIORITY");
    std::string want = env && *env ? env : cfg_.priority;
    if (want != "realtime") return;
    sched_param param{};
    param.sched_priority = 10;
    if (sched_setscheduler(0, SCHED_RR, &param) != 0) {
      priority_ = std::string("normal (real-time scheduling refused: ") + std::strerror(errno) + ")";
      log_info("priority: " + priority_);
      return;
    }
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator("/proc/self/task", ec)) {
      const std::string tid = entry.path().filename().string();
      sched_setscheduler(static_cast<pid_t>(std::stol(tid)), SCHED_RR, &param);  // ZeroMQ's I/O threads too
    }
    priority_ = "realtime";
  }

  int run() {
    open_sockets();
    if (!link_) {  // in process, the thread and its priority are the host's
      place_main_thread();
      apply_priority();
    }
    status_ = "configuring";
    handshake();
    if (!stop_) {
      const double t = now();
      for (auto& [id, p] : peers_) p.last_heard = t;  // peers get peer_timeout_s from now to speak
      if (start_active()) set_active(true);
      else status_ = "inactive";
      running_ = true;
      heartbeat();
    }
    next_hb_ = now() + cfg_.heartbeat_s;
    double next_timer = period_s_ > 0 ? now() : 1e300;
    while (!stop_) {
      double t = now();
      const double wake = std::min(next_hb_, next_timer);
      auto batch = poll_once(std::min(wake - t, 0.25));
      route(batch);
      t = now();
      if (t >= next_timer) {
        try {
          on_timer(t);
        } catch (const std::exception& e) {
          count_callback_error(std::string("on_timer raised: ") + e.what(), "");
        }
        next_timer = std::max(next_timer + period_s_, t);
      }
      housekeeping(t);
    }
    // Shutdown: deactivate, last heartbeat, stats, close (docs/protocol.md section 10).
    if (active_) set_active(false);
    status_ = "finalizing";
    heartbeat();
    try {
      on_shutdown();
    } catch (const std::exception& e) {
      log_error(std::string("on_shutdown raised: ") + e.what());
    }
    add_to_report(report_);
    write_stats();
    conns_.clear();
    pub_.reset();  // linger 200 ms: the last heartbeat still goes out
    stop_zap();
    ctx_.reset();
    return 0;
  }

  std::string doc_;
  std::string id_ = "node";
  NodeConfig cfg_;
  ParamSet params_;
  std::vector<Input> inputs_;
  std::vector<std::pair<std::string, Policy>> outputs_;
  double period_s_ = 0.0;
  bool autostart_ = true;

  int sigfd_ = -1;
  bool stop_ = false;
  bool active_ = false;
  std::string status_ = "configuring";
  double sim_time_ = 0.0;
  double next_hb_ = 0.0;
  bool running_ = false;  // past the handshake: heartbeats are due

  std::unique_ptr<zmq::context_t> ctx_;
  std::vector<int> placed_cpus_;  ///< where place_main_thread put the main thread (empty: the OS decides)
  std::string priority_ = "normal";  ///< what apply_priority got
  std::unique_ptr<zmq::socket_t> pub_;
  std::vector<Conn> conns_;   ///< one SUB socket per publisher endpoint
  std::set<std::string> named_;  ///< the peers the config names (an unnamed connection may not claim them)
  std::unique_ptr<zmq::socket_t> zap_sock_;  // the ZAP handler's socket and thread (CURVE only)
  std::thread zap_thread_;
  std::atomic<bool> zap_stop_{false};
  std::atomic<int> zap_refused_{0};
  std::set<std::string> zap_admitted_;
  std::set<std::string> subscribed_;
  std::map<std::string, std::int64_t> subscriptions_;
  std::map<std::string, std::string> last_payload_;
  std::map<std::string, std::int64_t> seq_out_;
  std::map<std::string, TopicStats> stats_;
  std::map<std::string, Peer> peers_;
  SeqTracker seqs_;
  std::vector<Received> pending_;
  std::int64_t connection_cuts_ = 0;   ///< connections ZeroMQ closed for good, reconnected (check_connections)
  double next_conn_check_ = 0.0;
  std::int64_t held_dropped_ = 0;  ///< messages dropped from pending_ over kPendingLimit (drop_far_ahead)
  std::deque<std::string> bus_errors_;
  std::int64_t callback_errors_ = 0;
  Value report_ = Value::object();
  const gambol_link* link_ = nullptr;  ///< loaded in process: the host's link instead of sockets (gambol/link.h)
  bool link_open_ = false;  ///< loaded in process: its connections are wired (a process: its XPUB is bound)
  struct LinkMail {
    std::string endpoint, topic;
    std::size_t frames;
    std::string payload;
  };
  std::vector<LinkMail> link_inbox_;  ///< what the host pushed during its last wait
};

}  // namespace gambol

/// The main() of a node executable: `GAMBOL_NODE_MAIN(MyNode)`.
/// The same node is also built as bin/gambol_NAME.so, loaded in process (gambol/link.h): the two C functions.
#define GAMBOL_NODE_MAIN(NodeClass)                                                                              \
  int main(int argc, char** argv) {                                                                              \
    NodeClass node;                                                                                              \
    return node.main(argc, argv);                                                                                \
  }                                                                                                              \
  extern "C" __attribute__((visibility("default"))) int gambol_node_run_linked(int argc, char** argv,           \
                                                                               const gambol_link* link) {       \
    NodeClass node;                                                                                              \
    return node.main_linked(argc, argv, link);                                                                   \
  }                                                                                                              \
  extern "C" __attribute__((visibility("default"))) int gambol_link_abi(void) { return GAMBOL_LINK_ABI; }        \
  extern "C" __attribute__((visibility("default"))) void gambol_link_push(                                      \
      void* node, const char* ep, size_t ep_len, const char* topic, size_t topic_len, int frames,                \
      const char* payload, size_t payload_len) {                                                                 \
    static_cast<gambol::Node*>(node)->link_push(std::string(ep, ep_len), std::string(topic, topic_len), frames, \
                                                std::string(payload, payload_len));                              \
  }
