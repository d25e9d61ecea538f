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
#include "contract.hpp"
#include "geometry.hpp"
#include "legs.hpp"
#include "state_view.hpp"

#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace balance {

enum class Mode { Stand, Swing };

class Balance : public ContractController {
 public:
  Balance()
      : ContractController("Standing balance: COM over the support by ankle and hip strategies, capture-point "
                           "steps (C++ port of gambol.reactive.balance).",
                           "balance", {"*_hip_*", "*_knee", "*_ankle_*", "waist_*"}) {
    using gambol::at_least;
    using gambol::between;
    // character
    param("character", character_, "character (name or character.yaml): its roles name the bodies "
          "and joints, its joint gains are scaled");
    param("pelvis", pelvis_, "pelvis body (default: the character's `pelvis` role)");
    param("strategy", strategy_, "full (analytic leg IK, steps: the gambol humanoid's leg layout), ankle "
          "(COM feedback through the leg roles, any humanoid: gambol.reactive.ankle) or auto "
          "(full when every leg role keeps the model's sign, else ankle)",
          gambol::one_of({"auto", "full", "ankle"}));
    param("ankle_kp", ankle_kp_, "ankle strategy: correction per metre of COM error (rad/m)", at_least(0.0));
    param("ankle_kd", ankle_kd_, "ankle strategy: correction per m/s of COM velocity (rad s/m)", at_least(0.0));
    param("ankle_max_deg", ankle_max_deg_, "ankle strategy: limit of the correction (deg)", at_least(0.0));
    param("ankle_hip_share", ankle_hip_share_, "ankle strategy: hip flexion per rad of ankle correction (1)");
    param("ankle_roll", ankle_roll_, "ankle strategy: ankle inversion per rad of lateral correction (1)");
    param("sole_center", sole_center_p_, "sole centre in the foot frame (m)");
    param("toe_length", toe_length_, "ankle to toe tip (m), for heel rise when a leg is out of reach",
          at_least(0.05));
    param("sole_half", sole_half_p_, "sole half length, half width (m)");
    param("posture", posture_p_, "targets (deg) of claimed non-leg joints");
    // ankle strategy
    param("pelvis_height", pelvis_height_, "pelvis height target as a fraction of standing_height", between(0.5, 1.05));
    param("com_offset", com_offset_p_, "COM set-point relative to the support centre, heading frame (m)");
    param("kp_com", kp_com_, "pelvis shift per metre of COM error (1)", at_least(0.0));
    param("max_shift", max_shift_, "limit of that pelvis shift (m)", at_least(0.0));
    param("kd_com", kd_com_, "pelvis shift per m/s of COM velocity (s)", at_least(0.0));
    // hip strategy
    param("hip_p", hip_p_, "pelvis pitch/roll target per metre of COM error (rad/m)");
    param("hip_d", hip_d_, "pelvis pitch/roll target per m/s of COM velocity (rad s/m)");
    param("hip_max_deg", hip_max_deg_, "limit of the hip-strategy pitch/roll (deg)", between(0.0, 60.0));
    param("hip_max_back_deg", hip_max_back_deg_, "limit of the hip-strategy backward lean (deg)", between(0.0, 60.0));
    param("hip_after_step", hip_after_step_, "scale of the hip strategy once a step was taken (1)");
    // stepping
    param("near_ground", near_ground_, "a sole this close to the ground counts for the support centre (m)");
    param("swing_kd", swing_kd_, "stance leg during a swing: pelvis shift per m/s of COM velocity (s)");
    param("stepping", stepping_, "take a step when the capture point leaves the support");
    param("step_margin", step_margin_, "capture point this far outside the support triggers a step (m)");
    param("swing_time", swing_time_, "swing duration (s)", between(0.1, 2.0));
    param("swing_gain", swing_gain_, "stiffness multiplier of the swing leg's hip and knee (1)", at_least(0.1));
    param("swing_height", swing_height_, "foot clearance at mid-swing (m)", between(0.0, 0.3));
    param("step_bias", step_bias_, "land this far beyond the capture point (m)");
    param("max_step", max_step_, "largest forward step from the stance sole (m)", at_least(0.05));
    param("max_step_back", max_step_back_, "largest backward step from the stance sole (m)", at_least(0.05));
    param("max_width", max_width_, "largest lateral distance between the soles (m)", at_least(0.05));
    param("min_width", min_width_, "smallest lateral distance between the feet (m)", at_least(0.0));
    param("close_distance", close_distance_,
          "feet farther apart than this (fore-aft, m) after a step: the rear foot steps up beside the front one",
          at_least(0.0));
    param("close_width", close_width_, "feet farther apart sideways than this after a step: closing step (m)",
          at_least(0.0));
    param("close_speed", close_speed_, "closing step only when the COM is slower than this (m/s)", at_least(0.0));
    param("lunge_hold", lunge_hold_, "in a lunge, hold the COM over the foot that caught it");
    param("stance_width", stance_width_, "lateral distance of the soles after a closing step (m)", at_least(0.05));
    param("max_steps", max_steps_, "steps in a row before giving up", at_least(0.0));
    param("settle_time", settle_time_, "double support after a step before the next one (s)", at_least(0.0));
    param("rest_time", rest_time_,
          "s standing still (capture point inside, COM < 0.05 m/s) that resets the step count", at_least(0.0));
    // lost balance
    param("lost_tilt_deg", lost_tilt_deg_, "pelvis tilt beyond which balance is lost (deg)");
    param("lost_height", lost_height_, "pelvis below this fraction of standing_height: lost");
    param("lost_cp_distance", lost_cp_distance_, "capture point this far outside the support with no step left (m)");
    param("rearm_height", rearm_height_, "automatic re-activation: pelvis above this fraction of standing");
  }

