cmake_minimum_required(VERSION 3.25)
project(granrheo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Determinism (SPEC.md, "Determinism"): the same job must give the same bits on every
# worker running this build, so floating-point contraction and the target ISA are fixed
# here, never taken from the machine (no -march=native, no -ffast-math).
add_compile_options(-Wall -Wextra -ffp-contract=off -fno-fast-math)

option(GRANRHEO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(GRANRHEO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
# ThreadSanitizer (scripts/test.sh's tsan stage): the server's, worker's and CLI's threads.
# It cannot share a binary with AddressSanitizer, hence a build folder of its own.
option(GRANRHEO_TSAN "Build with ThreadSanitizer" OFF)
if(GRANRHEO_TSAN AND GRANRHEO_SANITIZE)
  message(FATAL_ERROR "GRANRHEO_TSAN and GRANRHEO_SANITIZE cannot both be ON: ThreadSanitizer "
                      "and AddressSanitizer do not combine; configure a separate build folder for each")
endif()
if(GRANRHEO_TSAN)
  # -g1: line tables, so that a report names files and lines.
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=thread)
  # The engine's target_clones (engine/src/dynamics_loops.h) become ifunc resolvers, which the
  # loader runs before TSan's runtime starts; GCC 12 instruments them, so every program linking
  # the engine would crash at load. Without GRANRHEO_HAVE_AVX2_KERNEL (engine/CMakeLists.txt
  # defines it; -U comes after it on the command line) the engine has no clones and runs its
  # scalar loops, which give the same bits (SPEC.md "Determinism").
  add_compile_options(-UGRANRHEO_HAVE_AVX2_KERNEL)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(GTest REQUIRED)
# `granrheo dashboard`'s HTTP server (Debian: libcpp-httplib-dev, found through pkg-config).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# Sweep files (`granrheo submit --file`, `status --format yaml`; Debian: libyaml-cpp-dev).
pkg_check_modules(YAMLCPP REQUIRED IMPORTED_TARGET yaml-cpp)

enable_testing()

# Include boundaries: a target can include "<dir>/x.h" only for the folders it is given here
# (or gets from a library it links), never the whole project. Each `path` (a project folder or
# file, "server", "engine/src", "client/table.h") is linked into a root folder of the target's
# own, and that root is the include directory, so that an engine test cannot include a server
# header without linking the server.
function(granrheo_include_paths target scope)
  set(root ${PROJECT_BINARY_DIR}/include-roots/${target})
  foreach(path ${ARGN})
    get_filename_component(parent ${root}/${path} DIRECTORY)
    file(MAKE_DIRECTORY ${parent})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${path} ${root}/${path} SYMBOLIC)
  endforeach()
  target_include_directories(${target} ${scope} ${root})
endfunction()

# One helper per kind of target, so that a new test is one line:
#   granrheo_add_test(NAME SOURCES a.cc b.cc LIBS lib1 lib2 [LABELS slow] [INCLUDES engine/src])
# A test includes the headers of what it links, tests/ (its helpers), and INCLUDES.
function(granrheo_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS;INCLUDES" ${ARGN})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main Threads::Threads)
  granrheo_include_paths(${name} PRIVATE tests ${T_INCLUDES})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${T_TIMEOUT})
  # Labels are set by a script that ctest runs after the discovered tests' own: passed through
  # gtest_discover_tests' PROPERTIES, a list of two labels flattens into "LABELS a b", which
  # keeps only the first label (and makes the second a property name).
  if(T_LABELS)
    set(labels_script "${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake")
    file(WRITE "${labels_script}"
         "if(${name}_TESTS)\n"
         "  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${T_LABELS}\")\n"
         "endif()\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${labels_script}")
  endif()
endfunction()

#   granrheo_add_binary(NAME SOURCES a.cc LIBS lib1 [INCLUDES client])
function(granrheo_add_binary name)
  cmake_parse_arguments(B "" "" "SOURCES;LIBS;INCLUDES" ${ARGN})
  add_executable(${name} ${B_SOURCES})
  target_link_libraries(${name} PRIVATE ${B_LIBS} Threads::Threads)
  if(B_INCLUDES)
    granrheo_include_paths(${name} PRIVATE ${B_INCLUDES})
  endif()
endfunction()

include(GoogleTest)

add_subdirectory(contract)
add_subdirectory(engine)
add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(worker)
add_subdirectory(client)
add_subdirectory(bench)
add_subdirectory(tests)
