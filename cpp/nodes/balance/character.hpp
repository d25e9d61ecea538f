// Constants of the character the controllers may use: per-joint gains from its character.yaml, resolved
// the way gambol/sim/character.py resolves a `character` param (gambol/reactive/character.py reads the
// same file), never from MuJoCo.
#pragma once

#include "gambol/params.hpp"

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <map>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

namespace balance {

namespace fs = std::filesystem;

/// gambol/assets/characters of this checkout: next to these sources, else relative to the executable
/// (cpp/build/bin/ -> the checkout root).
inline fs::path characters_dir() {
  std::vector<fs::path> candidates;
  fs::path here = fs::path(__FILE__).parent_path();                  // cpp/nodes/balance
  candidates.push_back(here / ".." / ".." / ".." / "gambol" / "assets" / "characters");
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back(exe.parent_path() / ".." / ".." / ".." / "gambol" / "assets" / "characters");
  for (const auto& c : candidates)
    if (fs::is_directory(c, ec)) return fs::weakly_canonical(c, ec);
  return candidates.front();
}

inline std::string yaml_where(const fs::path& file, const YAML::Node& node) {
  const auto mark = node.Mark();
  return file.string() + (mark.line >= 0 ? ":" + std::to_string(mark.line + 1) : "");
}

/// The character.yaml a `character` param names (empty path: an MJCF file with no character.yaml).
inline fs::path character_yaml(const std::string& character) {
  const fs::path path(character);
  const std::string ext = path.extension().string();
  if (ext == ".yaml" || ext == ".yml") {
    if (!fs::is_regular_file(path)) throw gambol::ConfigError("character file not found: " + character);
    return path;
  }
  if (ext == ".xml") {
    if (!fs::is_regular_file(path)) throw gambol::ConfigError("character file not found: " + character);
    const fs::path sibling = path.parent_path() / "character.yaml";
    if (fs::is_regular_file(sibling)) {
      try {
        YAML::Node cfg = YAML::LoadFile(sibling.string());
        if (cfg.IsMap() && cfg["mjcf"] && cfg["mjcf"].IsScalar()) {
          std::error_code ec;
          if (fs::weakly_canonical(sibling.parent_path() / cfg["mjcf"].as<std::string>(), ec) ==
              fs::weakly_canonical(path, ec))
            return sibling;
        }
      } catch (const YAML::Exception&) {
      }
    }
    return {};
  }
  const fs::path folder = fs::is_directory(path) ? path : characters_dir() / character;
  const fs::path yaml = folder / "character.yaml";
  if (!fs::is_regular_file(yaml)) {
    std::vector<std::string> known;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(characters_dir(), ec))
      if (fs::is_regular_file(e.path() / "character.yaml")) known.push_back(e.path().filename().string());
    std::sort(known.begin(), known.end());
    std::string list;
    for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
    throw gambol::ConfigError("unknown character '" + character + "'; shipped characters: " + list);
  }
  return yaml;
}

/// {joint: (ks_joint N m/rad, kd N m s/rad)} from character.yaml `joints:` with its `defaults:`.
inline std::map<std::string, std::pair<double, double>> joint_gains(const std::string& character) {
  std::map<std::string, std::pair<double, double>> out;
  const fs::path file = character_yaml(character);
  if (file.empty()) return out;
  YAML::Node cfg;
  try {
    cfg = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    throw gambol::ConfigError(file.string() + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!cfg.IsMap()) throw gambol::ConfigError(file.string() + ":1: character.yaml must be a mapping");
  auto number = [&](const YAML::Node& n, const std::string& what) {
    try {
      return n.as<double>();
    } catch (const YAML::Exception&) {
      throw gambol::ConfigError(yaml_where(file, n) + ": " + what + " must be a number");
    }
  };
  double ks0 = 300.0, kd0 = 30.0;
  if (const YAML::Node d = cfg["defaults"]; d && d.IsMap()) {
    if (d["ks"]) ks0 = number(d["ks"], "defaults.ks");
    if (d["kd"]) kd0 = number(d["kd"], "defaults.kd");
  }
  const YAML::Node joints = cfg["joints"];
  if (!joints || joints.IsNull()) return out;
  if (!joints.IsMap()) throw gambol::ConfigError(yaml_where(file, joints) + ": `joints:` must map joint names to settings");
  for (const auto& kv : joints) {
    const std::string name = kv.first.as<std::string>();
    const YAML::Node spec = kv.second;
    double ks = ks0, kd = kd0;
    if (spec && spec.IsMap()) {
      if (spec["ks"]) ks = number(spec["ks"], "joint " + name + ": ks");
      if (spec["kd"]) kd = number(spec["kd"], "joint " + name + ": kd");
    }
    out[name] = {ks, kd};
  }
  return out;
}

/// character.yaml `roles:` (gambol/sim/roles.py): body roles and signed joint roles, read the same way.
struct Roles {
  fs::path file;
  std::string character;
  std::map<std::string, std::string> bodies;
  std::map<std::string, std::map<std::string, std::pair<std::string, double>>> chains;

  gambol::ConfigError missing(const std::string& what, const std::string& who) const {
    return gambol::ConfigError(file.string() + ": character '" + character + "' maps no role '" + what +
                               "'" + (who.empty() ? "" : " (needed by " + who + ")") +
                               "; add it under `roles:` (see docs/character.md)");
  }
  const std::string& body(const std::string& role, const std::string& who) const {
    auto it = bodies.find(role);
    if (it == bodies.end()) throw missing("bodies." + role, who);
    return it->second;
  }
  const std::pair<std::string, double>& joint(const std::string& chain, const std::string& role,
                                               const std::string& who) const {
    auto c = chains.find(chain);
    if (c != chains.end()) {
      auto j = c->second.find(role);
      if (j != c->second.end()) return j->second;
    }
    throw missing("chains." + chain + "." + role, who);
  }
};

/// The roles of a character (empty for an MJCF file without character.yaml, or a file without `roles:`).
inline Roles character_roles(const std::string& character) {
  Roles out;
  const fs::path file = character_yaml(character);
  out.file = file.empty() ? fs::path(character) : file;
  out.character = file.empty() ? fs::path(character).stem().string() : file.parent_path().filename().string();
  if (file.empty()) return out;
  YAML::Node cfg;
  try {
    cfg = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    throw gambol::ConfigError(file.string() + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (cfg.IsMap() && cfg["name"] && cfg["name"].IsScalar()) out.character = cfg["name"].as<std::string>();
  const YAML::Node roles = cfg.IsMap() ? cfg["roles"] : YAML::Node();
  if (!roles || !roles.IsMap()) return out;
  if (const YAML::Node b = roles["bodies"]; b && b.IsMap())
    for (const auto& kv : b) out.bodies[kv.first.as<std::string>()] = kv.second.as<std::string>();
  if (const YAML::Node c = roles["chains"]; c && c.IsMap())
    for (const auto& chain : c) {
      if (!chain.second.IsMap()) continue;
      auto& table = out.chains[chain.first.as<std::string>()];
      for (const auto& kv : chain.second) {
        std::string joint = kv.second.as<std::string>();
        double sign = 1.0;
        if (!joint.empty() && (joint[0] == '-' || joint[0] == '+')) {
          sign = joint[0] == '-' ? -1.0 : 1.0;
          joint = joint.substr(1);
        }
        table[kv.first.as<std::string>()] = {joint, sign};
      }
    }
  return out;
}

}  // namespace balance
