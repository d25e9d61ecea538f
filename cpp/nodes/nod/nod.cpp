// gambol_nod: the C++ port of gambol/examples/nod.py (docs/controllers.md): the head follows a sine.
// Its params are generated at build time from gambol/examples/nod.params.yaml (cpp/tools/gen_params.py).
#include "gambol/reactive.hpp"
#include "nod_params.hpp"

#include <cmath>
#include <optional>

namespace {

class Nod : public gambol::ReactiveController {
 public:
  Nod() : ReactiveController("Nods the head: neck_y = amplitude * sin(2 pi f t).", "nod", {"neck_y"}) {
    params_.declare([this](auto&&... a) { this->param(std::forward<decltype(a)>(a)...); });
  }

 protected:
  void on_controller_activate(std::optional<double>, const std::string&) override { t0_.reset(); }

  std::optional<gambol::Targets> update(const gambol::StateView& view) override {
    if (!t0_) t0_ = view.time;
    const double amp = params_.amplitude_deg * (M_PI / 180.0);   // as Python's math.radians rounds
    gambol::Targets t;
    for (const auto& j : claimed_joints())
      t.q.set(j, amp * std::sin(2.0 * M_PI * params_.frequency * (view.time - *t0_)));
    t.pose = "nod";
    return t;
  }

 private:
  NodParams params_;
  std::optional<double> t0_;
};

}  // namespace

GAMBOL_NODE_MAIN(Nod)
