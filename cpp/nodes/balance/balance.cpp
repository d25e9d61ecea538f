// gambol_balance: standing balance with ankle, hip and stepping strategies, on the `reactive` layer.
//
// A port of gambol/reactive/balance.py (BalanceController, node `balance`): the same params (names, types,
// defaults, ranges), claims, activation logic, outputs and arithmetic, tick for tick; docs/reactive.md
// gives the equations and tests/test_cpp_balance_parity.py holds the two to each other. Swapping the Python
// node for this one is one line of a launch file (launch/balance.yaml -> launch/balance_cpp.yaml).
//
// Per tick, from the State only: heading yaw; feet on the ground; support reference (mean sole centre of
// the loaded feet); COM error and velocity in the heading frame; capture point. STAND: pelvis shifted
// against the COM error (ankle strategy), pitched/rolled toward it (hip strategy), both legs by analytic IK
// with the soles flat; capture point outside the support: SWING the foot toward it; touchdown: STAND.
// Lost (tilt, height, capture point out of reach): no more targets, and with automatic activation it lets
// go of its joints (the cue of a fall controller).
#include "character.hpp"
#include "gambol/reactive.hpp"
#include "gambol/geometry.hpp"
#include "legs.hpp"
#include "balance_params.hpp"
#include "gambol/state_view.hpp"

#include <cmath>
#include <fnmatch.h>
#include <cstdio>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <vector>

namespace balance {

using namespace gambol;  // the reactive contract, the state view and the geometry (cpp/include/gambol/)

enum class Mode { Stand, Swing };

class Balance : public ReactiveController {
 public:
  Balance()
      : ReactiveController("Standing balance: COM over the support by ankle and hip strategies, capture-point "
                           "steps (C++ port of gambol.reactive.balance).",
                           "balance", {"*_hip_*", "*_knee", "*_ankle_*", "waist_*"}) {
    // the params (names, types, defaults, ranges, docs) come from gambol/reactive/balance.params.yaml,
    // the file the Python controller reads: generated into balance_params.hpp (cpp/tools/gen_params.py)
    p_.declare([this](auto&&... a) { this->param(std::forward<decltype(a)>(a)...); });
    // the shapes the schema's `list` and `dict` cannot say (Python: BalanceController._check_shapes, whose words
    // these are), in `--describe` too: a bad com_offset or posture is refused at params, naming it
    const char* sole = "sole_center needs 3 numbers and sole_half 2 (finite, sole_half > 0)";
    for (const auto& [name, n, what] : {std::tuple<const char*, std::size_t, const char*>{"sole_center", 3, sole},
                                        {"sole_half", 2, sole},
                                        {"com_offset", 2, "expected 2 finite numbers, x, y (m)"}}) {
      param_options(name).length = n;
      param_options(name).length_doc = what;
    }
    ParamOptions& posture = param_options("posture");
    posture.number_values = true;
    posture.value_min = -180.0;
    posture.value_max = 180.0;
  }

