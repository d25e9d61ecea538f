# The smallest graph: a talker and a listener. `gambol launch chatter --duration 0` runs until Ctrl-C.
name: chatter
description: The smallest graph, a talker and a listener node (no physics); runs until Ctrl-C with --duration 0.
nodes:
  - id: talker
    node: talker
    ends_graph: true  # the graph ends when the talker is done
    params: {rate: 50, count: 100}
  - id: listener
    node: listener
    params: {log_every: 25}
