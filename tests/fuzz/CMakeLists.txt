# The libFuzzer targets (clang, the asan preset), one executable each. targets.txt lists them with
# their dictionaries and seed folders; tools/fuzz.sh reads the same list for longer runs. ctest
# runs every target for a bounded time, each from a fresh corpus in the build tree. Inputs that
# once failed are replayed as regression tests: tests/parser/fuzz_regressions, and found/, what
# the targets found in the library (each <target>-<what>, the input as found; a find added
# before its fix fails fuzz.found.<target> until the fix lands).

# What CI can spend on fuzzing in all, shared evenly between the targets: the suite's time is
# bounded whatever their number (an old cache's value only shortens the runs).
set(BONDGRAPH_FUZZ_SECONDS 24 CACHE STRING "How long ctest fuzzes, all targets together [s]")

function(bondgraph_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name}
    PRIVATE BONDGRAPH_FUZZ_MODEL_DIR="${PROJECT_SOURCE_DIR}/tests/parser/fail")
  target_link_libraries(${name} PRIVATE bondgraph::parser bondgraph_warnings)
endfunction()

set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS targets.txt)
file(STRINGS targets.txt options REGEX "^options[ \t]")
string(REGEX REPLACE "^options[ \t]+" "" options "${options}")
file(STRINGS targets.txt lines REGEX "^[a-z_]+_fuzz[ \t]")
list(LENGTH lines count)
math(EXPR seconds "${BONDGRAPH_FUZZ_SECONDS} / ${count}")
if(seconds LESS 1)
  set(seconds 1)
endif()
foreach(line IN LISTS lines)
  string(REGEX REPLACE "[ \t]+" ";" fields "${line}")
  list(POP_FRONT fields target dict)
  bondgraph_fuzz_target(${target})
  set(seeds "")
  foreach(folder IN LISTS fields)
    string(APPEND seeds " '${PROJECT_SOURCE_DIR}/${folder}'")
  endforeach()
  string(REGEX REPLACE "_fuzz$" "" short ${target})
  add_test(NAME fuzz.${short}
    COMMAND sh -c "rm -rf corpus/${target} && mkdir -p corpus/${target} && '$<TARGET_FILE:${target}>' -max_total_time=${seconds} ${options} -print_final_stats=1 -artifact_prefix=${target}- '-dict=${CMAKE_CURRENT_SOURCE_DIR}/${dict}' corpus/${target}${seeds}"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(fuzz.${short} PROPERTIES TIMEOUT 300)
  file(GLOB found CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/found/${target}-*)
  if(found)
    add_test(NAME fuzz.found.${short} COMMAND ${target} ${found})
  endif()
endforeach()

# The CSV reader is internal to the parser (parser/src/csv.hpp).
target_include_directories(csv_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/parser/src)
# The linear target checks that the JSON export parses.
target_link_libraries(linear_fuzz PRIVATE nlohmann_json::nlohmann_json)
# The beam target reads a spec's Rayleigh-Ritz basis before the library does (its budget).
target_link_libraries(beam_fuzz PRIVATE nlohmann_json::nlohmann_json)
# The study file is bgsim's (tools/bgsim/study.hpp; the commands need a SweepRanks, as bgsim's
# own); its target copies the truck specs a study names into its scratch folder.
target_link_libraries(study_fuzz PRIVATE bgsim_ranks_local)
# The fuzzer steers by the coverage of the code it reaches: without it in the commands, it would
# be blind to load_study's own checks (and, linked first, their copy of the JSON parser would hide
# the library's). Only this build (BONDGRAPH_FUZZ) instruments them.
target_link_libraries(bgsim_commands PRIVATE bondgraph_fuzz_coverage)
target_compile_definitions(study_fuzz
  PRIVATE BONDGRAPH_TRUCK_MODELS="${PROJECT_SOURCE_DIR}/models/truck")

# Replays the regression inputs once each (no fuzzing): fast, and fails on any crash.
add_test(NAME fuzz.regressions
  COMMAND sh -c "'$<TARGET_FILE:parser_fuzz>' -runs=0 '${PROJECT_SOURCE_DIR}/tests/parser/fuzz_regressions' '${PROJECT_SOURCE_DIR}/models/truck'")
