// Analytic leg kinematics of the gambol humanoid: the C++ twin of gambol/reactive/legs.py (see its
// docstring for the joint axes and sign conventions). No MuJoCo: lengths and hip offsets are measured
// once from a State.
#pragma once

#include "character.hpp"

#include "geometry.hpp"
#include "state_view.hpp"

#include <string>
#include <tuple>

namespace balance {

struct LegNames {
  std::string side, thigh, shin, foot, hip_y, hip_x, hip_z, knee, ankle_y, ankle_x;

  /// The leg of one side by role (gambol.reactive.legs.LegNames.from_roles). The C++ port has only the full
  /// law, whose equations are the gambol humanoid's: every leg role must keep the model's sign.
  static LegNames from_roles(const Roles& roles, const std::string& side, const std::string& who) {
    const std::string chain = side + "_leg";
    std::string j[6];
    const char* names[6] = {"hip_flexion", "hip_abduction", "hip_rotation", "knee_flexion", "ankle_flexion",
                            "ankle_inversion"};
    for (int i = 0; i < 6; ++i) {
      const auto& [joint, sign] = roles.joint(chain, names[i], who);
      if (sign < 0)
        throw gambol::ConfigError(roles.file.string() + ": role 'chains." + chain + "." + names[i] +
                                  "' has sign -: the C++ balance has only the full law (the gambol humanoid's "
                                  "leg layout); use the Python balance (strategy ankle)");
      j[i] = joint;
    }
    return {side, roles.body(side + "_thigh", who), roles.body(side + "_shin", who), roles.body(side + "_foot", who),
            j[0], j[1], j[2], j[3], j[4], j[5]};
  }

  static LegNames humanoid(const std::string& side) {
    std::string cap = side;
    cap[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(cap[0])));
    return {side,         cap + "Thigh",       cap + "Shin",        cap + "Foot",          side + "_hip_y",
            side + "_hip_x", side + "_hip_z", side + "_knee",     side + "_ankle_y",     side + "_ankle_x"};
  }
};

struct LegModel {
  LegNames names;
  Vec3 hip{};       // hip joint centre in the pelvis frame (m)
  double l1 = 0.0;  // hip -> knee (m)
  double l2 = 0.0;  // knee -> ankle (m)

  double sx() const { return names.side == "right" ? -1.0 : 1.0; }

  static LegModel from_state(const StateView& view, const LegNames& names, const std::string& pelvis) {
    LegModel leg;
    leg.names = names;
    const Mat3& Rp = view.rot(pelvis);
    leg.hip = mul_t(Rp, view.pos(names.thigh) - view.pos(pelvis));
    leg.l1 = norm(view.pos(names.shin) - view.pos(names.thigh));
    leg.l2 = norm(view.pos(names.foot) - view.pos(names.shin));
    return leg;
  }

  Mat3 hip_rot(double hy, double hx, double hz = 0.0) const {
    const double s = sx();
    return mul(mul(rot_y(-hy), rot_x(s * hx)), rot_z(s * hz));
  }

  /// (hip_y, hip_x, knee) that put the ankle at `ankle_pelvis` (pelvis frame), hip_z = 0; the hip-ankle
  /// distance is clamped to [min_length, max_extension * (l1 + l2)] so the knee never locks.
  std::tuple<double, double, double> solve(const Vec3& ankle_pelvis, double max_extension = 0.995,
                                           double min_length = 0.35) const {
    Vec3 d = ankle_pelvis - hip;
    const double length = norm(d);
    const double lo = pymax(min_length, std::abs(l1 - l2) + 1e-3);
    const double hi = max_extension * (l1 + l2);
    const double target = pymin(pymax(length, lo), hi);
    if (length < 1e-9) d = {0.0, 0.0, -target};
    else d = d * (target / length);
    const double ck = (target * target - std::pow(l1, 2.0) - std::pow(l2, 2.0)) / (2.0 * l1 * l2);
    const double kn = std::acos(pymax(-1.0, pymin(1.0, ck)));
    const double reach = l1 + l2 * std::cos(kn);
    const double vx = -l2 * std::sin(kn);
    const double sb = pymax(-1.0, pymin(1.0, d[1] / reach));
    const double b = std::asin(sb);
    const double cb = std::cos(b);
    double a = std::atan2(d[0], d[2]) - std::atan2(vx, -cb * reach);
    a = pymod(a + kPi, 2.0 * kPi) - kPi;
    return {-a, sx() * b, kn};
  }

  /// (ankle_y, ankle_x) that make the sole normal point straight up in the world.
  std::pair<double, double> flat_ankle(const Mat3& R_pelvis_world, double hy, double hx, double hz, double kn) const {
    const Vec3 n_w{0.0, 0.0, 1.0};
    const Mat3 R_shin = mul(mul(R_pelvis_world, hip_rot(hy, hx, hz)), rot_y(kn));
    const Vec3 n = mul_t(R_shin, n_w);
    const double beta = -std::asin(pymax(-1.0, pymin(1.0, n[1])));
    const double alpha = std::atan2(n[0], n[2]);
    const double sa = -sx();
    return {-alpha, sa * beta};
  }
};

}  // namespace balance
