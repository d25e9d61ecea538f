# The params of the Nod controller (docs/controllers.md): read by gambol/examples/nod.py and, at build time,
# turned into cpp/build/generated/nod_params.hpp by cpp/tools/gen_params.py. One file, two languages.
params:
  amplitude_deg: {type: float, default: 15.0, min: 0.0, max: 40.0, doc: "how far the head tilts each way (deg)"}
  frequency: {type: float, default: 0.5, min: 0.05, max: 3.0, doc: "nods per second (Hz)"}
