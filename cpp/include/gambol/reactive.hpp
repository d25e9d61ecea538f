// gambol::ReactiveController: the one C++ controller base, the contract of gambol/control.py and
// gambol/reactive/base.py (Controller + ControllerRuntime + ReactiveController) on top of gambol::Node.
//
//   class Nod : public gambol::ReactiveController {
//    public:
//     Nod() : ReactiveController("nod the head", "nod", {"neck_y"}) { params_.declare(*this); }
//    protected:
//     std::optional<gambol::Targets> update(const gambol::StateView& v) override { ... }
//   };
//   GAMBOL_NODE_MAIN(Nod)
//
// (the whole example: cpp/nodes/nod/, docs/controllers.md). What the base does, as the Python runtime does:
//   * the common params (active, activation, expiry, engage_blend, release_blend, claims);
//   * lifecycle driven here, not by the subclass: activation at the first State, by ControllerCommand
//     {op: activate | deactivate | toggle} and the Actions toggle_reactive / select_reactive (when
//     `activation` is interactive or both), or by auto_condition() (automatic or both);
//   * claims (names, globs) resolved once against the State's joint names (again only if they change); a
//     target for any other joint faults the controller;
//   * one `controller` event vocabulary: {controller, what: activated | deactivated | failed, reason}
//     (docs/protocol.md); an exception in update() is an `error` event, then `failed`; the joints are
//     released and the controller stays off until an explicit activate;
//   * the engage ramp from State.target, `expiry` on every target, releases of joints it stops driving;
//   * hooks: configure(), auto_condition(view), on_controller_activate(t, reason), update(view),
//     on_controller_deactivate(t, reason). Its params may be generated from the controller's schema file
//     (cpp/tools/gen_params.py, the same YAML the Python controller reads).
#pragma once

#include "gambol/state_view.hpp"

#include "gambol/node.hpp"

#include <fnmatch.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <algorithm>
#include <optional>
#include <string>
#include <typeinfo>
#include <utility>
#include <vector>

namespace gambol {

/// Joint -> value, in insertion order (a Python dict: the order of the targets' joints on the wire).
class OrderedValues {
 public:
  void set(const std::string& joint, double v) {
    for (auto& kv : items_)
      if (kv.first == joint) {
        kv.second = v;
        return;
      }
    items_.emplace_back(joint, v);
  }
  const double* find(const std::string& joint) const {
    for (const auto& kv : items_)
      if (kv.first == joint) return &kv.second;
    return nullptr;
  }
  bool empty() const { return items_.empty(); }
  const std::vector<std::pair<std::string, double>>& items() const { return items_; }

 private:
  std::vector<std::pair<std::string, double>> items_;
};

/// What a controller wants this tick (gambol.reactive.base.Targets).
struct Targets {
  OrderedValues q;
  OrderedValues ks, kd, tau;   // empty: not sent (the character's defaults)
  double pose_gain = 1.0;
  double blend = 0.0;
  std::string pose;
};

enum class Want { Nothing, Activate, Deactivate };

class ReactiveController : public Node {
 public:
  ReactiveController(std::string doc, std::string name, std::vector<std::string> default_claims,
                     Policy targets_policy = Policy::Queued)
      : Node(std::move(doc)), name_(std::move(name)), default_claims_(std::move(default_claims)) {
    param("active", active_param_, "start active (false: wait for a command or the automatic condition)");
    param("activation", activation_, "who switches it: automatic (sensor conditions), interactive "
                                     "(commands, actions) or both",
          one_of({"automatic", "interactive", "both"}));
    param("expiry", expiry_, "s after its stamp a target lapses unless renewed", between(0.02, 5.0));
    param("engage_blend", engage_blend_, "s to blend from the lower layer's targets when taking over",
          at_least(0.0));
    param("release_blend", release_blend_, "s to blend back to the lower layers when letting go",
          at_least(0.0));
    param("claims", claims_, "joints (names or globs) it may drive; default (empty): the controller's own list");
    subscribe<msg::State>("state", [this](const msg::State& s) { handle_state(s); });
    subscribe_any("events", [](const Received&) {}, /*required=*/false);
    subscribe_any("commands", [this](const Received& r) { handle_command(r, false); }, false);
    subscribe_any("actions", [this](const Received& r) { handle_command(r, true); }, false);
    advertise("targets", targets_policy);
    for (const char* t : {"physics", "attach", "commands"}) advertise(t, Policy::Queued);
  }

