cmake_minimum_required(VERSION 3.25)
project(bondgraph VERSION 0.1.0 DESCRIPTION "Bond-graph modelling, causality and simulation" LANGUAGES CXX)

option(BONDGRAPH_WERROR "Treat compiler warnings as errors" OFF)
option(BONDGRAPH_BUILD_TESTS "Build the doctest suite and register it with ctest" ON)
option(BONDGRAPH_BUILD_BENCHMARKS "Build the Google Benchmark programs (never run by ctest)" ON)
option(BONDGRAPH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(BONDGRAPH_FUZZ "Build the libFuzzer targets (clang only)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# Every dependency comes from the system (Debian 12 packages; see tools/setup.sh).
find_package(Boost 1.74 REQUIRED)  # Boost.Graph is header-only for what we use
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(pegtl 3.2 REQUIRED)
find_package(SUNDIALS 6.4 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)

# Warnings apply to the project's own targets only, through this interface target.
add_library(bondgraph_warnings INTERFACE)
target_compile_options(bondgraph_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                                                    -Wno-sign-conversion -Wnon-virtual-dtor)
if(BONDGRAPH_WERROR)
  target_compile_options(bondgraph_warnings INTERFACE -Werror)
endif()
if(BONDGRAPH_SANITIZE)
  # The libraries, bgsim and the fuzz targets are instrumented. A target with the property
  # BONDGRAPH_UNINSTRUMENTED (the doctest suite: its own code is test code) is linked with the
  # sanitizers' runtime and calls the instrumented libraries, but is not instrumented itself,
  # which halves the sanitized build's largest part. UBSan's object-size check is left out: ASan
  # finds every access it would, and with it the parser's largest batch took 150 s against 124.
  target_compile_options(bondgraph_warnings INTERFACE
    $<$<NOT:$<BOOL:$<TARGET_PROPERTY:BONDGRAPH_UNINSTRUMENTED>>>:-fsanitize=address,undefined
    -fno-sanitize=object-size -fno-sanitize-recover=all> -fno-omit-frame-pointer)
  target_link_options(bondgraph_warnings INTERFACE -fsanitize=address,undefined)
endif()
if(BONDGRAPH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "BONDGRAPH_FUZZ needs clang (libFuzzer)")
  endif()
endif()
# Coverage for libFuzzer in the two libraries the fuzz targets exercise (they link the fuzzer
# themselves); the tests and tools are not fuzzed, and instrumenting them costs build time.
add_library(bondgraph_fuzz_coverage INTERFACE)
if(BONDGRAPH_FUZZ)
  target_compile_options(bondgraph_fuzz_coverage INTERFACE -fsanitize=fuzzer-no-link)
endif()

add_subdirectory(libbondgraph)
add_subdirectory(parser)
add_subdirectory(tools)

if(BONDGRAPH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
