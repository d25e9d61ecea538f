// Runtime pieces that need no sockets: sequence bookkeeping, params, node config.
#include "gambol/node.hpp"

#include <gtest/gtest.h>

using gambol::ParamError;
using gambol::ParamSet;
using gambol::SeqTracker;
using gambol::TopicStats;
using gambol::Value;

namespace {

TEST(SeqTracker, CountsGapsDuplicatesAndRestarts) {
  SeqTracker t;
  TopicStats st;
  EXPECT_TRUE(t.accept("sim", "state", 5, st));  // baseline: nothing counted as lost before it
  EXPECT_EQ(st.dropped, 0);
  EXPECT_TRUE(t.accept("sim", "state", 6, st));
  EXPECT_TRUE(t.accept("sim", "state", 10, st));  // 7, 8, 9 lost
  EXPECT_EQ(st.dropped, 3);
  EXPECT_EQ(st.gaps, 1);
  EXPECT_FALSE(t.accept("sim", "state", 10, st));  // the latest-value re-send of one it had: ignored
  EXPECT_EQ(st.duplicates, 1);
  EXPECT_TRUE(t.accept("sim", "state", 1, st));  // restarted publisher
  EXPECT_EQ(st.restarts, 1);
  EXPECT_EQ(st.dropped, 3);
  EXPECT_EQ(st.received, 4);
  EXPECT_EQ(t.last("sim", "state"), 1);
  EXPECT_EQ(t.last("other", "state"), 0);
  TopicStats other;
  EXPECT_TRUE(t.accept("other", "state", 1, other));  // per (source, topic)
  EXPECT_EQ(other.dropped, 0);
}

TEST(SeqTracker, AJumpIsOneCappedGapAndTheNewBaselineNeverABlock) {
  // issue 17.1: one message with seq 2**62 made every later real message a "duplicate", and dropped ~4.6e18
  SeqTracker t;
  TopicStats st;
  EXPECT_TRUE(t.accept("balance", "targets", 1, st));
  EXPECT_TRUE(t.accept("balance", "targets", std::int64_t{1} << 62, st));
  EXPECT_EQ(st.gaps, 1);
  EXPECT_EQ(st.dropped, gambol::kMaxGap);
  EXPECT_TRUE(t.accept("balance", "targets", 2, st));  // back: a restart, the new baseline
  EXPECT_TRUE(t.accept("balance", "targets", 3, st));
  EXPECT_EQ(st.restarts, 1);
  EXPECT_EQ(st.duplicates, 0);
  EXPECT_EQ(st.received, 4);
}

TEST(PeekHeader, ReadsSourceAndSeqFromTheFirstBytes) {
  gambol::msg::PoseTarget m;
  m.seq = 1234567;
  m.source = "balance";
  m.layer = "reactive";
  m.q.assign(100000, 0.0);
  const std::string payload = gambol::encode(m);
  auto head = gambol::peek_header(reinterpret_cast<const unsigned char*>(payload.data()), 256);
  ASSERT_TRUE(head.has_value());
  EXPECT_EQ(head->first, "balance");
  EXPECT_EQ(head->second, 1234567);
  EXPECT_FALSE(gambol::peek_header(reinterpret_cast<const unsigned char*>("\xc1 junk"), 6).has_value());
}

TEST(TopicTable, ComesFromTheSchema) {
  EXPECT_EQ(gambol::default_policy("state"), gambol::Policy::Latest);
  EXPECT_EQ(gambol::default_policy("targets"), gambol::Policy::Queued);  // it once said latest here
  EXPECT_EQ(gambol::default_policy("no/such/topic"), gambol::Policy::Queued);
  EXPECT_EQ(gambol::msg::topic_spec("targets").kind, "PoseTarget");
  EXPECT_EQ(gambol::msg::kLayerNames.size(), 4u);
  EXPECT_EQ(gambol::msg::kLayerReactive, "reactive");
}

struct Holder {
  std::vector<std::string> joints;
  std::vector<double> angles{1.0};
  double expiry = 0.5;
  std::int64_t count = 3;
  bool on = true;
  std::string mode = "a";
  Value extra = Value::object();
  ParamSet ps;
  Holder() {
    ps.declare("joints", joints, "j");
    ps.declare("angles", angles, "a", gambol::between(-180.0, 180.0));
    ps.declare("expiry", expiry, "e", gambol::at_least(0.0));
    ps.declare("count", count, "c");
    ps.declare("on", on, "o");
    ps.declare("mode", mode, "m", gambol::one_of({"a", "b"}));
    ps.declare("extra", extra, "x");
  }
};

std::string error_of(const Value& given) {
  Holder h;
  try {
    h.ps.apply(given);
  } catch (const ParamError& e) {
    return e.what();
  }
  return "";
}

TEST(Params, AppliesAndWidens) {
  Holder h;
  h.ps.apply(Value::parse(R"({"joints": ["a", "b"], "angles": [10, 20.5], "expiry": 1, "count": 7,
                              "on": false, "mode": "b", "extra": {"k": 1}})"));
  EXPECT_EQ(h.joints, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(h.angles, (std::vector<double>{10.0, 20.5}));
  EXPECT_DOUBLE_EQ(h.expiry, 1.0);
  EXPECT_EQ(h.count, 7);
  EXPECT_FALSE(h.on);
  EXPECT_EQ(h.mode, "b");
  EXPECT_EQ(h.extra["k"], 1);
}

TEST(Params, DefaultsStayWhenAbsent) {
  Holder h;
  h.ps.apply(Value::object());
  EXPECT_DOUBLE_EQ(h.expiry, 0.5);
  EXPECT_EQ(h.angles, (std::vector<double>{1.0}));
}

TEST(Params, ErrorsNameTheParam) {
  EXPECT_NE(error_of(Value::parse(R"({"bogus": 1})")).find("unknown param 'bogus'"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"expiry": "x"})")).find("param 'expiry': expected float, got str"),
            std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"expiry": true})")).find("param 'expiry'"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"count": 2.5})")).find("param 'count': expected int, got float"),
            std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"joints": ["a", 3]})")).find("param 'joints': item 1: expected str"),
            std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"angles": [0, 200]})")).find("above the maximum"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"expiry": -1})")).find("below the minimum"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"mode": "c"})")).find("param 'mode'"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"extra": [1]})")).find("param 'extra': expected dict"), std::string::npos);
  EXPECT_NE(error_of(Value::parse(R"({"on": 1})")).find("param 'on': expected bool"), std::string::npos);
}

