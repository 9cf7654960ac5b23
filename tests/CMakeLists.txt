find_package(doctest 2.4 REQUIRED)
include(doctest)

add_executable(core_tests
  main.cpp
  core/beam_test.cpp
  core/bond_graph_test.cpp
  core/causality_test.cpp
  core/comfort_test.cpp
  core/compiled_test.cpp
  core/diagram_test.cpp
  core/equations_test.cpp
  core/export_test.cpp
  core/expression_test.cpp
  core/road_test.cpp
  core/simulation_test.cpp
  core/analysis_test.cpp
  core/truck_test.cpp
  parser/parser_test.cpp
  parser/table_test.cpp
  parser/loop_test.cpp
  truck/study_test.cpp
)
target_include_directories(core_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(core_tests PRIVATE bondgraph::bondgraph bondgraph::parser bgsim_commands doctest::doctest bondgraph_warnings)
target_compile_definitions(core_tests PRIVATE BONDGRAPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The C export is compiled by a test with the system's C compiler, as a user would.
find_program(BONDGRAPH_CC NAMES cc gcc clang REQUIRED)
target_compile_definitions(core_tests PRIVATE BONDGRAPH_CC="${BONDGRAPH_CC}")
target_link_libraries(core_tests PRIVATE nlohmann_json::nlohmann_json)
doctest_discover_tests(core_tests)

# The installed package must work for a consumer: install into the build tree, then configure,
# build and run tests/consumer against it with find_package(bondgraph CONFIG REQUIRED).
add_test(NAME install.consumer
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer
    -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
    -DSANITIZE=${BONDGRAPH_SANITIZE}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(install.consumer PROPERTIES TIMEOUT 300)

add_test(NAME bgsim.check_examples
  COMMAND sh -c "for f in '${PROJECT_SOURCE_DIR}'/models/examples/*.bg; do '$<TARGET_FILE:bgsim>' check \"$f\" || exit 1; done")
add_test(NAME bgsim.check_fails COMMAND bgsim check ${CMAKE_CURRENT_SOURCE_DIR}/parser/fail/causality_conflict.bg)
set_tests_properties(bgsim.check_fails PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.equations_json COMMAND bgsim equations ${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg --format json)
set_tests_properties(bgsim.equations_json PROPERTIES PASS_REGULAR_EXPRESSION "\"format\": \"bondgraph-equations\"")
# A real Graphviz run: the SVG exists and is an SVG.
add_test(NAME bgsim.draw_svg
  COMMAND sh -c "rm -f qcar.svg && '$<TARGET_FILE:bgsim>' draw '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' -o qcar.svg && grep -q '<svg' qcar.svg"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.road_profile COMMAND bgsim road --class B --length 100 --dx 1)
set_tests_properties(bgsim.road_profile PROPERTIES PASS_REGULAR_EXPRESSION "^x,h\n0,")
add_test(NAME bgsim.road_bad_class COMMAND bgsim road --class Z)
set_tests_properties(bgsim.road_bad_class PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.simulate_failure_exit_3
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/blowup.bg' -o blowup.csv; rc=$?; test $rc -eq 3 && grep -q '^0.4' blowup.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.demo COMMAND bgsim demo quarter-car)
set_tests_properties(bgsim.demo PROPERTIES PASS_REGULAR_EXPRESSION "causality: integral; 4 state")
add_test(NAME bgsim.command_help COMMAND bgsim simulate --help)
set_tests_properties(bgsim.command_help PROPERTIES PASS_REGULAR_EXPRESSION "^usage: bgsim simulate MODEL")
set_tests_properties(bgsim.command_help PROPERTIES FAIL_REGULAR_EXPRESSION "road \\[--class")
add_test(NAME bgsim.help_unknown COMMAND bgsim help frobnicate)
set_tests_properties(bgsim.help_unknown PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.bad_command COMMAND bgsim frobnicate)
set_tests_properties(bgsim.bad_command PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.bad_format COMMAND bgsim demo --format pdf)
set_tests_properties(bgsim.bad_format PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.demo_latex COMMAND bgsim demo --format latex)
set_tests_properties(bgsim.demo_latex PROPERTIES PASS_REGULAR_EXPRESSION "begin\\{align\\}")
# The exported C of the quarter car compiles as a user would compile it.
add_test(NAME bgsim.demo_c_compiles
  COMMAND sh -c "rm -rf out && mkdir out && '$<TARGET_FILE:bgsim>' demo --format c -o out/qcar.c && '${BONDGRAPH_CC}' -std=c99 -Wall -Wextra -Werror -c out/qcar.c -o out/qcar.o"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# The truck: the committed model is what its spec generates; the analysis commands and the study.
add_test(NAME truck.paper_bg_fresh
  COMMAND bgsim beam ${PROJECT_SOURCE_DIR}/models/truck/paper.json -o ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --check --quiet)
add_test(NAME truck.bad_spec COMMAND bgsim beam ${CMAKE_CURRENT_SOURCE_DIR}/truck/bad-spec.json)
set_tests_properties(truck.bad_spec PROPERTIES
  PASS_REGULAR_EXPRESSION "bad-spec.json: beam: unknown key 'lenght'; did you mean 'length'\\?")
add_test(NAME truck.modes_json COMMAND bgsim modes ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --json)
set_tests_properties(truck.modes_json PROPERTIES
  PASS_REGULAR_EXPRESSION "\"modes\": \\[\n    {\n      \"frequency_hz\": [0-9.e+-]+,\n      \"damped_frequency_hz\"")
add_test(NAME truck.rms_json
  COMMAND bgsim rms ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --class A --speed 100km/h --output cg.acc --weighting wk --json)
set_tests_properties(truck.rms_json PROPERTIES PASS_REGULAR_EXPRESSION "\"rms\": {\n    \"cg.acc\": 0\\.[0-9]+")
add_test(NAME truck.rms_unknown_output COMMAND bgsim rms ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --output cg.accel)
set_tests_properties(truck.rms_unknown_output PROPERTIES PASS_REGULAR_EXPRESSION "did you mean 'cg.acc'")
add_test(NAME truck.response_plot
  COMMAND sh -c "rm -f bode.svg && '$<TARGET_FILE:bgsim>' response '${PROJECT_SOURCE_DIR}/models/truck/paper.bg' --input front_road --output cg.acc,cab.acc --points 50 --plot bode.svg -o bode.csv && grep -q '<svg' bode.svg && test $(wc -l < bode.csv) -eq 51"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME truck.mini_study
  COMMAND sh -c "rm -rf mini-study && '$<TARGET_FILE:bgsim>' study '${CMAKE_CURRENT_SOURCE_DIR}/truck/mini-study.json' -o mini-study --no-progress && test -s mini-study/report.md && test -s mini-study/rms_vs_speed.svg && test $(wc -l < mini-study/random_grid.csv) -eq 25 && ! ls mini-study.tmp* 2>/dev/null"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(truck.mini_study PROPERTIES TIMEOUT 300)

if(BONDGRAPH_FUZZ)
  add_subdirectory(fuzz)
endif()

if(BONDGRAPH_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
