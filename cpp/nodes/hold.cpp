// gambol_hold: hold the joints it claims at fixed angles on the reactive layer.
//
// The smallest useful C++ controller on the one base (gambol::ReactiveController, cpp/include/gambol/
// reactive.hpp): params -> its claims in configure(), targets per state in update(). It lets a graph run a
// C++ node today, e.g. to keep the arms still while Python layers drive the legs. Its targets are
// latest-value (a late subscriber gets the current one at once).
#include "gambol/reactive.hpp"

#include <cmath>

namespace {

class Hold : public gambol::ReactiveController {
 public:
  Hold()
      : ReactiveController("Hold the claimed joints at fixed angles (reactive layer).", "hold", {},
                           gambol::Policy::Latest) {
    param("joints", joints_, "joints to hold (the joints this node claims)");
    param("angles_deg", angles_deg_, "target angle per joint, degrees, in the order of joints");
    param("ks", ks_, "per-joint gain multiplier ks_joint (empty: the character's default)");
    param("kd", kd_, "per-joint damping kd (empty: the character's default)");
    param("pose_gain", pose_gain_, "ks_pose: scales every gain of this pose", gambol::at_least(0.0));
    param("blend", blend_, "seconds to blend from the current target to the held angles", gambol::at_least(0.0));
  }

 protected:
  void configure() override {
    auto same_length = [&](const std::vector<double>& v, const char* name, bool may_be_empty) {
      if (v.size() != joints_.size() && !(may_be_empty && v.empty()))
        throw gambol::ParamError(std::string("param '") + name + "': " + std::to_string(v.size()) +
                                 " values for " + std::to_string(joints_.size()) + " joints");
    };
    same_length(angles_deg_, "angles_deg", false);
    same_length(ks_, "ks", true);
    same_length(kd_, "kd", true);
    set_default_claims(joints_);
  }

  std::optional<gambol::Targets> update(const gambol::StateView&) override {
    gambol::Targets t;
    for (std::size_t i = 0; i < joints_.size(); ++i) {
      t.q.set(joints_[i], angles_deg_[i] * M_PI / 180.0);
      if (!ks_.empty()) t.ks.set(joints_[i], ks_[i]);
      if (!kd_.empty()) t.kd.set(joints_[i], kd_[i]);
    }
    t.pose_gain = pose_gain_;
    t.blend = blend_;
    t.pose = "hold";
    return t;
  }

 private:
  std::vector<std::string> joints_;
  std::vector<double> angles_deg_, ks_, kd_;
  double pose_gain_ = 1.0;
  double blend_ = 0.0;
};

}  // namespace

GAMBOL_NODE_MAIN(Hold)