TEST(Params, FailedApplyLeavesTheValue) {
  Holder h;
  EXPECT_THROW(h.ps.apply(Value::parse(R"({"angles": [1, "x"]})")), ParamError);
  EXPECT_EQ(h.angles, (std::vector<double>{1.0}));
}

TEST(Params, DescribeHasTypeDefaultDoc) {
  Holder h;
  Value d = h.ps.describe();
  EXPECT_EQ(d["joints"]["type"], "list");
  EXPECT_EQ(d["expiry"]["type"], "float");
  EXPECT_EQ(d["expiry"]["default"], 0.5);
  EXPECT_EQ(d["count"]["type"], "int");
  EXPECT_EQ(d["on"]["type"], "bool");
  EXPECT_EQ(d["mode"]["choices"], Value::parse(R"(["a", "b"])"));
  EXPECT_EQ(d["extra"]["type"], "dict");
  EXPECT_EQ(d["angles"]["doc"], "a");
}

TEST(NodeConfig, ParsesTheProtocolExample) {
  auto c = gambol::NodeConfig::parse(Value::parse(R"({
    "id": "sim", "run_dir": "/tmp/x", "params": {"seed": 0}, "bind": "ipc:///tmp/x/sim.pub",
    "publishes": ["state", "events"], "subscribe": {"targets": ["ipc:///a", "ipc:///b"]},
    "peers": {"sequencer": "ipc:///a"}, "expect": {"state": 3, "events": 1}, "lockstep": false,
    "lockstep_participants": ["sequencer", "balance"], "heartbeat_s": 0.2, "peer_timeout_s": 1.0,
    "handshake_timeout_s": 20.0, "curve": null})"), "x.json");
  EXPECT_EQ(c.id, "sim");
  EXPECT_EQ(c.subscribe.size(), 1u);
  EXPECT_EQ(c.subscribe[0].second.size(), 2u);
  EXPECT_EQ(c.expect[0], (std::pair<std::string, std::int64_t>{"state", 3}));
  EXPECT_FALSE(c.lockstep);
  EXPECT_FALSE(c.lockstep_participant);  // not in the participant list
  EXPECT_FALSE(c.curve.has_value());
  EXPECT_DOUBLE_EQ(c.lockstep_timeout_s, 2.0);
}

