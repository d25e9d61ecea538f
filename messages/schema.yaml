# gambol message schema: the one, language-neutral definition of every message on the bus.
#
# Wire format (see docs/protocol.md): a ZeroMQ multipart message [topic, payload], where payload is a
# msgpack map. Every payload carries the header fields `kind`, `seq`, `stamp`, `source`, then the
# fields of its kind. Field types:
#   int      msgpack integer (signed 64-bit range)
#   float    msgpack float (float64); an integer is accepted and widened
#   bool     msgpack bool
#   str      msgpack str (UTF-8)
#   f64s     msgpack bin holding little-endian float64 values (length a multiple of 8)
#   strs     msgpack array of str
#   ints     msgpack array of int
#   map      msgpack map with str keys and any values
#   maps     msgpack array of map
#   any      any msgpack value
# Checks on values (decoders refuse a message that breaks one, as malformed, naming the field):
#   finite: true     (float, f64s) every value is finite: NaN, +inf and -inf are refused
#   size: N          (f64s, ints, strs) exactly N values
#   size: NAME       as many values as the strs field NAME of the same kind has names
#   size: [K, NAME]  K values per name of NAME (body_pos: 3 per body)
#   multiple_of: K   a whole number of groups of K values (support: 2 per vertex)
#   An optional field whose default is empty may also be empty (a sender that does not fill it in). Sizes are
#   checked after every field's type, in schema order; no field has a size cap beyond the topic's max_bytes.
# A field with `default` is optional: a decoder fills in the default when it is absent. A field with
# no default is required. A payload with an unknown kind, a missing required field, a value of the
# wrong type, or a field its kind does not declare is rejected by the decoder, which names the topic
# and the field; the receiver counts it as dropped and keeps running.

version: 1

# Control layers of PoseTarget.layer, lowest priority first (docs/sim.md). The one list: the sim's arbitration,
# the sequence loader, State.layers and the C++ runtime (gambol::msg::kLayerNames) read it from here.
layers: [keyframe, script, reactive, interactive]

# The topic table (docs/protocol.md section 6): every well-known topic, the message kind it carries, its policy
# and its bounds. Python (gambol/codec.py topics(), used by bus.py, node.py, control.py) and C++ (generated
# gambol/messages.hpp, used by node.hpp) both read it; nothing else lists them.
#   kind       the message kind on this topic; a node's runtime drops (and counts as malformed) any other
#   policy     latest (a receiver keeps only the newest per publisher in a batch) | queued (every message, in order)
#   hwm        ZeroMQ high-water mark (messages) per connection carrying the topic: SNDHWM of the publisher,
#              RCVHWM of the subscriber. Bounds the memory a flood can take: hwm x max_bytes per connection.
#   max_bytes  largest payload accepted; a bigger one is dropped unread and counted (`oversize`). ZMQ_MAXMSGSIZE
#              of a subscriber's connection is the largest max_bytes of the topics it carries there.
#   burst      messages of this topic one publisher may have handled per realtime control tick; the rest of
#              that connection waits for the next tick (what ZeroMQ then drops at the high-water mark is
#              counted as a gap), so a flood cannot stall the sim's tick. Lockstep participants are exempt.
# A topic not in the table (tests, benches, user topics) is queued, any kind, with the `topic_defaults` bounds.
topic_defaults: {kind: "", policy: queued, hwm: 100000, max_bytes: 16777216, burst: 100000}
topics:
  state:     {kind: State,             policy: latest, hwm: 1000,   max_bytes: 4194304,  burst: 1000}
  targets:   {kind: PoseTarget,        policy: queued, hwm: 256,    max_bytes: 65536,    burst: 64}
  physics:   {kind: PhysicsCommand,    policy: queued, hwm: 256,    max_bytes: 65536,    burst: 64}
  attach:    {kind: Attach,            policy: queued, hwm: 256,    max_bytes: 16384,    burst: 64}
  commands:  {kind: ControllerCommand, policy: queued, hwm: 256,    max_bytes: 65536,    burst: 64}
  actions:   {kind: Action,            policy: queued, hwm: 1000,   max_bytes: 65536,    burst: 256}
  input/raw: {kind: InputRaw,          policy: latest, hwm: 1000,   max_bytes: 65536,    burst: 1000}
  events:    {kind: Event,             policy: queued, hwm: 10000,  max_bytes: 262144,   burst: 1000}
  _hb:       {kind: Heartbeat,         policy: queued, hwm: 256,    max_bytes: 65536,    burst: 256}
  _ack:      {kind: Ack,               policy: queued, hwm: 256,    max_bytes: 65536,    burst: 256}

