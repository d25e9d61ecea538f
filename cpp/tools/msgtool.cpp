// gambol_msgtool: the C++ codec on the command line.
//
//   gambol_msgtool reencode [--decoded]  stdin: one "TOPIC<TAB>HEX" per line; stdout: one JSON per line,
//                                      {"ok": true, "hex": re-encoded bytes, "kind"[, "decoded"]} or
//                                      {"ok": false, "field", "error"}. The pytest interop tests feed it
//                                      payloads made by gambol/codec.py and compare.
//   gambol_msgtool bench FILE [N]      time decode and encode of the payload in FILE (e.g. a vector),
//                                      print {"bytes", "decode_us", "encode_us"} (median of N runs).
//   gambol_msgtool topics              print the generated topic table and layer names as JSON
//                                      {"layers", "defaults", "topics": {name: {kind, policy, hwm, ...}}}
//                                      (tests compare it with gambol/codec.py's reading of the schema).
#include "gambol/codec.hpp"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

namespace {

std::string to_hex(const std::string& s) {
  static const char* d = "0123456789abcdef";
  std::string out;
  out.reserve(s.size() * 2);
  for (unsigned char c : s) {
    out.push_back(d[c >> 4]);
    out.push_back(d[c & 15]);
  }
  return out;
}

bool from_hex(const std::string& h, std::string& out) {
  if (h.size() % 2) return false;
  auto nib = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  out.clear();
  for (std::size_t i = 0; i < h.size(); i += 2) {
    int a = nib(h[i]), b = nib(h[i + 1]);
    if (a < 0 || b < 0) return false;
    out.push_back(static_cast<char>(a * 16 + b));
  }
  return true;
}

int reencode(bool with_decoded) {
  std::string line, payload;
  while (std::getline(std::cin, line)) {
    auto tab = line.find('\t');
    gambol::Value out = gambol::Value::object();
    if (tab == std::string::npos || !from_hex(line.substr(tab + 1), payload)) {
      out["ok"] = false;
      out["field"] = nullptr;
      out["error"] = "bad input line (expected TOPIC<TAB>HEX)";
    } else {
      const std::string topic = line.substr(0, tab);
      try {
        auto m = gambol::decode(topic, payload);
        out["ok"] = true;
        out["hex"] = to_hex(gambol::encode(m));
        out["kind"] = std::string(gambol::kind_of(m));
        if (with_decoded) out["decoded"] = gambol::to_json(m);
      } catch (const gambol::DecodeError& e) {
        out["ok"] = false;
        out["field"] = e.field();
        out["error"] = e.what();
      }
    }
    std::cout << out.dump() << "\n";
  }
  std::cout.flush();
  return 0;
}

int bench(const std::string& file, int n) {
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    std::cerr << "gambol_msgtool: cannot read " << file << "\n";
    return 2;
  }
  const std::string payload((std::istreambuf_iterator<char>(in)), {});
  using clock = std::chrono::steady_clock;
  std::vector<double> dec, enc;
  gambol::msg::AnyMessage m = gambol::decode("bench", payload);
  std::size_t sink = 0;
  for (int i = 0; i < n; ++i) {
    auto t0 = clock::now();
    m = gambol::decode("bench", payload);
    auto t1 = clock::now();
    sink += gambol::encode(m).size();
    auto t2 = clock::now();
    dec.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    enc.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  gambol::Value out = gambol::Value::object();
  out["kind"] = std::string(gambol::kind_of(m));
  out["bytes"] = payload.size();
  out["runs"] = n;
  out["decode_us"] = median(dec);
  out["encode_us"] = median(enc);
  out["checksum"] = sink;
  std::cout << out.dump() << std::endl;
  return 0;
}

}  // namespace

int topics() {
  auto row = [](const gambol::msg::TopicSpec& t) {
    gambol::Value r = gambol::Value::object();
    r["kind"] = std::string(t.kind);
    r["policy"] = t.latest ? "latest" : "queued";
    r["hwm"] = t.hwm;
    r["max_bytes"] = t.max_bytes;
    r["burst"] = t.burst;
    return r;
  };
  gambol::Value out = gambol::Value::object();
  out["layers"] = gambol::Value::array();
  for (auto l : gambol::msg::kLayerNames) out["layers"].push_back(std::string(l));
  out["defaults"] = row(gambol::msg::kTopicDefaults);
  out["topics"] = gambol::Value::object();
  for (const auto& t : gambol::msg::kTopics) out["topics"][std::string(t.name)] = row(t);
  std::cout << out.dump() << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "topics") return topics();
  if (mode == "reencode") return reencode(argc > 2 && std::string(argv[2]) == "--decoded");
  if (mode == "bench" && argc > 2) return bench(argv[2], argc > 3 ? std::max(1, std::atoi(argv[3])) : 2000);
  std::cerr << "usage: gambol_msgtool reencode [--decoded] < lines | gambol_msgtool bench FILE [N]\n";
  return 2;
}