 protected:
  // -- setup --------------------------------------------------------------------------------------------
  void configure() override {
    // names through the character's roles, checked here (gambol/reactive/balance.py does the same)
    const std::string who = "controller '" + label() + "'";
    roles_ = character_roles(p_.character);
    roles_.body("pelvis", who);
    roles_.body("right_foot", who);
    roles_.body("left_foot", who);
    if (p_.pelvis.empty()) p_.pelvis = roles_.body("pelvis", who);
    if (p_.strategy == "ankle")
      throw gambol::ConfigError(label() + ": strategy ankle is not in the C++ port (use the Python balance node)");
    for (const char* side : {"right", "left"}) legs_names_.push_back(LegNames::from_roles(roles_, side, who));
    for (const auto& n : legs_names_)
      for (const auto* b : {&n.thigh, &n.shin, &n.foot}) leg_bodies_.insert(*b);
    if (p_.sole_center.size() != 3 || p_.sole_half.size() != 2 || !(p_.sole_half[0] > 0.0 && p_.sole_half[1] > 0.0))
      throw gambol::ConfigError(label() + ": sole_center needs 3 numbers and sole_half 2 (finite, sole_half > 0)");
    if (p_.com_offset.size() != 2) throw gambol::ConfigError(label() + ": com_offset needs 2 numbers");
    sole_center_ = {p_.sole_center[0], p_.sole_center[1], p_.sole_center[2]};
    sole_half_ = {p_.sole_half[0], p_.sole_half[1]};
    com_offset_ = {p_.com_offset[0], p_.com_offset[1]};
    const std::vector<std::string> claims = claim_patterns();
    for (const auto& [j, v] : p_.posture.items()) {
      if (!v.is_number()) throw gambol::ConfigError("param 'posture': '" + j + "' must be a number (deg)");
      // (Python: BalanceController.configure) a posture joint it does not claim: it could not drive it
      bool claimed = false;
      for (const auto& pat : claims) claimed = claimed || fnmatch(pat.c_str(), j.c_str(), 0) == 0;
      if (!claimed) {
        std::string all;
        for (const auto& pat : claims) all += (all.empty() ? "" : ", ") + pat;
        throw gambol::ConfigError(label() + ": param 'posture': joint '" + j + "' is not among its claims (" + all +
                                  "): it could not drive it");
      }
      posture_.set(j, radians(v.get<double>()));
    }
    gains_ = joint_gains(p_.character);
    reset();
  }

  void reset() {
    mode_ = Mode::Stand;
    steps_ = 0;
    swing_side_ = -1;
    swing_t0_ = 0.0;
    swing_from_ = {0.0, 0.0, 0.0};
    land_target_ = {0.0, 0.0, 0.0};
    stand_since_ = -INFINITY;
    still_since_ = INFINITY;
    anchor_.clear();
    lost_ = false;
    settle_from_next_ = false;
    closing_ = false;
    crossing_ = false;
    cross_side_ = 0.0;
    last_ = Last{};
  }

  void on_controller_activate(std::optional<double> view_time, const std::string&) override {
    reset();
    // the settle time runs from the first State it controls (as the Python port, whose view at hand may be the
    // last State it saw before it was switched off)
    settle_from_next_ = view_time.has_value();
  }

  // -- helpers ------------------------------------------------------------------------------------------
  static int other(int side) { return side == 0 ? 1 : 0; }   // 0 = right, 1 = left (the Python dict order)

  void model(const StateView& view) {
    if (legs_.empty())
      for (const auto& n : legs_names_) legs_.push_back(LegModel::from_state(view, n, p_.pelvis));
  }

  std::vector<int> feet_down(const StateView& view) const {
    std::vector<int> out;
    for (int s = 0; s < 2; ++s)
      if (view.touching(legs_names_[s].foot, leg_bodies_)) out.push_back(s);
    return out;
  }

  static bool contains(const std::vector<int>& v, int s) { return std::find(v.begin(), v.end(), s) != v.end(); }

  Vec3 sole_world(const StateView& view, int side) const {
    const auto& foot = legs_names_[side].foot;
    return view.pos(foot) + mul(view.rot(foot), sole_center_);
  }

  /// Support polygon from the sole rectangles of the given feet (when the State has none).
  Polygon sole_polygon(const StateView& view, const std::vector<int>& sides) const {
    std::vector<Vec2> pts;
    const double hx = sole_half_[0], hy = sole_half_[1];
    for (int s : sides) {
      const auto& foot = legs_names_[s].foot;
      const Mat3& R = view.rot(foot);
      const Vec3 p = view.pos(foot);
      for (double dx : {-hx, hx})
        for (double dy : {-hy, hy}) pts.push_back(xy(p + mul(R, sole_center_ + Vec3{dx, dy, 0.0})));
    }
    return pts.empty() ? Polygon{} : convex_hull(pts);
  }

  static std::string fmt(const char* f, double v) {
    char buf[96];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
  }

