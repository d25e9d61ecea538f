# gambol_balance reads the character's joint gains from its character.yaml (as gambol/reactive/character.py
# does): yaml-cpp (Debian: libyaml-cpp-dev).
find_package(yaml-cpp REQUIRED)
if(TARGET yaml-cpp::yaml-cpp)
  target_link_libraries(${GAMBOL_NODE_TARGET} PRIVATE yaml-cpp::yaml-cpp)
else()
  target_link_libraries(${GAMBOL_NODE_TARGET} PRIVATE yaml-cpp)
endif()
# Its params come from the Python controller's schema (gambol/reactive/balance.params.yaml): one file, two languages.
gambol_add_params(${GAMBOL_NODE_TARGET} "${GAMBOL_ROOT}/gambol/reactive/balance.params.yaml" BalanceParams balance_params.hpp)
