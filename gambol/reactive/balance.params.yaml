# The params of the balance controller (node `balance`, docs/controllers.md): read by
# gambol/reactive/balance.py (params_from_yaml) and, at build time, turned into
# cpp/build/generated/gambol_balance/balance_params.hpp by cpp/tools/gen_params.py for its C++ port
# (cpp/nodes/balance/). One file, two languages: edit the params here, nowhere else.
params:
  # character
  character: {type: str, default: "humanoid",
    doc: "character (name or character.yaml): its roles name the bodies and joints, its joint gains are
      scaled"}
  pelvis: {type: str, default: "", doc: "pelvis body (default: the character's `pelvis` role)"}
  strategy: {type: str, default: "auto", choices: ["auto", "full", "ankle"],
    doc: "full (analytic leg IK, steps: the gambol humanoid's leg layout), ankle (COM feedback through the leg
      roles, any humanoid: gambol.reactive.ankle) or auto (full when every leg role keeps the model's
      sign, else ankle)"}
  ankle_kp: {type: float, default: 1.5, min: 0.0, doc: "ankle strategy: correction per metre of COM error (rad/m)"}
  ankle_kd: {type: float, default: 0.4, min: 0.0, doc: "ankle strategy: correction per m/s of COM velocity (rad s/m)"}
  ankle_max_deg: {type: float, default: 15.0, min: 0.0, doc: "ankle strategy: limit of the correction (deg)"}
  ankle_hip_share: {type: float, default: 0.0, doc: "ankle strategy: hip flexion per rad of ankle correction (1)"}
  ankle_roll: {type: float, default: 0.0, doc: "ankle strategy: ankle inversion per rad of lateral correction (1)"}
  sole_center: {type: list, default: [0.05, 0.0, -0.08], doc: "sole centre in the foot frame (m)"}
  toe_length: {type: float, default: 0.19, min: 0.05,
    doc: "ankle to toe tip (m), for heel rise when a leg is out of reach"}
  sole_half: {type: list, default: [0.12, 0.05], doc: "sole half length, half width (m)"}
  posture: {type: dict, default: {"waist_y": 0.0, "waist_x": 0.0, "waist_z": 0.0},
    doc: "targets (deg) of claimed non-leg joints"}
  # ankle strategy
  pelvis_height: {type: float, default: 0.963, min: 0.5, max: 1.05,
    doc: "pelvis height target as a fraction of standing_height"}
  com_offset: {type: list, default: [0.0, 0.0],
    doc: "COM set-point relative to the support centre, heading frame (m)"}
  kp_com: {type: float, default: 2.5, min: 0.0, doc: "pelvis shift per metre of COM error (1)"}
  max_shift: {type: float, default: 0.16, min: 0.0, doc: "limit of that pelvis shift (m)"}
  kd_com: {type: float, default: 0.8, min: 0.0, doc: "pelvis shift per m/s of COM velocity (s)"}
  # hip strategy
  hip_p: {type: float, default: 4.0, doc: "pelvis pitch/roll target per metre of COM error (rad/m)"}
  hip_d: {type: float, default: 0.6, doc: "pelvis pitch/roll target per m/s of COM velocity (rad s/m)"}
  hip_max_deg: {type: float, default: 30.0, min: 0.0, max: 60.0, doc: "limit of the hip-strategy pitch/roll (deg)"}
  hip_max_back_deg: {type: float, default: 10.0, min: 0.0, max: 60.0,
    doc: "limit of the hip-strategy backward lean (deg)"}
  hip_after_step: {type: float, default: 0.0, doc: "scale of the hip strategy once a step was taken (1)"}
  # stepping
  near_ground: {type: float, default: 0.03, doc: "a sole this close to the ground counts for the support centre (m)"}
  swing_kd: {type: float, default: 0.1, doc: "stance leg during a swing: pelvis shift per m/s of COM velocity (s)"}
  stepping: {type: bool, default: true, doc: "take a step when the capture point leaves the support"}
  step_margin: {type: float, default: 0.08, doc: "capture point this far outside the support triggers a step (m)"}
  first_step_margin: {type: float, default: 0.08,
    doc: "the same for the first step from quiet stance (m; negative: before the capture point leaves the
      support)"}
  side_step: {type: bool, default: false,
    doc: "early steps choose the foot by the COM's lateral velocity (the foot on the push side steps out) and
      may stand on a foot rolled within near_ground of the ground"}
  early_speed: {type: float, default: 100.0, min: 0.0,
    doc: "COM faster than this in quiet stance: the first step starts at early_margin instead (m/s)"}
  early_margin: {type: float, default: -0.05,
    doc: "first-step margin of a fast push (m; negative: before the capture point leaves the support)"}
  swing_time: {type: float, default: 0.35, min: 0.1, max: 2.0, doc: "swing duration (s)"}
  swing_gain: {type: float, default: 2.0, min: 0.1, doc: "stiffness multiplier of the swing leg's hip and knee (1)"}
  swing_height: {type: float, default: 0.1, min: 0.0, max: 0.3, doc: "foot clearance at mid-swing (m)"}
  step_bias: {type: float, default: 0.05, doc: "land this far beyond the capture point (m)"}
  step_gain: {type: float, default: 0.0, min: 0.0, max: 0.5,
    doc: "and farther by this much per m/s of COM speed, so a fast body is brought to rest, not carried on (s)"}
  max_step: {type: float, default: 0.55, min: 0.05, doc: "largest forward step from the stance sole (m)"}
  max_step_back: {type: float, default: 0.45, min: 0.05, doc: "largest backward step from the stance sole (m)"}
  max_width: {type: float, default: 0.45, min: 0.05, doc: "largest lateral distance between the soles (m)"}
  min_width: {type: float, default: 0.12, min: 0.0, doc: "smallest lateral distance between the feet (m)"}
  load_touchdown: {type: float, default: 0.0, min: 0.0, max: 1.0,
    doc: "end a swing early (from 0.3 of its time) once the swing foot carries more than this share of the feet's
      contact force: the body came down on it short of the target (0 = off)"}
  land_outside: {type: float, default: 0.0, min: 0.0, max: 0.3,
    doc: "land this far outside the predicted capture point, sideways in the heading frame, so the COM
      comes to rest between the feet and not over the new one (m; 0 = off)"}
  reach_lean_deg: {type: float, default: 0.0, min: 0.0, max: 40.0,
    doc: "a swing foot reaching behind a body that moves backward pitches the pelvis forward by up to this
      much, so the swing hip, extended at its limit, can reach the landing (deg; 0 = off)"}
  reach_lean_from: {type: float, default: 0.1, min: 0.0,
    doc: "the lean starts when the landing is this far behind the pelvis, heading frame (m)"}
  reach_lean_span: {type: float, default: 0.3, min: 0.01,
    doc: "and is full this much farther behind (m)"}
  close_distance: {type: float, default: 0.3, min: 0.0,
    doc: "feet farther apart than this (fore-aft, m) after a step: the rear foot steps up beside the front
      one"}
  close_width: {type: float, default: 0.32, min: 0.0,
    doc: "feet farther apart sideways than this after a step: closing step (m)"}
  close_speed: {type: float, default: 1.0, min: 0.0, doc: "closing step only when the COM is slower than this (m/s)"}
  rear_step: {type: bool, default: false,
    doc: "feet farther apart than close_distance / close_width: the next step is by the foot farther from the
      capture point (the rear foot steps up), not by the side the capture point went"}
  lunge_hold: {type: bool, default: false, doc: "in a lunge, hold the COM over the foot that caught it"}
  crossover: {type: bool, default: false,
    doc: "a step whose capture point lies beyond the stance foot crosses over in front of (or behind) it"}
  cross_trigger: {type: float, default: 0.0,
    doc: "crossover when the capture point is this far past the stance sole, away from the swing side (m)"}
  cross_ahead: {type: float, default: 0.15, min: 0.0, doc: "a crossover lands at least this far ahead of (or behind) the stance sole (m)"}
  cross_width: {type: float, default: 0.35, min: 0.0, doc: "a crossover lands at most this far past the stance sole sideways (m)"}
  stance_width: {type: float, default: 0.18, min: 0.05, doc: "lateral distance of the soles after a closing step (m)"}
  max_steps: {type: int, default: 4, min: 0, doc: "steps in a row before giving up"}
  settle_time: {type: float, default: 0.15, min: 0.0, doc: "double support after a step before the next one (s)"}
  rest_time: {type: float, default: 1.0, min: 0.0,
    doc: "s standing still (capture point inside, COM < 0.05 m/s) that resets the step count"}
  # lost balance
  lost_tilt_deg: {type: float, default: 50.0, doc: "pelvis tilt beyond which balance is lost (deg)"}
  lost_height: {type: float, default: 0.6, doc: "pelvis below this fraction of standing_height: lost"}
  lost_cp_distance: {type: float, default: 0.45,
    doc: "capture point this far outside the support with no step left (m)"}
  rearm_height: {type: float, default: 0.9, doc: "automatic re-activation: pelvis above this fraction of standing"}