  std::string lost_reason(const StateView& view, double cp_out) const {
    const double tilt = degrees(tilt_of(view.rot(p_.pelvis)));
    const double h = view.standing_height != 0.0 ? view.standing_height : 1.0;
    if (tilt > p_.lost_tilt_deg) return fmt("pelvis tilt %.0f deg", tilt);
    const double z = view.pos(p_.pelvis)[2];
    if (z < p_.lost_height * h) return fmt("pelvis height %.2f m", z);
    if (mode_ == Mode::Stand && cp_out > p_.lost_cp_distance && (!p_.stepping || steps_ >= p_.max_steps))
      return fmt("capture point %.2f m outside the support", cp_out);
    return "";
  }

  // -- activation ---------------------------------------------------------------------------------------
  Want auto_condition(const StateView& view) override {
    if (controller_active()) return lost_ ? Want::Deactivate : Want::Nothing;
    const double h = view.standing_height != 0.0 ? view.standing_height : 1.0;
    const bool upright = tilt_of(view.rot(p_.pelvis)) < radians(15.0);
    const bool high = view.pos(p_.pelvis)[2] > p_.rearm_height * h;
    const bool slow = norm(view.com_vel) < 0.3;
    if (upright && high && slow && feet_down(view).size() == 2) {
      std::set<std::string> touching = view.bodies_touching_ground(nonfeet());
      for (const auto& n : legs_names_) touching.erase(n.foot);
      if (touching.empty()) return Want::Activate;
    }
    return Want::Nothing;
  }

  // every body of the character: those named in the legs plus the upper body chain (State lists props too)
  std::set<std::string> nonfeet() const {
    std::set<std::string> out = leg_bodies_;
    for (const auto& [role, body] : roles_.bodies) out.insert(body);
    out.insert(p_.pelvis);
    return out;
  }