 protected:
  // -- hooks (the Python subclass hooks) ------------------------------------------------------------
  virtual void configure() {}
  virtual Want auto_condition(const StateView&) { return Want::Nothing; }
  /// `view_time`: the time of the State at hand, if there is one (the Python hooks get `self.view`).
  virtual void on_controller_activate(std::optional<double> view_time, const std::string& reason) {
    (void)view_time;
    (void)reason;
  }
  virtual void on_controller_deactivate(std::optional<double> view_time, const std::string& reason) {
    (void)view_time;
    (void)reason;
  }
  /// The control law: targets for this tick (nullopt: send nothing). Throwing faults the controller.
  virtual std::optional<Targets> update(const StateView& view) = 0;

  bool controller_active() const { return active_; }
  bool faulted() const { return faulted_; }
  const std::string& label() const { return id(); }
  const std::string& controller_name() const { return name_; }
  double expiry() const { return expiry_; }

  // -- Node ---------------------------------------------------------------------------------
  /// The claims used when the `claims` param is empty (set them in configure(), e.g. from a `joints` param).
  void set_default_claims(std::vector<std::string> claims) { default_claims_ = std::move(claims); }

  /// The claim patterns in use: the `claims` param, or the defaults when it is empty (from configure() on).
  std::vector<std::string> claim_patterns() const { return claims_.empty() ? default_claims_ : claims_; }

  /// The claimed joints of the current State, in its order (resolved once, when the joint names change).
  const std::vector<std::string>& claimed_joints() const { return claimed_list_; }

  void on_configure() final {
    active_ = active_param_;
    engage_ = active_;
    configure();
    claims_in_use_ = claims_.empty() ? default_claims_ : claims_;
  }

  void on_activate() override {
    std::string list;
    for (const auto& c : claims_in_use_) list += (list.empty() ? "" : ", ") + c;
    log_info(std::string("running (") + (active_ ? "active" : "inactive") + ", activation " + activation_ +
             "); claims " + list);
    // the bus is up: say the controller is configured, as the Python runtime does (ControllerNode.activate)
    Value entry = Value::object();
    entry["controller"] = label();
    entry["what"] = "configured";
    entry["reason"] = "configure";
    event("controller", entry);
  }

  // Node shutdown (or the runtime stopping us): hand the joints back at once instead of after `expiry`.
  void on_deactivate() override { release(release_blend_); }

  void on_shutdown() override { fill_report(); }

 private:
  bool automatic() const { return activation_ == "automatic" || activation_ == "both"; }
  bool interactive() const { return activation_ == "interactive" || activation_ == "both"; }

  static bool is_glob(const std::string& p) { return p.find_first_of("*?[") != std::string::npos; }

  // gambol.control.resolve_claims: names and globs matched against the State's joint names. Run when the names
  // change (once per run), not per target. Against a State with joint names, a name that is none of them, or
  // claims that together match no joint, is the controller's error (the text; empty: fine), as in Python.
  std::string claims_error(const msg::State& s) const {
    if (s.joint_names.empty() || claims_in_use_.empty()) return "";
    std::string joints;
    for (std::size_t i = 0; i < s.joint_names.size() && i < 30; ++i) joints += (i ? ", " : "") + s.joint_names[i];
    if (s.joint_names.size() > 30) joints += ", ... (" + std::to_string(s.joint_names.size()) + " joints)";
    for (const auto& pat : claims_in_use_)
      if (!is_glob(pat) && std::find(s.joint_names.begin(), s.joint_names.end(), pat) == s.joint_names.end())
        return label() + ": claims joint '" + pat + "', which the sim's character does not have (joints: " + joints +
               "); set the controller's `claims` param or run it on a character with that joint";
    if (claimed_list_.empty()) {
      std::string list;
      for (const auto& c : claims_in_use_) list += (list.empty() ? "" : ", ") + c;
      return label() + ": its claims [" + list + "] match no joint of the sim's character (joints: " + joints +
             "); set the controller's `claims` param";
    }
    return "";
  }