 protected:
  // -- setup --------------------------------------------------------------------------------------------
  void configure() override {
    // names through the character's roles, checked here (gambol/reactive/balance.py does the same)
    const std::string who = "controller '" + label() + "'";
    roles_ = character_roles(character_);
    roles_.body("pelvis", who);
    roles_.body("right_foot", who);
    roles_.body("left_foot", who);
    if (pelvis_.empty()) pelvis_ = roles_.body("pelvis", who);
    if (strategy_ == "ankle")
      throw gambol::ConfigError(label() + ": strategy ankle is not in the C++ port (use the Python balance node)");
    for (const char* side : {"right", "left"}) legs_names_.push_back(LegNames::from_roles(roles_, side, who));
    for (const auto& n : legs_names_)
      for (const auto* b : {&n.thigh, &n.shin, &n.foot}) leg_bodies_.insert(*b);
    if (sole_center_p_.size() != 3 || sole_half_p_.size() != 2)
      throw gambol::ConfigError(label() + ": sole_center needs 3 numbers and sole_half 2");
    if (com_offset_p_.size() != 2) throw gambol::ConfigError(label() + ": com_offset needs 2 numbers");
    sole_center_ = {sole_center_p_[0], sole_center_p_[1], sole_center_p_[2]};
    sole_half_ = {sole_half_p_[0], sole_half_p_[1]};
    com_offset_ = {com_offset_p_[0], com_offset_p_[1]};
    for (const auto& [j, v] : posture_p_.items()) {
      if (!v.is_number()) throw gambol::ConfigError("param 'posture': '" + j + "' must be a number (deg)");
      posture_.set(j, radians(v.get<double>()));
    }
    gains_ = joint_gains(character_);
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
    closing_ = false;
    last_ = Last{};
  }

  void on_controller_activate(std::optional<double> view_time, const std::string&) override {
    reset();
    if (view_time) stand_since_ = *view_time;
  }

  // -- helpers ------------------------------------------------------------------------------------------
  static int other(int side) { return side == 0 ? 1 : 0; }   // 0 = right, 1 = left (the Python dict order)

  void model(const StateView& view) {
    if (legs_.empty())
      for (const auto& n : legs_names_) legs_.push_back(LegModel::from_state(view, n, pelvis_));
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
    const double tilt = degrees(tilt_of(view.rot(pelvis_)));
    const double h = view.standing_height != 0.0 ? view.standing_height : 1.0;
    if (tilt > lost_tilt_deg_) return fmt("pelvis tilt %.0f deg", tilt);
    const double z = view.pos(pelvis_)[2];
    if (z < lost_height_ * h) return fmt("pelvis height %.2f m", z);
    if (mode_ == Mode::Stand && cp_out > lost_cp_distance_ && (!stepping_ || steps_ >= max_steps_))
      return fmt("capture point %.2f m outside the support", cp_out);
    return "";
  }