  // -- the control law ----------------------------------------------------------------------------------
  std::optional<Targets> update(const StateView& view) override {
    model(view);
    if (settle_from_next_) {
      stand_since_ = view.time;
      settle_from_next_ = false;
    }
    const Mat3& Rp = view.rot(p_.pelvis);
    const Vec3 pelvis = view.pos(p_.pelvis);
    const double yaw = yaw_of(Rp);
    const Mat2 H2 = rot2(yaw);
    const Mat3 Hz = rot_z(yaw);
    const std::vector<int> down = feet_down(view);
    std::array<Vec3, 2> soles{sole_world(view, 0), sole_world(view, 1)};
    const double ground_z = pymin(soles[0][2], soles[1][2]);
    // the reference is the middle of the soles that are on (or within near_ground of) the ground
    std::vector<int> ref_sides;
    for (int s = 0; s < 2; ++s)
      if (contains(down, s) || soles[s][2] < ground_z + p_.near_ground) ref_sides.push_back(s);
    if (ref_sides.size() == 2 && p_.lunge_hold && far_apart(soles, H2)) {
      // a lunge after a long step: hold the COM over the foot that caught it until the closing step
      const double d0 = norm(xy(soles[0]) - xy(view.com)), d1 = norm(xy(soles[1]) - xy(view.com));
      ref_sides = {d1 < d0 ? 1 : 0};
    }
    Vec3 ref{NAN, NAN, NAN};   // np.mean of nothing (near_ground <= 0 and no foot down): the tick faults
    if (ref_sides.size() == 2) ref = {(soles[0][0] + soles[1][0]) / 2.0, (soles[0][1] + soles[1][1]) / 2.0,
                                      (soles[0][2] + soles[1][2]) / 2.0};   // np.mean: (a + b) / 2
    else if (ref_sides.size() == 1) ref = soles[ref_sides[0]];
    update_anchors(view, down, ground_z);
    const Vec2 e = mul_t(H2, xy(view.com) - xy(ref)) - com_offset_;
    const Vec2 v = mul_t(H2, xy(view.com_vel));
    const double height = pymax(0.2, view.com[2] - ground_z);
    const double omega = std::sqrt(kGravity / height);
    const Vec2 cp = xy(view.com) + xy(view.com_vel) / omega;
    const Polygon poly = view.support.size() >= 3 ? view.support : sole_polygon(view, ref_sides);
    const double cp_out = polygon_signed_distance(poly, cp);
    last_ = Last{true, cp, cp_out, e, v, omega};

    const std::string reason = lost_reason(view, cp_out);
    if (!reason.empty() && !lost_) {
      lost_ = true;
      lost_why_ = reason;
    }
    if (lost_) return std::nullopt;   // no targets: automatic mode releases next tick, otherwise they lapse by expiry

    Targets t;
    for (const auto& [j, val] : posture_.items()) t.q.set(j, val);
    const double stand_h = (view.standing_height != 0.0 ? view.standing_height : pelvis[2]) * p_.pelvis_height;

    if (mode_ == Mode::Stand) {
      // standing still again for rest_time: the step count (and the full hip strategy) is restored
      if (cp_out < 0.0 && norm(xy(view.com_vel)) < 0.05) {
        if (still_since_ == INFINITY) still_since_ = view.time;
        else if (view.time - still_since_ >= p_.rest_time) steps_ = 0;
      } else {
        still_since_ = INFINITY;
      }
      const bool settled = view.time - stand_since_ >= p_.settle_time;
      if (p_.stepping && settled && steps_ < p_.max_steps && !down.empty()) {
        // the first step from quiet stance may start before the capture point leaves the support (the push is
        // still on and the sooner the foot moves the shorter the step); later steps wait for step_margin
        // a fast push (COM speed over early_speed) gets its first step at early_margin: early for big pushes
        // only, so a small push that the ankles can take is not answered by a step
        double margin = p_.step_margin;
        if (steps_ == 0) margin = norm(xy(view.com_vel)) > p_.early_speed ? p_.early_margin : p_.first_step_margin;
        // a split stance sinks the pelvis (both legs must reach): the rear foot steps up at the early margin,
        // not when the capture point has left the long support
        else if (p_.rear_step && far_apart(soles, H2)) margin = pymin(margin, p_.early_margin);
        if (cp_out > margin) start_swing(view, cp, down, H2);
        else maybe_close(view, cp, down, H2, soles);
      }
    }
    if (mode_ == Mode::Swing) swing(view, t.q, cp, H2, Hz, Rp, pelvis, ground_z, stand_h);
    else stand(view, t.q, e, v, H2, yaw, pelvis, ground_z, stand_h);
    if (mode_ == Mode::Swing && p_.swing_gain != 1.0) {
      const auto& n = legs_names_[swing_side_];
      for (const auto* j : {&n.hip_y, &n.hip_x, &n.knee}) {
        auto it = gains_.find(*j);
        if (it != gains_.end()) t.ks.set(*j, p_.swing_gain * it->second.first);
      }
    }
    t.pose = "balance";
    return t;
  }

  // STAND: both legs hold the pelvis at p*, upright plus the hip strategy
  void stand(const StateView& view, OrderedValues& q, const Vec2& e, const Vec2& v, const Mat2& H2, double yaw,
             const Vec3& pelvis, double ground_z, double stand_h) {
    Vec2 shift = e * -p_.kp_com - v * p_.kd_com;
    const double n = norm(shift);
    if (n > p_.max_shift) shift = shift * (p_.max_shift / n);
    Vec3 target = pelvis;
    const Vec2 d = mul(H2, shift);
    target[0] += d[0];
    target[1] += d[1];
    target[2] = reachable_height(view, target, ground_z, stand_h, {0, 1});
    // the hip strategy throws the trunk toward the fall (its reaction slows the COM); after a step the
    // character stands in a new, wider stance and the trunk is kept upright (hip_after_step scales it)
    const double lim = radians(p_.hip_max_deg);
    const double k = steps_ == 0 ? 1.0 : p_.hip_after_step;
    const double pitch = clamp(k * (p_.hip_p * e[0] + p_.hip_d * v[0]), -radians(p_.hip_max_back_deg), lim);
    const double roll = clamp(k * (p_.hip_p * e[1] + p_.hip_d * v[1]), -lim, lim);
    const Mat3 R_des = mul(mul(rot_z(yaw), rot_y(pitch)), rot_x(-roll));
    for (int side = 0; side < 2; ++side) leg_to(q, legs_[side], anchor_.at(side), target, R_des, true);
  }