# Several characters in one sim (docs/multi.md): these topics exist once per character, as `CHARACTER/TOPIC`
# (`red/state`, `blue/targets`), with the row of TOPIC. A node bound to a character (launch key `character:`)
# uses the plain names; its runtime puts them in its character's namespace on the wire. The others (events,
# _hb, _ack, _log) are global.
character_topics: [state, targets, physics, attach, commands, actions, input/raw]

header:
  kind: {type: str, doc: "message kind, one of the names below"}
  seq: {type: int, doc: "per (source, topic) sequence number, starting at 1, +1 per message"}
  stamp: {type: float, finite: true, doc: "simulation time in seconds when the message was made"}
  source: {type: str, doc: "id of the publishing node"}

kinds:
  State:
    doc: "Character and scene state, published by the simulation node every control tick."
    fields:
      tick: {type: int, doc: "control tick number, 0 at start"}
      time: {type: float, finite: true, doc: "simulation time in seconds"}
      joint_names: {type: strs, doc: "actuated joints, in the order of q, dq, target"}
      q: {type: f64s, finite: true, size: joint_names, doc: "joint angles (rad)"}
      dq: {type: f64s, finite: true, size: joint_names, doc: "joint velocities (rad/s)"}
      target: {type: f64s, default: "", finite: true, size: joint_names, doc: "applied (arbitrated, blended) target angle per joint (rad)"}
      owner: {type: ints, default: [], size: joint_names, doc: "per joint: index into `layers` of the layer driving it, -1 = hold"}
      layers: {type: strs, default: [], doc: "layer names, lowest priority first"}
      body_names: {type: strs, doc: "bodies, in the order of body_pos and body_quat"}
      body_pos: {type: f64s, finite: true, size: [3, body_names], doc: "world positions, 3 per body (m)"}
      body_quat: {type: f64s, finite: true, size: [4, body_names], doc: "world orientations, 4 per body (w, x, y, z)"}
      root_vel: {type: f64s, default: "", finite: true, size: 6, doc: "root linear (3) and angular (3) velocity, world frame"}
      com: {type: f64s, finite: true, size: 3, doc: "character centre of mass (3)"}
      com_vel: {type: f64s, finite: true, size: 3, doc: "centre-of-mass velocity (3)"}
      support: {type: f64s, default: "", finite: true, multiple_of: 2, doc: "support polygon in the ground plane, 2 per vertex (x, y), convex, CCW"}
      contacts: {type: maps, default: [], doc: "active contacts: {a: body, b: body, force: N (normal), pos: [x,y,z]}"}
      attachments: {type: maps, default: [], doc: "active attachments: {link, obj}"}
      modifiers: {type: map, default: {}, doc: "active physics modifiers by name, with their settings"}
      standing_height: {type: float, default: 0.0, finite: true, doc: "pelvis height when standing (m), for fall detection"}
      barrier: {type: map, default: {}, doc: "lockstep only: {node: {topic: seq}} published before this tick"}

  PoseTarget:
    doc: "Joint targets on one control layer. Joints not listed are left to lower layers."
    fields:
      layer: {type: str, doc: "one of `layers` above (lowest to highest priority)"}
      joints: {type: strs, doc: "joint names"}
      q: {type: f64s, doc: "target angle per joint (rad)"}
      ks: {type: f64s, default: "", doc: "per-joint gain multiplier ks_joint (empty: the character's default)"}
      kd: {type: f64s, default: "", doc: "per-joint damping kd (empty: the character's default)"}
      tau: {type: f64s, default: "", doc: "per-joint feed-forward torque (N m) added to the PD torque"}
      pose_gain: {type: float, default: 1.0, doc: "ks_pose of paper eq. 3"}
      blend: {type: float, default: 0.0, doc: "seconds to blend from the current target to this one"}
      expiry: {type: float, default: 0.5, doc: "seconds after `stamp` when these targets lapse unless renewed; 0 = never"}
      pose: {type: str, default: "", doc: "name of the pose, for events and overlays"}
      release: {type: bool, default: false, doc: "true: the layer gives these joints back now (blend applies)"}

  PhysicsCommand:
    doc: "Change the rules of physics at run time (paper section 4)."
    fields:
      op: {type: str, doc: "planar | axis_scale | cut_forces | geometry | gravity | mass_scale | push | reset"}
      body: {type: str, default: "", doc: "body the command applies to, where it applies to one"}
      args: {type: map, default: {}, doc: "op-specific settings; see docs/physics.md"}

  Attach:
    doc: "Dynamic attachment between a link of the character and an object (a weld constraint)."
    fields:
      op: {type: str, doc: "attach | detach"}
      link: {type: str, doc: "character body, e.g. RightHand"}
      obj: {type: str, doc: "scene body, e.g. Ball"}

  ControllerCommand:
    doc: "Select, activate or deactivate a controller, pose, sequence or mode."
    fields:
      target: {type: str, doc: "who should act: a node id, or * for all"}
      op: {type: str, doc: "select | activate | deactivate | toggle | mode | command"}
      name: {type: str, default: "", doc: "controller, sequence, pose or mode name"}
      args: {type: map, default: {}}

  InputRaw:
    doc: "Raw state of one input device."
    fields:
      device: {type: str, doc: "device name as the OS reports it"}
      device_id: {type: int, doc: "instance id, stable while plugged in"}
      backend: {type: str, doc: "sdl | hid | keyboard | replay"}
      connected: {type: bool}
      axes: {type: f64s, doc: "axis values in [-1, 1] after deadzone and curve"}
      buttons: {type: ints, doc: "button states, 0 or 1"}
      hats: {type: ints, default: [], doc: "hat values, 2 per hat (x, y)"}
      names: {type: strs, default: [], doc: "standard names of axes then buttons, where known"}

  Action:
    doc: "A mapped input action."
    fields:
      name: {type: str, doc: "action name from the mapping file, e.g. select_pose"}
      value: {type: float, default: 1.0, doc: "1/0 for buttons, [-1, 1] for axes"}
      args: {type: map, default: {}, doc: "action arguments from the mapping, e.g. {pose: Punch}"}
      device_id: {type: int, default: -1}

  Event:
    doc: "Something happened. Kinds at least: pose, contact_begin, contact_end, attach, detach, physics, controller, sensor, node, fall, error, score, layer, input, transition."
    fields:
      event: {type: str, doc: "event kind"}
      t: {type: float, doc: "simulation time"}
      data: {type: map, default: {}, doc: "kind-specific fields, merged into the report entry"}

  Heartbeat:
    doc: "Liveness and counters of a node, published about 5 times a second on topic _hb."
    fields:
      node: {type: str}
      pid: {type: int}
      status: {type: str, doc: "configuring | active | inactive | finalizing | error"}
      topics: {type: map, default: {}, doc: "{topic: {published, received, dropped}}"}

  Ack:
    doc: "Lockstep: this node has finished its work for a control tick (topic _ack)."
    fields:
      tick: {type: int}
      published: {type: map, default: {}, doc: "{topic: last seq} this node published before the ack"}

  Ping:
    doc: "Benchmarks and tests: an opaque payload to echo."
    fields:
      n: {type: int}
      data: {type: f64s, default: ""}