TEST(NodeConfig, ErrorsNameTheKey) {
  auto err = [](const char* text) {
    try {
      gambol::NodeConfig::parse(Value::parse(text), "f.json");
    } catch (const gambol::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(err(R"({"run_dir": "."})").find("'id' is missing"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "heartbeat_s": -1})").find("'heartbeat_s'"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "expect": {"x": "two"}})").find("'expect.x'"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "subscribe": {"state": "ipc:///x"}})").find("'subscribe.state'"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "policies": {"x": "fast"}})").find("'policies.x'"), std::string::npos);
  EXPECT_NE(err(R"({"id": 5})").find("f.json"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "cpus": [0, -1]})").find("'cpus'"), std::string::npos);
  EXPECT_NE(err(R"({"id": "a", "cpus": "0"})").find("'cpus'"), std::string::npos);
  EXPECT_EQ(gambol::NodeConfig::parse(Value::parse(R"({"id": "a", "cpus": [1, 0]})"), "f.json").cpus,
            (std::vector<int>{1, 0}));
  EXPECT_EQ(err(R"({"id": "a", "cpus": null})"), "");
  EXPECT_NE(err(R"({"id": "a", "io_cpus": [true]})").find("'io_cpus'"), std::string::npos);
  EXPECT_EQ(gambol::NodeConfig::parse(Value::parse(R"({"id": "a", "io_cpus": [1]})"), "f.json").io_cpus,
            (std::vector<int>{1}));
  EXPECT_EQ(err(R"({"id": "a"})"), "");
  // CURVE keys: each one present and a 40-character Z85 key, named when it is not
  const std::string key = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7";  // the Z85 example key of RFC 32
  auto curve = [&](const std::string& body) { return err((R"({"id": "a", "curve": )" + body + "}").c_str()); };
  const std::string full = R"({"server_public": ")" + key + R"(", "server_secret": ")" + key +
                           R"(", "client_public": ")" + key + R"(", "client_secret": ")" + key + R"("})";
  EXPECT_EQ(curve(full), "");
  EXPECT_EQ(curve("null"), "");
  EXPECT_EQ(curve("false"), "");
  EXPECT_NE(curve(R"("yes")").find("'curve' must be an object"), std::string::npos);
  EXPECT_NE(curve(R"({"server_public": ")" + key + R"("})").find("'curve.server_secret' is missing"), std::string::npos);
  std::string bad = full;
  bad.replace(bad.find(key), key.size(), "short");
  EXPECT_NE(curve(bad).find("'curve.server_public' not a 40-character Z85 CURVE key"), std::string::npos);
  std::string listed = full;
  listed.insert(listed.size() - 1, R"(, "allowed_clients": ["nope"])");
  EXPECT_NE(curve(listed).find("'curve.allowed_clients[0]'"), std::string::npos);
  auto parsed = gambol::NodeConfig::parse(Value::parse(R"({"id": "a", "curve": )" + full + "}"), "f.json");
  ASSERT_TRUE(parsed.curve.has_value());
  EXPECT_EQ(parsed.curve->admitted().size(), 1u);  // this host's own client key is always admitted
}

}  // namespace