  // -- activation ---------------------------------------------------------------------------------------
  Want auto_condition(const StateView& view) override {
    if (controller_active()) return lost_ ? Want::Deactivate : Want::Nothing;
    const double h = view.standing_height != 0.0 ? view.standing_height : 1.0;
    const bool upright = tilt_of(view.rot(pelvis_)) < radians(15.0);
    const bool high = view.pos(pelvis_)[2] > rearm_height_ * h;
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
    out.insert(pelvis_);
    return out;
  }

  // -- the control law ----------------------------------------------------------------------------------
  std::optional<Targets> update(const StateView& view) override {
    model(view);
    const Mat3& Rp = view.rot(pelvis_);
    const Vec3 pelvis = view.pos(pelvis_);
    const double yaw = yaw_of(Rp);
    const Mat2 H2 = rot2(yaw);
    const Mat3 Hz = rot_z(yaw);
    const std::vector<int> down = feet_down(view);
    std::array<Vec3, 2> soles{sole_world(view, 0), sole_world(view, 1)};
    const double ground_z = pymin(soles[0][2], soles[1][2]);
    // the reference is the middle of the soles that are on (or within near_ground of) the ground
    std::vector<int> ref_sides;
    for (int s = 0; s < 2; ++s)
      if (contains(down, s) || soles[s][2] < ground_z + near_ground_) ref_sides.push_back(s);
    if (ref_sides.size() == 2 && lunge_hold_ && far_apart(soles, H2)) {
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
    const double stand_h = (view.standing_height != 0.0 ? view.standing_height : pelvis[2]) * pelvis_height_;

    if (mode_ == Mode::Stand) {
      // standing still again for rest_time: the step count (and the full hip strategy) is restored
      if (cp_out < 0.0 && norm(xy(view.com_vel)) < 0.05) {
        if (still_since_ == INFINITY) still_since_ = view.time;
        else if (view.time - still_since_ >= rest_time_) steps_ = 0;
      } else {
        still_since_ = INFINITY;
      }
      const bool settled = view.time - stand_since_ >= settle_time_;
      if (stepping_ && settled && steps_ < max_steps_ && !down.empty()) {
        if (cp_out > step_margin_) start_swing(view, cp, down, H2);
        else maybe_close(view, cp, down, H2, soles);
      }
    }
    if (mode_ == Mode::Swing) swing(view, t.q, cp, H2, Hz, Rp, pelvis, ground_z, stand_h);
    else stand(view, t.q, e, v, H2, yaw, pelvis, ground_z, stand_h);
    if (mode_ == Mode::Swing && swing_gain_ != 1.0) {
      const auto& n = legs_names_[swing_side_];
      for (const auto* j : {&n.hip_y, &n.hip_x, &n.knee}) {
        auto it = gains_.find(*j);
        if (it != gains_.end()) t.ks.set(*j, swing_gain_ * it->second.first);
      }
    }
    t.pose = "balance";
    return t;
  }

  // STAND: both legs hold the pelvis at p*, upright plus the hip strategy
  void stand(const StateView& view, OrderedValues& q, const Vec2& e, const Vec2& v, const Mat2& H2, double yaw,
             const Vec3& pelvis, double ground_z, double stand_h) {
    Vec2 shift = e * -kp_com_ - v * kd_com_;
    const double n = norm(shift);
    if (n > max_shift_) shift = shift * (max_shift_ / n);
    Vec3 target = pelvis;
    const Vec2 d = mul(H2, shift);
    target[0] += d[0];
    target[1] += d[1];
    target[2] = reachable_height(view, target, ground_z, stand_h, {0, 1});
    // the hip strategy throws the trunk toward the fall (its reaction slows the COM); after a step the
    // character stands in a new, wider stance and the trunk is kept upright (hip_after_step scales it)
    const double lim = radians(hip_max_deg_);
    const double k = steps_ == 0 ? 1.0 : hip_after_step_;
    const double pitch = clamp(k * (hip_p_ * e[0] + hip_d_ * v[0]), -radians(hip_max_back_deg_), lim);
    const double roll = clamp(k * (hip_p_ * e[1] + hip_d_ * v[1]), -lim, lim);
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
      if (excess > 0.0) ay -= std::asin(pymin(1.0, excess / toe_length_));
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
    return std::abs(a[0]) >= close_distance_ || std::abs(a[1]) >= close_width_;
  }

  /// After a long step the feet are far apart: once the capture point is over one foot, bring the other up
  /// beside it (a closing step), so the character ends in a normal stance.
  void maybe_close(const StateView& view, const Vec2& cp, const std::vector<int>& down, const Mat2& H2,
                   const std::array<Vec3, 2>& soles) {
    const std::array<Vec2, 2> rel{mul_t(H2, xy(soles[0]) - cp), mul_t(H2, xy(soles[1]) - cp)};
    const double apart0 = std::abs(rel[0][0] - rel[1][0]), apart1 = std::abs(rel[0][1] - rel[1][1]);
    if (apart0 < close_distance_ && apart1 < close_width_) return;
    if (norm(xy(view.com_vel)) > close_speed_) return;
    const int planted = norm(rel[1]) < norm(rel[0]) ? 1 : 0;
    if (!contains(down, planted) || polygon_signed_distance(sole_polygon(view, {planted}), cp) > 0.0) return;
    begin(view, other(planted), true);
  }

  void begin(const StateView& view, int side, bool closing) {
    mode_ = Mode::Swing;
    closing_ = closing;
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
    int side;
    if (std::abs(lateral) > 0.04) {
      side = lateral > 0 ? 1 : 0;
    } else {
      const double load_r = view.contact_force(legs_names_[0].foot, leg_bodies_);
      const double load_l = view.contact_force(legs_names_[1].foot, leg_bodies_);
      side = load_r <= load_l ? 0 : 1;
    }
    int oth = other(side);
    if (!contains(down, oth)) {   // cannot stand on a foot that is in the air
      std::swap(side, oth);
      if (!contains(down, oth)) return;
    }
    begin(view, side, false);
  }

  Vec3 plan_landing(const StateView& view, Vec2 cp, const Mat2& H2, double ground_z, double s, double omega) const {
    const int stance = other(swing_side_);
    const Vec3 st = sole_world(view, stance);
    // where the capture point will be at touchdown: it diverges from the stance sole centre as
    // xi(t) = c + (xi - c) exp(omega t) (linear inverted pendulum with the COP at c)
    const double t_left = pymax(0.0, 1.0 - s) * swing_time_;
    cp = xy(st) + (cp - xy(st)) * std::exp(omega * t_left);
    Vec2 rel = mul_t(H2, cp - xy(st));   // capture point from the stance sole, heading frame
    const Vec2 c2{sole_center_[0], sole_center_[1]};
    if (closing_) {
      // a closing step lands level with the capture point, at the nominal stance width
      rel = {clamp(rel[0], -max_step_back_, max_step_), swing_side_ == 0 ? -stance_width_ : stance_width_};
      const Vec2 sole = xy(st) + mul(H2, rel);
      const Vec2 off = mul(H2, c2);
      return {sole[0] - off[0], sole[1] - off[1], ground_z - sole_center_[2]};
    }
    const double dist = norm(rel);
    if (dist > 1e-6) rel = rel * ((dist + step_bias_) / dist);
    rel[0] = clamp(rel[0], -max_step_back_, max_step_);
    const double w = min_width_, wmax = max_width_;
    rel[1] = swing_side_ == 0 ? clamp(rel[1], -wmax, -w) : clamp(rel[1], w, wmax);
    const Vec2 sole = xy(st) + mul(H2, rel);
    // ankle above the sole centre (foot flat, heading yaw)
    const Vec2 off = mul(H2, c2);
    return {sole[0] - off[0], sole[1] - off[1], ground_z - sole_center_[2]};
  }

  void swing(const StateView& view, OrderedValues& q, const Vec2& cp, const Mat2& H2, const Mat3& Hz, const Mat3& Rp,
             const Vec3& pelvis, double ground_z, double stand_h) {
    const double s = (view.time - swing_t0_) / swing_time_;
    const LegModel& sw = legs_[swing_side_];
    const int stance_side = other(swing_side_);
    const LegModel& stance_leg = legs_[stance_side];
    const bool touched = view.touching(sw.names.foot, leg_bodies_);
    const bool near = norm(xy(view.pos(sw.names.foot)) - xy(land_target_)) < 0.06;
    if ((touched && ((s >= 0.5 && near) || s >= 0.9)) || s >= 1.6) {
      mode_ = Mode::Stand;
      stand_since_ = view.time;
      stand(view, q, last_.e, last_.v, H2, yaw_of(Rp), pelvis, ground_z, stand_h);
      return;
    }
    if (s < 1.0) land_target_ = plan_landing(view, cp, H2, ground_z, s, last_.omega);
    const double k = smoothstep((s - 0.1) / 0.8);
    Vec3 foot = swing_from_ + (land_target_ - swing_from_) * k;
    const double lift = swing_height_ * std::sin(kPi * pymin(s, 1.0));
    foot[2] = land_target_[2] + lift - (s >= 1.0 ? 0.03 : 0.0);
    leg_to(q, sw, foot, pelvis, Rp, false);
    // stance: hold the pelvis up and upright, damping the COM velocity a little
    Vec3 target = pelvis;
    target[0] -= swing_kd_ * view.com_vel[0];
    target[1] -= swing_kd_ * view.com_vel[1];
    target[2] = reachable_height(view, target, ground_z, stand_h, {stance_side});
    leg_to(q, stance_leg, anchor_.at(stance_side), target, Hz, true);
  }

  /// Pelvis height: standing height, lowered so every listed leg reaches its foot with a bent knee.
  double reachable_height(const StateView& view, const Vec3& pelvis_target, double ground_z, double stand_h,
                          const std::vector<int>& sides) const {
    double z = ground_z + stand_h;
    for (int s : sides) {
      const LegModel& leg = legs_[s];
      const Vec3 hip = pelvis_target + mul(rot_z(view.yaw(pelvis_)), leg.hip);   // upright pelvis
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

  // params (defaults as in gambol/reactive/balance.py)
  std::string character_ = "humanoid";
  std::string pelvis_;
  std::string strategy_ = "auto";
  double ankle_kp_ = 1.5, ankle_kd_ = 0.4, ankle_max_deg_ = 15.0, ankle_hip_share_ = 0.0, ankle_roll_ = 0.0;
  Roles roles_;
  std::vector<double> sole_center_p_{0.05, 0.0, -0.08};
  double toe_length_ = 0.19;
  std::vector<double> sole_half_p_{0.12, 0.05};
  gambol::Value posture_p_ = gambol::Value{{"waist_y", 0.0}, {"waist_x", 0.0}, {"waist_z", 0.0}};
  double pelvis_height_ = 0.963;
  std::vector<double> com_offset_p_{0.0, 0.0};
  double kp_com_ = 2.5, max_shift_ = 0.16, kd_com_ = 0.8;
  double hip_p_ = 4.0, hip_d_ = 0.6, hip_max_deg_ = 30.0, hip_max_back_deg_ = 10.0, hip_after_step_ = 0.0;
  double near_ground_ = 0.03, swing_kd_ = 0.1;
  bool stepping_ = true;
  double step_margin_ = 0.08, swing_time_ = 0.35, swing_gain_ = 2.0, swing_height_ = 0.1, step_bias_ = 0.05;
  double max_step_ = 0.55, max_step_back_ = 0.45, max_width_ = 0.45, min_width_ = 0.12;
  double close_distance_ = 0.3, close_width_ = 0.32, close_speed_ = 1.0;
  bool lunge_hold_ = false;
  double stance_width_ = 0.18;
  std::int64_t max_steps_ = 4;
  double settle_time_ = 0.15;
  double rest_time_ = 1.0;
  double lost_tilt_deg_ = 50.0, lost_height_ = 0.6, lost_cp_distance_ = 0.45, rearm_height_ = 0.9;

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
  Last last_;
};

}  // namespace balance

GAMBOL_NODE_MAIN(balance::Balance)
