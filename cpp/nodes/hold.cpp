// gambol_hold: hold the joints it claims at fixed angles on the reactive layer.
//
// The smallest useful C++ controller: it shows the shape of one (params -> claimed joints in
// on_configure, a target per state in update) and lets a graph run a C++ node today, e.g. to keep
// the arms still while Python layers drive the legs.
#include "gambol/reactive.hpp"

#include <cmath>

namespace {

class Hold : public gambol::ReactiveController {
 public:
  Hold() : ReactiveController("Hold the claimed joints at fixed angles (reactive layer).") {
    param("joints", joints_, "joints to hold (the joints this node claims)");
    param("angles_deg", angles_deg_, "target angle per joint, degrees, in the order of joints");
    param("ks", ks_, "per-joint gain multiplier ks_joint (empty: the character's default)");
    param("kd", kd_, "per-joint damping kd (empty: the character's default)");
    param("pose_gain", pose_gain_, "ks_pose: scales every gain of this pose", gambol::at_least(0.0));
    param("blend", blend_, "seconds to blend from the current target to the held angles", gambol::at_least(0.0));
    param("expiry", expiry_, "seconds after a state when its targets lapse unless renewed; 0 = never", gambol::at_least(0.0));
  }

 protected:
  void on_configure() override {
    auto same_length = [&](const std::vector<double>& v, const char* name, bool may_be_empty) {
      if (v.size() != joints_.size() && !(may_be_empty && v.empty()))
        throw gambol::ParamError(std::string("param '") + name + "': " + std::to_string(v.size()) +
                                 " values for " + std::to_string(joints_.size()) + " joints");
    };
    same_length(angles_deg_, "angles_deg", false);
    same_length(ks_, "ks", true);
    same_length(kd_, "kd", true);
    q_.clear();
    for (double deg : angles_deg_) q_.push_back(deg * M_PI / 180.0);
    claim_joints(joints_);
  }

  gambol::msg::PoseTarget update(const gambol::msg::State&) override {
    gambol::msg::PoseTarget t;
    t.joints = joints_;
    t.q = q_;
    t.ks = ks_;
    t.kd = kd_;
    t.pose_gain = pose_gain_;
    t.blend = blend_;
    t.expiry = expiry_;
    t.pose = "hold";
    return t;
  }

 private:
  std::vector<std::string> joints_;
  std::vector<double> angles_deg_, ks_, kd_, q_;
  double pose_gain_ = 1.0;
  double blend_ = 0.0;
  double expiry_ = 0.5;
};

}  // namespace

GAMBOL_NODE_MAIN(Hold)
