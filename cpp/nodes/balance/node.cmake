# gambol_balance reads the character's joint gains from its character.yaml (as gambol/reactive/character.py
# does): yaml-cpp (Debian: libyaml-cpp-dev).
find_package(yaml-cpp REQUIRED)
if(TARGET yaml-cpp::yaml-cpp)
  target_link_libraries(${GAMBOL_NODE_TARGET} PRIVATE yaml-cpp::yaml-cpp)
else()
  target_link_libraries(${GAMBOL_NODE_TARGET} PRIVATE yaml-cpp)
endif()