  void resolve_claims(const msg::State& s) {
    claimed_.clear();
    claimed_list_.clear();
    for (const auto& pat : claims_in_use_)
      if (!is_glob(pat)) claimed_.insert(pat);
    for (const auto& j : s.joint_names)
      for (const auto& pat : claims_in_use_)
        if (is_glob(pat) && ::fnmatch(pat.c_str(), j.c_str(), FNM_NOESCAPE) == 0) {
          claimed_.insert(j);
          break;
        }
    for (const auto& j : s.joint_names)
      if (claimed_.count(j)) claimed_list_.push_back(j);
    for (const auto& pat : claims_in_use_)
      if (!is_glob(pat) && std::find(s.joint_names.begin(), s.joint_names.end(), pat) == s.joint_names.end()) {
        claimed_list_.push_back(pat);
        log_warning("claimed joint '" + pat + "' is not among the state's joint_names");
      }
    claim_names_ = s.joint_names;
  }

  bool claims_joint(const std::string& joint) const { return claimed_.count(joint) > 0; }

  void set_controller_active(bool on, const std::string& reason, std::optional<double> t) {
    if (on == active_) return;
    const double when = t ? *t : have_view_ ? view_time_ : 0.0;
    active_ = on;
    Value entry = Value::object();
    entry["controller"] = label();
    entry["what"] = on ? "activated" : "deactivated";
    entry["reason"] = reason;
    Value sw = Value::object();
    sw["t"] = when;
    for (const auto& [k, v] : entry.items()) sw[k] = v;
    switches_.push_back(sw);
    event("controller", entry);
    const std::optional<double> vt = have_view_ ? std::optional<double>(view_time_) : std::nullopt;
    if (on) {
      engage_ = true;
      on_controller_activate(vt, reason);
    } else {
      release(release_blend_);
      on_controller_deactivate(vt, reason);
    }
  }

  // ControllerRuntime.fail: `failed` (not `deactivated`), the joints released, off until an explicit activate.
  void fail(const std::string& reason, double t) {
    active_ = false;
    Value entry = Value::object();
    entry["controller"] = label();
    entry["what"] = "failed";
    entry["reason"] = reason;
    Value sw = Value::object();
    sw["t"] = t;
    for (const auto& [k, v] : entry.items()) sw[k] = v;
    switches_.push_back(sw);
    event("controller", entry);
    release(release_blend_);
    on_controller_deactivate(have_view_ ? std::optional<double>(view_time_) : std::nullopt, "error");
  }

  void release(double blend) {
    if (driven_.empty()) return;
    publish_release(driven_, blend);
    driven_.clear();
  }

  void publish_release(const std::vector<std::string>& joints, double blend) {
    msg::PoseTarget t;   // Outbox.release: zeros, default expiry and pose, release: true
    t.layer = std::string(msg::kLayerReactive);  // the layer names are the schema's (messages/schema.yaml)
    t.joints = joints;
    t.q.assign(joints.size(), 0.0);
    t.blend = blend;
    t.release = true;
    publish("targets", std::move(t));
  }

  void command(const std::string& op, const std::string& reason, std::optional<double> t) {
    if (op == "activate") {
      faulted_ = false;
      set_controller_active(true, reason, t);
    } else if (op == "deactivate") {
      set_controller_active(false, reason, t);
    } else if (op == "toggle") {
      if (!active_) faulted_ = false;
      set_controller_active(!active_, reason, t);
    }
  }

  // ControllerNode.on_message + ReactiveController.on_command. A switch is timed at this node's latest State
  // (std::nullopt: set_controller_active's view_time_), not the sender's stamp: a realtime input node keeps
  // only the first State, so its stamp stays at that time (in lockstep the two are the same); as
  // gambol/control.py ControllerRuntime.on_command and gambol/reactive/base.py on_command.
  void handle_command(const Received& r, bool from_actions) {
    if (const auto* c = std::get_if<msg::ControllerCommand>(&r.msg)) {
      if (!from_actions && c->target != id() && c->target != "*") return;
      if (c->op != "activate" && c->op != "deactivate" && c->op != "toggle") {
        refuse_command(*c);
        return;
      }
      if (!interactive()) return;
      if (!c->name.empty() && c->name != label() && c->name != name_) return;
      command(c->op, "command from " + c->source, std::nullopt);
    } else if (const auto* a = std::get_if<msg::Action>(&r.msg)) {
      if (!from_actions) return;   // an Action on `commands` has no target: not addressed to us
      if (!interactive()) return;
      if (a->name == "toggle_reactive" && a->value > 0.5) {
        command("toggle", "action toggle_reactive", std::nullopt);
      } else if (a->name == "select_reactive") {
        std::string chosen;
        if (a->args.is_object() && a->args.contains("controller") && a->args["controller"].is_string())
          chosen = a->args["controller"].get<std::string>();
        command(chosen == label() || chosen == name_ ? "activate" : "deactivate",
                "action select_reactive " + chosen, std::nullopt);
      }
    }
  }

