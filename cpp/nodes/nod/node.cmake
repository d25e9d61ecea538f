# The params of gambol_nod come from the Python controller's schema (gambol/examples/nod.params.yaml).
gambol_add_params(${GAMBOL_NODE_TARGET} "${GAMBOL_ROOT}/gambol/examples/nod.params.yaml" NodParams nod_params.hpp)