  void leg_to(OrderedValues& q, const LegModel& leg, const Vec3& ankle_world, const Vec3& pelvis_pos,
              const Mat3& R_pelvis, bool toe_off) const {
    const Vec3 d = mul_t(R_pelvis, ankle_world - pelvis_pos);
    const auto [hy, hx, kn] = leg.solve(d);
    auto [ay, ax] = leg.flat_ankle(R_pelvis, hy, hx, 0.0, kn);
    if (toe_off) {
      // out of reach: the straight leg ends short of the ground; keep the toe down instead (heel rise)
      const double excess = norm(d - leg.hip) - 0.995 * (leg.l1 + leg.l2);
      if (excess > 0.0) ay -= std::asin(pymin(1.0, excess / p_.toe_length));
    }
    const auto& n = leg.names;
    q.set(n.hip_y, hy);
    q.set(n.hip_x, hx);
    q.set(n.hip_z, 0.0);
    q.set(n.knee, kn);
    q.set(n.ankle_y, clamp(ay, -0.87, 0.52));
    q.set(n.ankle_x, clamp(ax, -0.44, 0.52));
  }

  // SWING ----------------------------------------------------------------------------------------------
  bool far_apart(const std::array<Vec3, 2>& soles, const Mat2& H2) const {
    const Vec2 a = mul_t(H2, xy(soles[0]) - xy(soles[1]));
    return std::abs(a[0]) >= p_.close_distance || std::abs(a[1]) >= p_.close_width;
  }

  /// After a long step the feet are far apart: once the capture point is over one foot, bring the other up
  /// beside it (a closing step), so the character ends in a normal stance.
  void maybe_close(const StateView& view, const Vec2& cp, const std::vector<int>& down, const Mat2& H2,
                   const std::array<Vec3, 2>& soles) {
    const std::array<Vec2, 2> rel{mul_t(H2, xy(soles[0]) - cp), mul_t(H2, xy(soles[1]) - cp)};
    const double apart0 = std::abs(rel[0][0] - rel[1][0]), apart1 = std::abs(rel[0][1] - rel[1][1]);
    if (apart0 < p_.close_distance && apart1 < p_.close_width) return;
    if (norm(xy(view.com_vel)) > p_.close_speed) return;
    const int planted = norm(rel[1]) < norm(rel[0]) ? 1 : 0;
    if (!contains(down, planted) || polygon_signed_distance(sole_polygon(view, {planted}), cp) > 0.0) return;
    begin(view, other(planted), true);
  }

  void begin(const StateView& view, int side, bool closing) {
    mode_ = Mode::Swing;
    closing_ = closing;
    crossing_ = false;
    cross_side_ = 0.0;
    swing_side_ = side;
    swing_t0_ = view.time;
    swing_from_ = view.pos(legs_names_[side].foot);
    ++steps_;
    land_target_ = swing_from_;
  }

