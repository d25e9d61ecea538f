// A read-only view of one decoded State: the C++ twin of gambol/reactive/stateview.py.
//
// It reads only State fields (messages/schema.yaml): body poses by name, the COM and its velocity, the
// support polygon, contacts and the standing height. Name -> index maps are rebuilt only when the
// State's name lists change (they do not, in a run).
#pragma once

#include "gambol/geometry.hpp"

#include "gambol/messages.hpp"

#include <set>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

namespace gambol {

struct Contact {
  std::string a, b;
  double force = 0.0;
};

class StateView {
 public:
  /// `names` keeps the index maps between ticks (the Python view's index_cache).
  struct Index {
    std::vector<std::string> body_key;
    std::unordered_map<std::string, int> body;
  };

  StateView(const msg::State& s, Index& index) : s_(s), index_(index) {
    if (s.body_names != index.body_key) {
      index.body_key = s.body_names;
      index.body.clear();
      for (std::size_t i = 0; i < s.body_names.size(); ++i) index.body[s.body_names[i]] = static_cast<int>(i);
    }
    if (s.body_pos.size() != 3 * s.body_names.size() || s.body_quat.size() != 4 * s.body_names.size())
      throw std::runtime_error("State: body_pos/body_quat do not match body_names (" +
                               std::to_string(s.body_names.size()) + " bodies)");
    if (s.com.size() != 3 || s.com_vel.size() != 3) throw std::runtime_error("State: com and com_vel need 3 values");
    if (s.support.size() % 2 != 0) throw std::runtime_error("State: support needs 2 values per vertex");
    time = s.time;
    com = {s.com[0], s.com[1], s.com[2]};
    com_vel = {s.com_vel[0], s.com_vel[1], s.com_vel[2]};
    for (std::size_t i = 0; i + 1 < s.support.size(); i += 2) support.push_back({s.support[i], s.support[i + 1]});
    standing_height = s.standing_height;
    contacts.reserve(s.contacts.size());
    for (const auto& c : s.contacts) {
      Contact k;
      if (c.is_object()) {
        if (c.contains("a") && c["a"].is_string()) k.a = c["a"].get<std::string>();
        if (c.contains("b") && c["b"].is_string()) k.b = c["b"].get<std::string>();
        if (c.contains("force") && c["force"].is_number()) k.force = c["force"].get<double>();
      }
      contacts.push_back(std::move(k));
    }
  }

  double time = 0.0;
  Vec3 com{}, com_vel{};
  Polygon support;
  std::vector<Contact> contacts;
  double standing_height = 0.0;

  /// The State itself (joint_names, q, target, ...).
  const msg::State& raw() const { return s_; }

  int body(const std::string& name) const {
    auto it = index_.body.find(name);
    if (it == index_.body.end()) throw std::runtime_error("State has no body '" + name + "'");
    return it->second;
  }
  bool has_body(const std::string& name) const { return index_.body.count(name) != 0; }

  /// World position of a body's frame origin.
  Vec3 pos(const std::string& name) const {
    const std::size_t i = 3 * static_cast<std::size_t>(body(name));
    return {s_.body_pos[i], s_.body_pos[i + 1], s_.body_pos[i + 2]};
  }

  /// World rotation of a body's frame (cached per view).
  const Mat3& rot(const std::string& name) const {
    auto it = mats_.find(name);
    if (it != mats_.end()) return it->second;
    const std::size_t i = 4 * static_cast<std::size_t>(body(name));
    const auto& q = s_.body_quat;
    return mats_.emplace(name, quat_to_mat(q[i], q[i + 1], q[i + 2], q[i + 3])).first->second;
  }

  double yaw(const std::string& name) const { return yaw_of(rot(name)); }

  /// True if `body` touches any body not in `ignore` (the ground, a prop).
  bool touching(const std::string& body, const std::set<std::string>& ignore) const {
    for (const auto& c : contacts) {
      if (c.a == body && !ignore.count(c.b)) return true;
      if (c.b == body && !ignore.count(c.a)) return true;
    }
    return false;
  }

  double contact_force(const std::string& body, const std::set<std::string>& ignore) const {
    double total = 0.0;
    for (const auto& c : contacts)
      if ((c.a == body && !ignore.count(c.b)) || (c.b == body && !ignore.count(c.a))) total += c.force;
    return total;
  }

  /// Character bodies that touch something outside the character.
  std::set<std::string> bodies_touching_ground(const std::set<std::string>& character) const {
    std::set<std::string> out;
    for (const auto& c : contacts) {
      const bool in_a = character.count(c.a) != 0, in_b = character.count(c.b) != 0;
      if (in_a && !in_b) out.insert(c.a);
      else if (in_b && !in_a) out.insert(c.b);
    }
    return out;
  }

 private:
  const msg::State& s_;
  Index& index_;
  mutable std::unordered_map<std::string, Mat3> mats_;
};

}  // namespace gambol
