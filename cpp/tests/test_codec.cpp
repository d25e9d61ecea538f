// The shared codec test vectors (messages/vectors/), and codec properties the vectors do not cover.
#include "gambol/codec.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#ifndef GAMBOL_VECTORS_DIR
#error "GAMBOL_VECTORS_DIR must name messages/vectors"
#endif

namespace fs = std::filesystem;
using gambol::Value;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::vector<std::string> vector_names() {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(GAMBOL_VECTORS_DIR))
    if (e.path().extension() == ".json") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Order-insensitive comparison of json values (numbers compare by value, 1 == 1.0).
nlohmann::json plain(const Value& v) { return nlohmann::json::parse(v.dump()); }

class Vector : public ::testing::TestWithParam<std::string> {};

TEST_P(Vector, MatchesThePythonCodec) {
  const fs::path dir(GAMBOL_VECTORS_DIR);
  const std::string name = GetParam();
  const std::string bytes = slurp(dir / (name + ".msgpack"));
  const Value meta = Value::parse(slurp(dir / (name + ".json")));
  const std::string topic = meta.at("topic").get<std::string>();
  if (meta.at("valid").get<bool>()) {
    gambol::msg::AnyMessage m;
    ASSERT_NO_THROW(m = gambol::decode(topic, bytes)) << name;
    EXPECT_EQ(plain(gambol::to_json(m)), plain(meta.at("decoded"))) << name;
    const std::string again = gambol::encode(m);
    if (meta.value("canonical", false)) {
      EXPECT_EQ(again, bytes) << name << ": re-encoding changed the bytes";
    } else {
      // A non-canonical payload still decodes to the same values after re-encoding.
      EXPECT_EQ(plain(gambol::to_json(gambol::decode(topic, again))), plain(meta.at("decoded"))) << name;
    }
  } else {
    const std::string field = meta.at("error_field").get<std::string>();
    try {
      gambol::decode(topic, bytes);
      FAIL() << name << " decoded but must not";
    } catch (const gambol::DecodeError& e) {
      EXPECT_EQ(e.field(), field) << name << ": " << e.what();
      EXPECT_EQ(e.topic(), topic);
      EXPECT_NE(std::string(e.what()).find("topic '" + topic + "'"), std::string::npos) << e.what();
      if (!field.empty()) {
        EXPECT_NE(std::string(e.what()).find("'" + field + "'"), std::string::npos) << e.what();
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shared, Vector, ::testing::ValuesIn(vector_names()),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

TEST(Vectors, AllPresent) {
  // A guard against an empty or missing directory passing vacuously.
  EXPECT_GE(vector_names().size(), 20u);
}

TEST(Codec, TypedStructRoundTrip) {
  gambol::msg::PoseTarget t;
  t.seq = 3;
  t.stamp = 1.25;
  t.source = "hold";
  t.layer = "reactive";
  t.joints = {"a", "b"};
  t.q = {0.5, -1.0};
  t.release = true;
  const std::string bytes = gambol::encode(t);
  auto back = gambol::decode_as<gambol::msg::PoseTarget>("targets", bytes);
  EXPECT_EQ(back.seq, 3);
  EXPECT_EQ(back.source, "hold");
  EXPECT_EQ(back.joints, t.joints);
  EXPECT_EQ(back.q, t.q);
  EXPECT_TRUE(back.release);
  EXPECT_DOUBLE_EQ(back.expiry, 0.5);  // the schema default
  EXPECT_DOUBLE_EQ(back.pose_gain, 1.0);
}

TEST(Codec, DecodeAsRefusesAnotherKind) {
  gambol::msg::Ping p;
  p.n = 1;
  try {
    gambol::decode_as<gambol::msg::State>("state", gambol::encode(p));
    FAIL();
  } catch (const gambol::DecodeError& e) {
    EXPECT_EQ(e.field(), "kind");
  }
}

TEST(Codec, IntOutOfRangeNamesTheField) {
  // {"kind": "Ping", "seq": 1, "stamp": 0.0, "source": "x", "n": 2**64-1}
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk(buf);
  pk.pack_map(5);
  pk.pack(std::string("kind")); pk.pack(std::string("Ping"));
  pk.pack(std::string("seq")); pk.pack(1);
  pk.pack(std::string("stamp")); pk.pack(0.0);
  pk.pack(std::string("source")); pk.pack(std::string("x"));
  pk.pack(std::string("n")); pk.pack_uint64(~0ull);
  try {
    gambol::decode("ping", buf.data(), buf.size());
    FAIL();
  } catch (const gambol::DecodeError& e) {
    EXPECT_EQ(e.field(), "n");
  }
}

TEST(Codec, GarbageSizesAreRefusedNotAllocated) {
  // array32 announcing 4 billion elements in a 5-byte payload.
  const std::string bad("\xdd\xff\xff\xff\xff", 5);
  try {
    gambol::decode("state", bad);
    FAIL();
  } catch (const gambol::DecodeError& e) {
    EXPECT_EQ(e.field(), "");
  }
}

TEST(Codec, InvalidUtf8IsNotMsgpack) {
  gambol::msg::Ping p;
  p.source = "x";
  std::string bytes = gambol::encode(p);
  auto at = bytes.find("x");
  bytes[at] = '\xff';
  try {
    gambol::decode("ping", bytes);
    FAIL();
  } catch (const gambol::DecodeError& e) {
    EXPECT_EQ(e.field(), "");
  }
}

TEST(Codec, EncoderRefusesInvalidUtf8) {
  gambol::msg::Event ev;
  ev.event = std::string("\xc3\x28", 2);
  EXPECT_THROW(gambol::encode(ev), gambol::EncodeError);
}

TEST(Codec, MapValuesKeepTheirOrderAndTypes) {
  gambol::msg::Event ev;
  ev.event = "x";
  ev.data = Value::object();
  ev.data["z"] = 1;
  ev.data["a"] = -2;
  ev.data["m"] = 0.5;
  ev.data["l"] = Value::array({true, nullptr, "s"});
  ev.data["b"] = Value::binary({1, 2, 3});
  auto back = gambol::decode_as<gambol::msg::Event>("events", gambol::encode(ev));
  std::vector<std::string> keys;
  for (const auto& [k, v] : back.data.items()) keys.push_back(k);
  EXPECT_EQ(keys, (std::vector<std::string>{"z", "a", "m", "l", "b"}));
  EXPECT_EQ(back.data["a"].get<int>(), -2);
  EXPECT_TRUE(back.data["m"].is_number_float());
  EXPECT_TRUE(back.data["b"].is_binary());
  EXPECT_EQ(gambol::encode(back), gambol::encode(ev));
}

}  // namespace

namespace {

TEST(Codec, StructDefaultsAreTheSchemaDefaults) {
  gambol::msg::State s;
  EXPECT_TRUE(s.modifiers.is_object() && s.modifiers.empty());  // not [{}]: a brace-init pitfall
  EXPECT_TRUE(s.barrier.is_object() && s.barrier.empty());
  EXPECT_TRUE(s.contacts.empty() && s.owner.empty() && s.target.empty());
  gambol::msg::PoseTarget t;
  EXPECT_DOUBLE_EQ(t.expiry, 0.5);
  EXPECT_DOUBLE_EQ(t.pose_gain, 1.0);
  EXPECT_FALSE(t.release);
  gambol::msg::Action a;
  EXPECT_DOUBLE_EQ(a.value, 1.0);
  EXPECT_EQ(a.device_id, -1);
  EXPECT_TRUE(a.args.is_object());
}

}  // namespace

namespace {
gambol::msg::State one_body_state() {
  gambol::msg::State s;
  s.seq = 1;
  s.stamp = 0.5;
  s.source = "sim";
  s.time = 0.5;
  s.joint_names = {"a", "b"};
  s.q = {0.1, 0.2};
  s.dq = {0.0, 0.0};
  s.body_names = {"Pelvis"};
  s.body_pos = {0.0, 0.0, 1.0};
  s.body_quat = {1.0, 0.0, 0.0, 0.0};
  s.com = {0.0, 0.0, 0.9};
  s.com_vel = {0.0, 0.0, 0.0};
  return s;
}

std::string refused_field(const gambol::msg::State& s) {
  try {
    gambol::decode_as<gambol::msg::State>("state", gambol::encode(s));
  } catch (const gambol::DecodeError& e) {
    return e.field();
  }
  return "";
}
}  // namespace

TEST(Codec, StateValuesMustBeFiniteAndFitTheirNames) {
  // the schema's `finite` and `size` (messages/schema.yaml); the shared vectors hold more of them
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(refused_field(one_body_state()), "");
  auto s = one_body_state();
  s.stamp = nan;
  EXPECT_EQ(refused_field(s), "stamp");
  s = one_body_state();
  s.stamp = -inf;
  EXPECT_EQ(refused_field(s), "stamp");
  s = one_body_state();
  s.com = {nan, inf, -inf};
  EXPECT_EQ(refused_field(s), "com");
  s = one_body_state();
  s.body_pos = {1.0};  // one value for one body: a State that once made a controller's reshape throw
  EXPECT_EQ(refused_field(s), "body_pos");
  s = one_body_state();
  s.joint_names.push_back("c");
  EXPECT_EQ(refused_field(s), "q");
  s = one_body_state();
  s.support = {0.1, 0.1, 0.2};
  EXPECT_EQ(refused_field(s), "support");
  s = one_body_state();
  s.root_vel = std::vector<double>(6, 0.0);
  s.target = {0.0, 0.0};
  s.owner = {0, -1};
  s.standing_height = std::numeric_limits<double>::max();
  EXPECT_EQ(refused_field(s), "");
  s.standing_height = nan;
  EXPECT_EQ(refused_field(s), "standing_height");
}