  void start_swing(const StateView& view, const Vec2& cp, const std::vector<int>& down, const Mat2& H2) {
    // the foot on the side the capture point went; straight ahead/behind: the less loaded foot
    const Vec2 s0 = xy(sole_world(view, 0)), s1 = xy(sole_world(view, 1));
    const Vec2 mid{(s0[0] + s1[0]) / 2.0, (s0[1] + s1[1]) / 2.0};
    const double lateral = mul_t(H2, cp - mid)[1];
    const double v_lat = mul_t(H2, xy(view.com_vel))[1];
    int side;
    const std::array<Vec3, 2> soles{sole_world(view, 0), sole_world(view, 1)};
    if (p_.rear_step && far_apart(soles, H2)) {
      // a split stance after a long step: the foot nearer the capture point holds it, the far (rear) one steps
      // up; stepping the front foot on lengthens the split and the pelvis sinks to reach both feet
      side = norm(xy(soles[1]) - cp) > norm(xy(soles[0]) - cp) ? 1 : 0;
    } else if (std::abs(lateral) > 0.04) {
      side = lateral > 0 ? 1 : 0;
    } else if (p_.side_step && std::abs(v_lat) > 0.1) {
      // an early first step (the push still on, xi not yet off centre): the foot on the side the body is
      // moving to steps out (a loaded side step), not the unloaded one, which could only step inward
      side = v_lat > 0 ? 1 : 0;
    } else {
      const double load_r = view.contact_force(legs_names_[0].foot, leg_bodies_);
      const double load_l = view.contact_force(legs_names_[1].foot, leg_bodies_);
      side = load_r <= load_l ? 0 : 1;
    }
    int oth = other(side);
    // cannot stand on a foot that is in the air; one within near_ground of the ground (rolled onto its edge by
    // the push, it counts for the support reference too) can still take the weight of a side step
    const double ground_z = pymin(sole_world(view, 0)[2], sole_world(view, 1)[2]);
    auto planted = [&](int s) {
      return contains(down, s) || (p_.side_step && sole_world(view, s)[2] < ground_z + p_.near_ground);
    };
    if (!planted(oth)) {
      std::swap(side, oth);
      if (!planted(oth)) return;
    }
    begin(view, side, false);
    // the capture point beyond the stance foot, away from the swing side: a crossover step (the swing foot
    // passes in front of, or behind, the stance foot to land past it), decided once per step
    const Vec2 rel = mul_t(H2, cp - xy(sole_world(view, oth)));
    const double toward = side == 0 ? rel[1] : -rel[1];
    crossing_ = p_.crossover && toward > p_.cross_trigger;
  }

  Vec3 plan_landing(const StateView& view, Vec2 cp, const Mat2& H2, double ground_z, double s, double omega) {
    const int stance = other(swing_side_);
    const Vec3 st = sole_world(view, stance);
    // where the capture point will be at touchdown: it diverges from the stance sole centre as
    // xi(t) = c + (xi - c) exp(omega t) (linear inverted pendulum with the COP at c)
    const double t_left = pymax(0.0, 1.0 - s) * p_.swing_time;
    cp = xy(st) + (cp - xy(st)) * std::exp(omega * t_left);
    Vec2 rel = mul_t(H2, cp - xy(st));   // capture point from the stance sole, heading frame
    const Vec2 c2{sole_center_[0], sole_center_[1]};
    if (closing_) {
      // a closing step lands level with the capture point, at the nominal stance width
      rel = {clamp(rel[0], -p_.max_step_back, p_.max_step), swing_side_ == 0 ? -p_.stance_width : p_.stance_width};
      const Vec2 sole = xy(st) + mul(H2, rel);
      const Vec2 off = mul(H2, c2);
      return {sole[0] - off[0], sole[1] - off[1], ground_z - sole_center_[2]};
    }
    const double dist = norm(rel);
    if (dist > 1e-6) {
      // beyond the capture point, the more the faster the COM: a foot at the capture point only stops the body
      // in the ideal pendulum (late touchdown, a soft knee and the swing's own reaction leave speed)
      const double beyond = p_.step_bias + p_.step_gain * norm(xy(view.com_vel));
      rel = rel * ((dist + beyond) / dist);
    }
    rel[0] = clamp(rel[0], -p_.max_step_back, p_.max_step);
    const double w = p_.min_width, wmax = p_.max_width;
    if (crossing_) {
      // across the stance foot: at least cross_ahead in front of it (behind it when the capture point is
      // behind) so the lower legs pass each other, at most cross_width past it
      const double ahead = p_.cross_ahead;
      if (cross_side_ == 0.0) cross_side_ = rel[0] >= -0.5 * ahead ? 1.0 : -1.0;   // chosen once, then kept
      rel[0] = cross_side_ > 0.0 ? pymax(rel[0], ahead) : pymin(rel[0], -ahead);
      rel[0] = clamp(rel[0], -p_.max_step_back, p_.max_step);
      const double cw = p_.cross_width;
      rel[1] = swing_side_ == 0 ? clamp(rel[1], -wmax, cw) : clamp(rel[1], -cw, wmax);
    } else {
      if (p_.land_outside > 0.0) {
        // outside the capture point sideways: a foot landed at (or, clamped by min_width, inside) the capture
        // point leaves the COM to roll back over it and out past the new foot
        rel[1] = swing_side_ == 0 ? rel[1] - p_.land_outside : rel[1] + p_.land_outside;
      }
      rel[1] = swing_side_ == 0 ? clamp(rel[1], -wmax, -w) : clamp(rel[1], w, wmax);
    }
    const Vec2 sole = xy(st) + mul(H2, rel);
    // ankle above the sole centre (foot flat, heading yaw)
    const Vec2 off = mul(H2, c2);
    return {sole[0] - off[0], sole[1] - off[1], ground_z - sole_center_[2]};
  }

