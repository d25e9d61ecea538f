# The opt-in stepping set of the balance controller (docs/reactive.md section 8): early side steps, steps
# at 0.05 m outside the support, 0.2 m between the feet at least, landings 0.05 m outside the capture point
# sideways, the rear foot steps up out of a split stance (at the early margin), up to 8 steps, and a foot
# reaching back behind a body moving backward gets the pelvis pitched forward (the reach lean). Include it in
# a launch file (`params_files: [params/stepping.yaml]`, docs/batch.md) or run the push bench with it:
# `gambol bench push --params launch/params/stepping.yaml`. Not the default: with it as the fall
# chain's balance stage the get-up after a 500 N +x+y fall starts later (section 8).
balance:
  side_step: true
  early_speed: 0.3
  early_margin: -0.05
  step_margin: 0.05
  rear_step: true
  max_steps: 8
  settle_time: 0.05
  swing_time: 0.3
  max_step: 0.65
  max_width: 0.8
  min_width: 0.2
  land_outside: 0.05
  max_step_back: 0.55
  reach_lean_deg: 20.0
  reach_lean_from: 0.15
