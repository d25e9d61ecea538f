// gambol::ReactiveController: the base of C++ controllers on the `reactive` layer.
//
// A controller claims joints (usually in on_configure, from its params) and computes targets from
// each State:
//
//   class Stiff : public gambol::ReactiveController {
//    public:
//     Stiff() : ReactiveController("hold the knees straight") {
//       param("gain", gain_, "pose gain (ks_pose)");
//     }
//     void on_configure() override { claim_joints({"right_knee", "left_knee"}); }
//     gambol::msg::PoseTarget update(const gambol::msg::State& s) override {
//       gambol::msg::PoseTarget t;
//       t.joints = claimed_joints();
//       t.q = {0.0, 0.0};
//       t.pose_gain = gain_;
//       return t;                      // empty t.joints: publish nothing this tick
//     }
//    private:
//     double gain_ = 1.0;
//   };
//   GAMBOL_NODE_MAIN(Stiff)
//
// What the base does for you:
//   * subscribes `state` (kind State) and, optionally, `commands` (ControllerCommand);
//   * calls update() for every State delivered while active (latest-value: after a stall, only the
//     newest state), sets layer = "reactive", checks the joints are claimed and the array lengths
//     agree, and publishes on `targets` stamped with the state's sim time;
//   * ControllerCommand{target: ID or "*", op: activate | deactivate | toggle} switches it (other ops
//     go to on_command()); on deactivation (and shutdown) it publishes a `release` target for the
//     joints it drove, so the layer below takes over at once instead of after `expiry`;
//   * in lockstep the runtime acks each tick after update() has published;
//   * joint_index() / body_index() map names to indices in the State's arrays (cached per name list).
// If you override on_activate / on_deactivate, call ReactiveController's version too.
#pragma once

#include "gambol/node.hpp"

#include <set>
#include <string>
#include <unordered_map>
#include <vector>

namespace gambol {

class ReactiveController : public Node {
 public:
  explicit ReactiveController(std::string doc) : Node(std::move(doc)) {
    param("active", start_active_, "start active (false: wait for a ControllerCommand activate)");
    subscribe<msg::State>("state", [this](const msg::State& s) { handle_state(s); });
    subscribe<msg::ControllerCommand>("commands", [this](const msg::ControllerCommand& c) { handle_command(c); },
                                      /*required=*/false);
    advertise("targets", Policy::Latest);
  }

 protected:
  /// The controller: targets for this state. Leave `layer` empty (it becomes "reactive"); return no
  /// joints to publish nothing this tick. Throwing counts a callback error and skips the tick.
  virtual msg::PoseTarget update(const msg::State& state) = 0;

  /// ControllerCommand ops other than activate / deactivate / toggle addressed to this node.
  virtual void on_command(const msg::ControllerCommand& cmd) { (void)cmd; }

  /// The joints this controller may drive (targets for any other joint are refused).
  void claim_joints(std::vector<std::string> joints) {
    claimed_ = std::move(joints);
    claimed_set_ = std::set<std::string>(claimed_.begin(), claimed_.end());
    if (claimed_set_.size() != claimed_.size()) throw ConfigError("claim_joints: a joint is listed twice");
    index_names_.clear();  // re-check against the next state
  }
  const std::vector<std::string>& claimed_joints() const { return claimed_; }

  /// Index of a joint in the current State's joint_names (and q, dq, target), -1 if it has none.
  int joint_index(const std::string& name) const {
    auto it = index_.find(name);
    return it == index_.end() ? -1 : it->second;
  }

  /// Index of a body in the current State's body_names (body_pos[3*i..], body_quat[4*i..]), -1 if absent.
  int body_index(const std::string& name) const {
    auto it = body_index_.find(name);
    return it == body_index_.end() ? -1 : it->second;
  }

  /// Number of update() calls so far, and the seconds they took (for reports).
  std::int64_t updates() const { return updates_; }

  /// Seconds of blend when the layer gives its joints back (release).
  double release_blend_s = 0.1;