  void swing(const StateView& view, OrderedValues& q, const Vec2& cp, const Mat2& H2, const Mat3& Hz, const Mat3& Rp,
             const Vec3& pelvis, double ground_z, double stand_h) {
    const double s = (view.time - swing_t0_) / p_.swing_time;
    const LegModel& sw = legs_[swing_side_];
    const int stance_side = other(swing_side_);
    const LegModel& stance_leg = legs_[stance_side];
    const bool touched = view.touching(sw.names.foot, leg_bodies_);
    const bool near = norm(xy(view.pos(sw.names.foot)) - xy(land_target_)) < 0.06;
    bool loaded = false;
    if (touched && p_.load_touchdown > 0.0 && s >= 0.3) {
      // the body came down on the swing foot short of its target (it tips toward the swing side): that foot is
      // the support now; swinging it on drags it, loaded, along the ground and spins the body
      const double f_sw = view.contact_force(sw.names.foot, leg_bodies_);
      const double f_st = view.contact_force(stance_leg.names.foot, leg_bodies_);
      loaded = f_sw > p_.load_touchdown * (f_sw + f_st);
    }
    if ((touched && ((s >= 0.5 && near) || s >= 0.9 || loaded)) || s >= 1.6) {
      mode_ = Mode::Stand;
      stand_since_ = view.time;
      stand(view, q, last_.e, last_.v, H2, yaw_of(Rp), pelvis, ground_z, stand_h);
      return;
    }
    if (s < 1.0) land_target_ = plan_landing(view, cp, H2, ground_z, s, last_.omega);
    const double k = smoothstep((s - 0.1) / 0.8);
    Vec3 foot = swing_from_ + (land_target_ - swing_from_) * k;
    if (crossing_) {
      // fore-aft first, sideways later: the foot clears the stance foot before it crosses its line
      const Vec3 l = mul_t(Hz, land_target_ - swing_from_);
      const double kx = smoothstep((s - 0.05) / 0.5), ky = smoothstep((s - 0.3) / 0.6);
      foot = swing_from_ + mul(Hz, Vec3{kx * l[0], ky * l[1], k * l[2]});
    }
    const double lift = p_.swing_height * std::sin(kPi * pymin(s, 1.0));
    foot[2] = land_target_[2] + lift - (s >= 1.0 ? 0.03 : 0.0);
    leg_to(q, sw, foot, pelvis, Rp, false);
    // stance: hold the pelvis up and upright, damping the COM velocity a little
    Vec3 target = pelvis;
    target[0] -= p_.swing_kd * view.com_vel[0];
    target[1] -= p_.swing_kd * view.com_vel[1];
    target[2] = reachable_height(view, target, ground_z, stand_h, {stance_side});
    const Mat3 R_stance = p_.reach_lean_deg <= 0.0 ? Hz : mul(Hz, rot_y(reach_lean(view, H2, pelvis)));
    leg_to(q, stance_leg, anchor_.at(stance_side), target, R_stance, true);
  }

