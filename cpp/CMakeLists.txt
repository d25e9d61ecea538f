# gambol C++: header-only codec + node runtime, node executables, tests.
#
#   cmake -S cpp -B cpp/build -DCMAKE_BUILD_TYPE=Release && cmake --build cpp/build -j2 && ctest --test-dir cpp/build
#
# Node executables land in cpp/build/bin/. A new node is one file: cpp/nodes/NAME.cpp becomes the
# executable gambol_NAME (or a folder cpp/nodes/NAME/ with several .cpp files). See docs/cpp.md.
cmake_minimum_required(VERSION 3.19)
project(gambol_cpp LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

get_filename_component(GAMBOL_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
set(GAMBOL_SCHEMA "${GAMBOL_ROOT}/messages/schema.yaml")
set(GAMBOL_VECTORS "${GAMBOL_ROOT}/messages/vectors")
set(GAMBOL_GEN_DIR "${CMAKE_CURRENT_BINARY_DIR}/generated")
set(GAMBOL_BIN_DIR "${CMAKE_CURRENT_BINARY_DIR}/bin")

# --- dependencies (Debian: libzmq3-dev cppzmq-dev libmsgpack-cxx-dev nlohmann-json3-dev libgtest-dev) ---
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
find_path(CPPZMQ_INCLUDE_DIR zmq.hpp)
find_path(MSGPACK_INCLUDE_DIR msgpack.hpp)
find_package(nlohmann_json 3.9 CONFIG REQUIRED)
foreach(dep CPPZMQ_INCLUDE_DIR MSGPACK_INCLUDE_DIR)
  if(NOT ${dep})
    message(FATAL_ERROR "${dep} not found: apt-get install cppzmq-dev libmsgpack-cxx-dev (see docs/cpp.md)")
  endif()
endforeach()

# The message types are generated from the one schema by a Python script (needs PyYAML).
if(NOT GAMBOL_PYTHON)
  find_program(GAMBOL_PYTHON NAMES python3 python REQUIRED)
endif()
execute_process(COMMAND "${GAMBOL_PYTHON}" -c "import yaml" RESULT_VARIABLE _gambol_yaml_rc OUTPUT_QUIET ERROR_QUIET)
if(NOT _gambol_yaml_rc EQUAL 0)
  message(FATAL_ERROR "${GAMBOL_PYTHON} cannot import yaml: install PyYAML (apt-get install python3-yaml) "
                      "or pass -DGAMBOL_PYTHON=/path/to/python3")
endif()

set(GAMBOL_MESSAGES_HPP "${GAMBOL_GEN_DIR}/gambol/messages.hpp")
add_custom_command(
  OUTPUT "${GAMBOL_MESSAGES_HPP}"
  COMMAND "${GAMBOL_PYTHON}" "${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_messages.py" "${GAMBOL_SCHEMA}" "${GAMBOL_MESSAGES_HPP}"
  DEPENDS "${GAMBOL_SCHEMA}" "${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_messages.py"
  COMMENT "Generating gambol/messages.hpp from messages/schema.yaml"
  VERBATIM)
add_custom_target(gambol_messages DEPENDS "${GAMBOL_MESSAGES_HPP}")

# --- the header-only library: codec + node runtime ---
add_library(gambol INTERFACE)
add_library(gambol::gambol ALIAS gambol)
target_include_directories(gambol INTERFACE
  "${CMAKE_CURRENT_SOURCE_DIR}/include" "${GAMBOL_GEN_DIR}" "${CPPZMQ_INCLUDE_DIR}" "${MSGPACK_INCLUDE_DIR}")
target_compile_definitions(gambol INTERFACE MSGPACK_NO_BOOST MSGPACK_DEFAULT_API_VERSION=3)
target_link_libraries(gambol INTERFACE PkgConfig::ZMQ nlohmann_json::nlohmann_json)
target_compile_options(gambol INTERFACE -Wall -Wextra)
add_dependencies(gambol gambol_messages)

# gambol_add_params(TARGET SCHEMA STRUCT HEADER): generate HEADER (in the target's include path) with
# `struct STRUCT` from a controller's params schema, the YAML its Python twin reads (cpp/tools/gen_params.py):
# the params are written once, not once per language.
function(gambol_add_params target schema struct header)
  set(_out "${GAMBOL_GEN_DIR}/${target}/${header}")
  add_custom_command(
    OUTPUT "${_out}"
    COMMAND "${GAMBOL_PYTHON}" "${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_params.py" "${schema}" "${_out}" "${struct}"
    DEPENDS "${schema}" "${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_params.py"
    COMMENT "Generating ${header} from ${schema}"
    VERBATIM)
  add_custom_target(${target}_params DEPENDS "${_out}")
  add_dependencies(${target} ${target}_params)
  target_include_directories(${target} PRIVATE "${GAMBOL_GEN_DIR}/${target}")
endfunction()

# gambol_add_node(NAME SOURCES...): an executable in bin/ linked against the runtime.
function(gambol_add_node name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gambol::gambol)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${GAMBOL_BIN_DIR}")
endfunction()

# gambol_add_node_pair(NAME SOURCES...): a node compiled once (target NAME_objects, position-independent) and linked
# twice: the executable bin/NAME and its twin bin/NAME.so, which an in-process graph loads instead of starting the
# executable (include/gambol/link.h; docs/cpp.md "Loaded in process"; target NAME_linked). Only the link's
# functions are exported from the twin: a second node's copy of the runtime cannot bind to this one's.
function(gambol_add_node_pair name)
  add_library(${name}_objects OBJECT ${ARGN})
  target_link_libraries(${name}_objects PUBLIC gambol::gambol)
  set_target_properties(${name}_objects PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
                        VISIBILITY_INLINES_HIDDEN ON)
  add_executable(${name})
  target_link_libraries(${name} PRIVATE ${name}_objects)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${GAMBOL_BIN_DIR}")
  add_library(${name}_linked MODULE)
  target_link_libraries(${name}_linked PRIVATE ${name}_objects)
  set_target_properties(${name}_linked PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${GAMBOL_BIN_DIR}" OUTPUT_NAME "${name}"
                        PREFIX "" SUFFIX ".so")
endfunction()

# Every cpp/nodes/NAME.cpp (or cpp/nodes/NAME/*.cpp) is the node executable gambol_NAME.
file(GLOB _gambol_node_entries CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/nodes/*")
foreach(entry ${_gambol_node_entries})
  get_filename_component(_name "${entry}" NAME_WE)
  if(IS_DIRECTORY "${entry}")
    file(GLOB _srcs CONFIGURE_DEPENDS "${entry}/*.cpp")
    if(_srcs)
      gambol_add_node_pair(gambol_${_name} ${_srcs})
      target_include_directories(gambol_${_name}_objects PRIVATE "${entry}")
      # A node folder may add its own dependencies (e.g. yaml-cpp) in node.cmake, for target GAMBOL_NODE_TARGET
      # (the objects: the executable and its twin both link what it links).
      if(EXISTS "${entry}/node.cmake")
        set(GAMBOL_NODE_TARGET gambol_${_name}_objects)
        include("${entry}/node.cmake")
      endif()
    endif()
  elseif(entry MATCHES "\\.cpp$")
    gambol_add_node_pair(gambol_${_name} "${entry}")
  endif()
endforeach()

# Codec tool: decode / re-encode payloads from stdin (the pytest interop tests use it), codec timings.
gambol_add_node(gambol_msgtool tools/msgtool.cpp)

# --- tests ---
include(CTest)
if(BUILD_TESTING)
  find_package(GTest)
  if(GTest_FOUND)
    include(GoogleTest)
    add_executable(gambol_cpp_tests tests/test_codec.cpp tests/test_runtime.cpp)
    target_link_libraries(gambol_cpp_tests PRIVATE gambol::gambol GTest::gtest_main)
    target_compile_definitions(gambol_cpp_tests PRIVATE GAMBOL_VECTORS_DIR="${GAMBOL_VECTORS}")
    set_target_properties(gambol_cpp_tests PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${GAMBOL_BIN_DIR}")
    gtest_discover_tests(gambol_cpp_tests DISCOVERY_MODE PRE_TEST)
  else()
    message(WARNING "GoogleTest not found (apt-get install libgtest-dev): C++ tests are not built")
  endif()
endif()