  void on_activate() override {
    log_info("active; claims " + std::to_string(claimed_.size()) + " joint(s)" + joint_list());
  }

  void on_deactivate() override { release(); }

  bool start_active() const override { return start_active_; }

  void add_to_report(Value& r) final {
    r["claimed_joints"] = claimed_;
    r["updates"] = updates_;
    r["update_us_mean"] = updates_ ? 1e6 * update_s_total_ / static_cast<double>(updates_) : 0.0;
    r["update_us_max"] = 1e6 * update_s_max_;
  }

 private:
  std::string joint_list() const {
    std::string s;
    for (const auto& j : claimed_) s += (s.empty() ? ": " : ", ") + j;
    return s;
  }

  void reindex(const msg::State& s) {
    if (s.joint_names == index_names_) return;
    index_names_ = s.joint_names;
    index_.clear();
    for (std::size_t i = 0; i < s.joint_names.size(); ++i) index_[s.joint_names[i]] = static_cast<int>(i);
    for (const auto& j : claimed_)
      if (!index_.count(j)) log_warning("claimed joint '" + j + "' is not among the state's joint_names");
  }

  void reindex_bodies(const msg::State& s) {
    if (s.body_names == body_names_) return;
    body_names_ = s.body_names;
    body_index_.clear();
    for (std::size_t i = 0; i < s.body_names.size(); ++i) body_index_[s.body_names[i]] = static_cast<int>(i);
  }

  void handle_state(const msg::State& s) {
    reindex(s);
    reindex_bodies(s);
    if (!active()) return;
    const double t0 = now();
    msg::PoseTarget t = update(s);
    const double dt = now() - t0;
    ++updates_;
    update_s_total_ += dt;
    update_s_max_ = std::max(update_s_max_, dt);
    if (t.joints.empty()) return;
    for (const auto& j : t.joints)
      if (!claimed_set_.count(j))
        throw std::runtime_error("update() returned a target for joint '" + j + "', which this controller does not claim");
    const std::size_t n = t.joints.size();
    auto check = [&](const std::vector<double>& v, const char* name, bool may_be_empty) {
      if (v.size() != n && !(may_be_empty && v.empty()))
        throw std::runtime_error(std::string("update(): PoseTarget.") + name + " has " + std::to_string(v.size()) +
                                 " values for " + std::to_string(n) + " joints");
    };
    check(t.q, "q", false);
    check(t.ks, "ks", true);
    check(t.kd, "kd", true);
    check(t.tau, "tau", true);
    t.layer = std::string(msg::kLayerReactive);  // the layer names are the schema's (messages/schema.yaml)
    last_joints_ = t.joints;
    last_q_ = t.q;
    publish("targets", std::move(t), s.time);
  }

  void handle_command(const msg::ControllerCommand& c) {
    if (c.target != id() && c.target != "*") return;
    if (c.op == "activate") set_active(true);
    else if (c.op == "deactivate") set_active(false);
    else if (c.op == "toggle") set_active(!active());
    else on_command(c);
  }

  void release() {
    if (last_joints_.empty()) return;
    msg::PoseTarget t;
    t.layer = std::string(msg::kLayerReactive);  // the layer names are the schema's (messages/schema.yaml)
    t.joints = last_joints_;
    t.q = last_q_;
    t.release = true;
    t.blend = release_blend_s;
    publish("targets", std::move(t));
    last_joints_.clear();
    last_q_.clear();
  }

  bool start_active_ = true;
  std::vector<std::string> claimed_;
  std::set<std::string> claimed_set_;
  std::vector<std::string> index_names_;
  std::unordered_map<std::string, int> index_;
  std::vector<std::string> body_names_;
  std::unordered_map<std::string, int> body_index_;
  std::vector<std::string> last_joints_;
  std::vector<double> last_q_;
  std::int64_t updates_ = 0;
  double update_s_total_ = 0.0, update_s_max_ = 0.0;

};

}  // namespace gambol