  /// Forward pelvis pitch of a swing that lands behind a body moving backward (reach_lean_deg): a backward
  /// step is limited by the swing hip's extension, not the leg's length; pitched forward, the pelvis carries
  /// that limit round so the foot reaches farther back, and the trunk's weight goes forward.
  double reach_lean(const StateView& view, const Mat2& H2, const Vec3& pelvis) const {
    if (mul_t(H2, xy(view.com_vel))[0] > 0.0) return 0.0;
    const double behind = -mul_t(H2, xy(land_target_) - xy(pelvis))[0];
    return radians(p_.reach_lean_deg) * clamp((behind - p_.reach_lean_from) / p_.reach_lean_span, 0.0, 1.0);
  }

  /// Pelvis height: standing height, lowered so every listed leg reaches its foot with a bent knee.
  double reachable_height(const StateView& view, const Vec3& pelvis_target, double ground_z, double stand_h,
                          const std::vector<int>& sides) const {
    double z = ground_z + stand_h;
    for (int s : sides) {
      const LegModel& leg = legs_[s];
      const Vec3 hip = pelvis_target + mul(rot_z(view.yaw(p_.pelvis)), leg.hip);   // upright pelvis
      const Vec3& ankle = anchor_.at(s);
      const double reach = 0.97 * (leg.l1 + leg.l2);
      const double dxy = norm(xy(ankle) - xy(hip));
      if (dxy < reach) z = pymin(z, ankle[2] + std::sqrt(reach * reach - dxy * dxy) - leg.hip[2]);
    }
    return z;
  }

  /// Where each foot should stand: its place on the ground while it touches it, else where it last did
  /// (a lifted or rolled foot is pressed back flat onto that spot).
  void update_anchors(const StateView& view, const std::vector<int>& down, double ground_z) {
    const double z = ground_z - sole_center_[2];
    for (int side = 0; side < 2; ++side) {
      if (side == swing_side_ && mode_ == Mode::Swing) continue;
      auto it = anchor_.find(side);
      if (contains(down, side) || it == anchor_.end()) {
        const Vec3 pos = view.pos(legs_names_[side].foot);
        anchor_[side] = {pos[0], pos[1], z};
      } else {
        it->second[2] = z;
      }
    }
  }

 private:
  struct Last {
    bool valid = false;
    Vec2 cp{};
    double cp_out = 0.0;
    Vec2 e{}, v{};
    double omega = 0.0;
  };

  // params: generated from gambol/reactive/balance.params.yaml (the Python controller's schema)
  BalanceParams p_;
  Roles roles_;
  // configured
  std::vector<LegNames> legs_names_;
  std::set<std::string> leg_bodies_;
  Vec3 sole_center_{};
  Vec2 sole_half_{};
  Vec2 com_offset_{};
  OrderedValues posture_;
  std::map<std::string, std::pair<double, double>> gains_;
  std::vector<LegModel> legs_;   // measured from the first State it acts on

  // state of the controller
  Mode mode_ = Mode::Stand;
  std::int64_t steps_ = 0;
  int swing_side_ = -1;
  double swing_t0_ = 0.0;
  Vec3 swing_from_{}, land_target_{};
  double stand_since_ = -INFINITY;
  double still_since_ = INFINITY;
  std::map<int, Vec3> anchor_;
  bool lost_ = false;
  std::string lost_why_;
  bool closing_ = false;
  bool crossing_ = false;
  bool settle_from_next_ = false;
  double cross_side_ = 0.0;   // a crossover lands in front (+1) or behind (-1); 0 until its first plan
  Last last_;
};

}  // namespace balance

GAMBOL_NODE_MAIN(balance::Balance)