  // gambol/reactive/base.py refuse_command: a ControllerCommand addressed to this node by its id that it cannot
  // act on (an unknown op, a select) is a `warning` event saying so, not silence; one sent to `*` may be meant
  // for another node. Counted (report `refused_commands`); the first kMaxRefusalEvents are events and log lines.
  static constexpr std::int64_t kMaxRefusalEvents = 20;
  void refuse_command(const msg::ControllerCommand& c) {
    if (c.target != label()) return;
    const std::vector<std::string> ops{"activate", "deactivate", "toggle", "select"};
    std::string why;
    if (std::find(ops.begin(), ops.end(), c.op) == ops.end()) {
      why = "unknown op '" + c.op + "'" + did_you_mean(c.op, ops) + " (ops: activate, deactivate, toggle, select)";
    } else {
      why = "op '" + c.op + "': no '" + c.name + "' here" + did_you_mean(c.name, {label()}) + " (names: " + label() +
            ")";
    }
    ++refused_commands_;
    if (refused_commands_ > kMaxRefusalEvents) return;
    const std::string message = label() + ": ControllerCommand from " + c.source + " ignored: " + why;
    log_warning(message + (refused_commands_ == kMaxRefusalEvents
                               ? " (the next refused commands are only counted: report 'refused_commands')"
                               : ""));
    Value d = Value::object();
    d["controller"] = label();
    d["message"] = message;
    event("warning", d);
  }

  // ReactiveController.step
  void handle_state(const msg::State& s) {
    if (!claims_resolved_ || s.joint_names != claim_names_) {
      resolve_claims(s);
      claims_resolved_ = true;
      const std::string bad = claims_error(s);
      if (!bad.empty() && !faulted_) {   // it would drive nothing, or not what it says: a fault, reported once
        faulted_ = true;
        Value d = Value::object();
        d["controller"] = label();
        d["message"] = "ValueError: " + bad;
        log_error(bad);
        event("error", d);
        fail("error", s.time);
      }
    }
    StateView view(s, index_);
    have_view_ = true;
    view_time_ = view.time;
    if (automatic() && !faulted_) {
      const Want want = auto_condition(view);
      if (want == Want::Activate) set_controller_active(true, "automatic", view.time);
      else if (want == Want::Deactivate) set_controller_active(false, "automatic", view.time);
    }
    if (!active_) return;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      std::optional<Targets> targets = update(view);
      if (targets) send(*targets, view);
    } catch (const std::exception& e) {   // a controller bug must not take the character with it
      faulted_ = true;
      Value d = Value::object();
      d["controller"] = label();
      d["message"] = std::string(kind_of(e)) + ": " + e.what();
      log_error("update failed: " + d["message"].get<std::string>());
      event("error", d);
      fail("error", view.time);   // the message is the `error` event's
    }
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ++updates_;
    update_s_total_ += dt;
    update_s_max_ = std::max(update_s_max_, dt);
  }

  static const char* kind_of(const std::exception& e) {
    if (dynamic_cast<const std::invalid_argument*>(&e) || dynamic_cast<const std::domain_error*>(&e))
      return "ValueError";
    if (dynamic_cast<const std::out_of_range*>(&e)) return "KeyError";
    return "RuntimeError";
  }

  // ReactiveController._send
  void send(const Targets& targets, const StateView& view) {
    std::vector<std::string> joints;
    std::vector<double> q;
    for (const auto& [j, v] : targets.q.items()) {
      joints.push_back(j);
      q.push_back(v);
    }
    if (joints.empty()) return;
    for (const auto& j : joints)
      if (!claims_joint(j)) {
        std::string list;
        for (const auto& c : claims_in_use_) list += (list.empty() ? "" : ", ") + c;
        throw std::runtime_error("target for joint '" + j + "', which " + label() + " does not claim (claims: " +
                                 list + ")");
      }
    for (std::size_t i = 0; i < q.size(); ++i)
      if (!std::isfinite(q[i])) throw std::invalid_argument("non-finite target for joint '" + joints[i] + "'");
    if (engage_) {
      engage_ = false;
      start_ramp(view, engage_blend_);
    }
    ramped(view, joints, q);
    const double blend = targets.blend > 1e-9 ? targets.blend : 0.0;
    msg::PoseTarget t;
    t.layer = std::string(msg::kLayerReactive);  // the layer names are the schema's (messages/schema.yaml)
    t.joints = joints;
    t.q = q;
    auto column = [&](const OrderedValues& d, double missing) {
      std::vector<double> out;
      if (d.empty()) return out;
      for (const auto& j : joints) {
        const double* v = d.find(j);
        out.push_back(v ? *v : missing);
      }
      return out;
    };
    const double nan = std::numeric_limits<double>::quiet_NaN();
    t.ks = column(targets.ks, nan);
    t.kd = column(targets.kd, nan);
    t.tau = column(targets.tau, 0.0);
    t.pose_gain = targets.pose_gain;
    t.blend = blend;
    t.expiry = expiry_;
    t.pose = targets.pose.empty() ? label() : targets.pose;
    t.release = false;
    publish("targets", std::move(t));
    if (joints != driven_) {
      std::vector<std::string> missing;
      for (const auto& j : driven_)
        if (std::find(joints.begin(), joints.end(), j) == joints.end()) missing.push_back(j);
      if (!missing.empty()) publish_release(missing, release_blend_);   // joints we stopped driving go back now
      driven_ = joints;
    }
  }

  // Blend the targets sent from now on in from what the joints are driven to now (State.target), over
  // `seconds`. Computed here rather than left to the layer's `blend`: targets that change every tick
  // (feedback) would restart the layer's blend each tick and not move until it ran out.
 protected:
  void start_ramp(const StateView& view, double seconds) {
    engage_ = false;   // an explicit ramp replaces the engage ramp
    ramp_t0_ = view.time;
    ramp_s_ = pymax(0.0, seconds);
    ramp_from_.clear();
    const auto& s = view.raw();
    if (ramp_s_ > 0.0 && s.target.size() == s.joint_names.size())
      for (std::size_t i = 0; i < s.joint_names.size(); ++i) ramp_from_[s.joint_names[i]] = s.target[i];
  }

 private:
  void ramped(const StateView& view, const std::vector<std::string>& joints, std::vector<double>& q) {
    if (ramp_from_.empty() || ramp_s_ <= 0.0) return;
    const double frac = (view.time - ramp_t0_) / ramp_s_;
    if (frac >= 1.0) {
      ramp_from_.clear();
      return;
    }
    const double f = pymax(0.0, frac);
    for (std::size_t i = 0; i < joints.size(); ++i) {
      auto it = ramp_from_.find(joints[i]);
      const double start = it == ramp_from_.end() ? q[i] : it->second;
      q[i] = start + (q[i] - start) * f;
    }
  }

  void fill_report() {
    auto& r = report();
    const double n = static_cast<double>(std::max<std::int64_t>(1, updates_));
    r["controller"] = label();
    r["active"] = active_;
    r["faulted"] = faulted_;
    r["updates"] = updates_;
    r["update_us_mean"] = std::round(100.0 * 1e6 * update_s_total_ / n) / 100.0;
    r["update_us_max"] = std::round(100.0 * 1e6 * update_s_max_) / 100.0;
    r["claims"] = claims_in_use_;
    r["claimed_joints"] = claimed_list_;
    Value sw = Value::array();
    for (std::size_t i = switches_.size() > 20 ? switches_.size() - 20 : 0; i < switches_.size(); ++i)
      sw.push_back(switches_[i]);
    r["switches"] = sw;
    r["refused_commands"] = refused_commands_;
    r["language"] = "c++";
  }

  std::string name_;
  std::vector<std::string> default_claims_;
  // common params
  bool active_param_ = true;
  std::string activation_ = "both";
  double expiry_ = 0.1;
  double engage_blend_ = 0.1;
  double release_blend_ = 0.2;
  std::vector<std::string> claims_;
  // contract state
  std::int64_t refused_commands_ = 0;   // ControllerCommands addressed to it that it could not act on
  std::vector<std::string> claims_in_use_;
  std::set<std::string> claimed_;
  std::vector<std::string> claimed_list_;
  std::vector<std::string> claim_names_;
  bool claims_resolved_ = false;
  bool active_ = true;
  bool faulted_ = false;
  bool engage_ = true;
  double ramp_t0_ = 0.0, ramp_s_ = 0.0;
  std::map<std::string, double> ramp_from_;
  std::vector<std::string> driven_;
  StateView::Index index_;
  bool have_view_ = false;
  double view_time_ = 0.0;
  std::int64_t updates_ = 0;
  double update_s_total_ = 0.0, update_s_max_ = 0.0;
  std::vector<Value> switches_;
};

}  // namespace gambol
