find_package(doctest 2.4 REQUIRED)
include(doctest)

add_executable(core_tests
  main.cpp
  core/beam_test.cpp
  core/bond_graph_test.cpp
  core/name_index_test.cpp
  core/causality_test.cpp
  core/comfort_test.cpp
  core/compiled_test.cpp
  core/dae_test.cpp
  core/dimensions_test.cpp
  core/diagram_test.cpp
  core/equations_test.cpp
  core/exact_linear_test.cpp
  core/export_test.cpp
  core/expression_test.cpp
  core/field_test.cpp
  core/field_dae_test.cpp
  core/modulated_test.cpp
  core/road_test.cpp
  core/simulation_test.cpp
  core/analysis_test.cpp
  core/truck_test.cpp
  parser/format_test.cpp
  parser/parser_test.cpp
  parser/table_test.cpp
  parser/loop_test.cpp
  parser/units_test.cpp
  parser/field_syntax_test.cpp
  truck/study_test.cpp
  bgsim/simulate_command_test.cpp
  core/sweep_test.cpp
  bgsim/sweep_command_test.cpp
  truck/parametric_test.cpp
)
target_include_directories(core_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# Built a few files to a translation unit: every test file includes doctest, Eigen and the
# library's headers, and compiling those (and the Eigen solvers the tests instantiate) once per
# batch instead of once per file is most of the suite's build time. Batches of 7 keep both cores
# busy; a file's helpers live in an anonymous namespace, so their names must differ between files.
set_target_properties(core_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 7)
# main.cpp defines doctest's implementation, which must see doctest.h first; expression_test's
# one-letter symbols at file scope would shadow the other files' locals.
set_source_files_properties(main.cpp core/expression_test.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
# Under BONDGRAPH_SANITIZE the libraries the suite calls are instrumented, the suite's own code
# is not (see bondgraph_warnings).
set_target_properties(core_tests PROPERTIES BONDGRAPH_UNINSTRUMENTED ON)
target_link_libraries(core_tests PRIVATE bondgraph::bondgraph bondgraph::parser bgsim_ranks_local doctest::doctest bondgraph_warnings)
# The suite's own code at -O1 in the optimised builds: its numerics run in the libraries, which
# keep their level; measured on a batch of 7 files, 84 s to compile against 134 s at -O3.
# Under the sanitizers (clang) at -O0: a batch compiles in 33 s against 76 s at -O1, and the
# suite's CPU time did not grow. The three files whose own loops are numerical (reference
# solutions in Eigen) keep -O1, compiled alone: at -O0 their tests took 3-10 times as long.
if(BONDGRAPH_SANITIZE)
  target_compile_options(core_tests PRIVATE -O0)
  set_source_files_properties(core/analysis_test.cpp core/field_test.cpp core/exact_linear_test.cpp
    PROPERTIES COMPILE_OPTIONS -O1)
else()
  target_compile_options(core_tests PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O1>)
endif()
target_compile_definitions(core_tests PRIVATE BONDGRAPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The sanitized run samples the heaviest loops (test::kSanitized in test_util.hpp).
if(BONDGRAPH_SANITIZE)
  target_compile_definitions(core_tests PRIVATE BONDGRAPH_SANITIZED=1)
endif()
# The C export is compiled by a test with the system's C compiler, as a user would.
find_program(BONDGRAPH_CC NAMES cc gcc clang REQUIRED)
target_compile_definitions(core_tests PRIVATE BONDGRAPH_CC="${BONDGRAPH_CC}")
target_link_libraries(core_tests PRIVATE nlohmann_json::nlohmann_json)
doctest_discover_tests(core_tests)
# ctest splits a test's name at ';' (a CMake list), and the cut name selects no doctest case:
# such a test would run nothing and pass. No doctest name may hold one.
add_test(NAME tests.no_semicolon_in_names
  COMMAND sh -c "'$<TARGET_FILE:core_tests>' --list-test-cases --no-version | grep -n ';' && exit 1 || exit 0")

# The installed package must work for a consumer: install into the build tree, then configure,
# build and run tests/consumer against it with find_package(bondgraph CONFIG REQUIRED), then with
# pkg-config; and import the installed Python package when the build has it.
set(consumer_python)
if(TARGET bondgraph_python)
  set(consumer_python -DPYTHON=${BONDGRAPH_PYTHON_EXECUTABLE} -DPYTHON_SITE=${BONDGRAPH_PYTHON_INSTALL_DIR})
endif()
add_test(NAME install.consumer
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer
    -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
    -DSANITIZE=${BONDGRAPH_SANITIZE}
    ${consumer_python}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
# COST: the longest tests first (here and below), since a clean build has no timings of an
# earlier run and a long test started last would leave one core idle at the end.
set_tests_properties(install.consumer PROPERTIES TIMEOUT 300 COST 60)

# The Python module (tools/python, docs/python.md), with Python's unittest: one ctest per file of
# tests/python, importing the build tree's package and running this build's bgsim to compare.
if(TARGET bondgraph_python)
  foreach(suite model linear simulate docs)
    add_test(NAME python.${suite}
      COMMAND ${BONDGRAPH_PYTHON_EXECUTABLE} -m unittest -v test_${suite}
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
    set_tests_properties(python.${suite} PROPERTIES ENVIRONMENT
      "PYTHONPATH=${BONDGRAPH_PYTHON_BUILD_DIR};PYTHONDONTWRITEBYTECODE=1;BONDGRAPH_SOURCE_DIR=${PROJECT_SOURCE_DIR};BGSIM=$<TARGET_FILE:bgsim>")
  endforeach()
endif()

add_test(NAME bgsim.check_examples
  COMMAND sh -c "for f in '${PROJECT_SOURCE_DIR}'/models/examples/*.bg; do '$<TARGET_FILE:bgsim>' check \"$f\" || exit 1; done")
add_test(NAME bgsim.check_fails COMMAND bgsim check ${CMAKE_CURRENT_SOURCE_DIR}/parser/fail/causality_conflict.bg)
set_tests_properties(bgsim.check_fails PROPERTIES WILL_FAIL TRUE)
add_test(NAME bgsim.equations_json COMMAND bgsim equations ${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg --format json)
# The model's units reach the exports: a parameter's in the JSON, a state's in the C header.
add_test(NAME bgsim.equations_units
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' equations '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' --format json | grep -A4 '\"name\": \"ks\"' | grep -q '\"unit\": \"N/m\"' && '$<TARGET_FILE:bgsim>' equations '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' --format c | grep -qF 'x[3] p_body_mass [N*s]'")
set_tests_properties(bgsim.equations_json PROPERTIES PASS_REGULAR_EXPRESSION "\"format\": \"bondgraph-equations\"")
# A real Graphviz run: the SVG exists and is an SVG.
add_test(NAME bgsim.draw_svg
  COMMAND sh -c "rm -f qcar.svg && '$<TARGET_FILE:bgsim>' draw '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' -o qcar.svg && grep -q '<svg' qcar.svg"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.road_profile COMMAND bgsim road --class B --length 100 --dx 1)
set_tests_properties(bgsim.road_profile PROPERTIES PASS_REGULAR_EXPRESSION "^x,h\n# units: m,m\n0,")
add_test(NAME bgsim.road_bad_class COMMAND bgsim road --class Z)
set_tests_properties(bgsim.road_bad_class PROPERTIES WILL_FAIL TRUE)
# The rows are counted before anything is made (a nanometre step ran until killed), the spec's
# whole numbers are range-checked before a cast, and the default road is what it was.
add_test(NAME bgsim.road_bounds
  COMMAND sh -c "rm -f rows.csv six.csv; b='$<TARGET_FILE:bgsim>'; \"$b\" road --dx 1e-9 -o rows.csv 2> road-bounds.err; rc=$?; cat road-bounds.err; test $rc -eq 2 && grep -q 'road: 2.5e+11 rows (--length / --dx + 1), more than the 1e+07 of --max-rows' road-bounds.err && test ! -e rows.csv && \"$b\" road --speed 10 --t-end 1e9 2> road-bounds.err; test $? -eq 2 && \"$b\" road --harmonics 1e300 2> road-bounds.err; test $? -eq 2 && grep -q -- '--harmonics takes a whole number from 1 to 1e+06' road-bounds.err && \"$b\" road --seed -1 2> road-bounds.err; test $? -eq 2 && grep -q 'from 0 to 2^64 - 1' road-bounds.err && \"$b\" road --length 10 --dx 2 --max-rows 6 > six.csv && test $(grep -c '^[0-9]' six.csv) -eq 6 && \"$b\" road --length 10 --dx 2 --max-rows 5 2> road-bounds.err; test $? -eq 2"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.simulate_failure_exit_3
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/blowup.bg' -o blowup.csv; rc=$?; test $rc -eq 3 && grep -q '^0.4' blowup.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A DAE end to end: IDA (the model's solver) and CVODE with KINSOL; the algebraic variable is a
# column; the C export of the DAE takes z and compiles as a user would compile it, and the
# Octave export is an ode15i residual.
add_test(NAME bgsim.simulate_dae_ida COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg --states -o -)
set_tests_properties(bgsim.simulate_dae_ida PROPERTIES PASS_REGULAR_EXPRESSION "t,i,p_coil,f_b4\n# units: s,A,V\\*s,A\n0,0,0,0\.5\n")
# A file name that is not a C identifier: the pair still finds its header.
add_test(NAME bgsim.equations_c_file_names
  COMMAND sh -c "rm -rf c-names && mkdir c-names && '$<TARGET_FILE:bgsim>' equations '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' --format c -o c-names/my-model.c && cc -std=c99 -Wall -Werror -c c-names/my-model.c -o c-names/my-model.o && grep -q 'my_model_rhs' c-names/my-model.h")
# A tolerance per state from the command line; --stats names the Jacobian used.
add_test(NAME bgsim.simulate_state_atol
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg --t-end 1 --state-atol spring=1e-12 --state-atol p_body_mass=1e-10 --stats -o sa.csv)
set_tests_properties(bgsim.simulate_state_atol PROPERTIES PASS_REGULAR_EXPRESSION "Jacobian: dense analytic")
add_test(NAME bgsim.simulate_state_atol_unknown
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg --state-atol sprin=1e-12 -o sa2.csv)
set_tests_properties(bgsim.simulate_state_atol_unknown PROPERTIES
  PASS_REGULAR_EXPRESSION "--state-atol: no state 'sprin'. did you mean 'spring'")
# Output grids that floating point cannot represent (issue 13: they exited 0 with only the t = 0
# row), and grids past the row cap, are refused before integrating: exit 1, no file written.
add_test(NAME bgsim.simulate_grid_unrepresentable
  COMMAND sh -c "rm -f grid.csv; for g in '--t-end 1e19 --dt 1' '--t-end 1e300 --dt 1e-3'; do '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' $g -o grid.csv 2> grid.err; rc=$?; cat grid.err; test $rc -eq 1 && grep -q 'rows) cannot be represented: at t = 1e+[0-9]* s consecutive doubles are .* apart, so t + dt is t or nearly; make dt at least' grid.err && test ! -e grid.csv || exit 1; done"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.simulate_grid_cap
  COMMAND sh -c "rm -f cap.csv; '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' --t-end 1e9 --dt 1e-3 -o cap.csv 2> cap.err; rc=$?; cat cap.err; test $rc -eq 1 && grep -q '(1e+12 rows) has more rows than max_output_rows = 1e+07 .*raise the cap (bgsim simulate --max-rows N)' cap.err && test ! -e cap.csv && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' --t-end 1 --dt 1e-3 --max-rows 1000 -o cap.csv 2> cap.err; test $? -eq 1 && test ! -e cap.csv && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' --t-end 1 --dt 1e-3 --max-rows 1001 -o cap.csv && test $(wc -l < cap.csv) -eq 1003 && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' --max-rows 1.5 -o cap.csv 2> cap.err; test $? -eq 2 && grep -q 'max-rows takes a whole number of rows' cap.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A stiff spring whose states sit below the default atol: warned of, located at the element, with
# the --state-atol that fixes it; with those, no warning. The shipped models raise none.
add_test(NAME bgsim.simulate_stiff_warning
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/stiff_spring.bg' -o stiff.csv 2> stiff.err || exit 1; cat stiff.err; grep -q 'stiff_spring.bg:13:3: warning: state .q_spring. is about 9.97e-13 in size .*below its absolute tolerance 1e-09.*bgsim simulate --state-atol q_spring=1e-19$' stiff.err && grep -q 'stiff_spring.bg:12:3: warning: state .p_mass. is about' stiff.err && '$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/stiff_spring.bg' --state-atol q_spring=1e-19 --state-atol p_mass=1e-16 -o stiff.csv 2> stiff.err && ! grep -q warning stiff.err && '$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/stiff_spring.bg' -o stiff.json 2> /dev/null && grep -q '\"warnings\":\\[{\"state\":\"p_mass\",\"scale\":' stiff.json"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.simulate_shipped_no_tolerance_warning
  COMMAND sh -c "rm -f shipped.err; for f in '${PROJECT_SOURCE_DIR}'/models/examples/*.bg '${PROJECT_SOURCE_DIR}'/models/tutorial/*.bg '${PROJECT_SOURCE_DIR}'/models/truck/paper.bg; do '$<TARGET_FILE:bgsim>' simulate \"$f\" --no-progress -o shipped.csv 2>> shipped.err; done; grep 'warning: state' shipped.err; test $? -eq 1"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A chain of 10^5 inputs: refused with its length, exit 1, never a stack overflow.
add_test(NAME bgsim.simulate_deep_inputs
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/deep_inputs.bg' -o deep.csv 2> deep.err; rc=$?; cat deep.err; test $rc -eq 1 && grep -q 'is defined through a chain of more than 1000 inputs' deep.err && test ! -e deep.csv")
# The JSON results name each table a run read, with its span and settings.
add_test(NAME bgsim.simulate_json_tables
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${CMAKE_CURRENT_SOURCE_DIR}/parser/tables/driven.bg' -o tables.json && grep -q '\"tables\":\\[{\"signal\":\"push\",\"file\":\"force.csv\",\"rows\":4,\"t_first\":0.0,\"t_last\":3.0,\"interpolation\":\"linear\",\"extrapolate\":\"error\"}\\]' tables.json")
# Results carry the SI units the model's units give each column, in CSV and JSON alike.
add_test(NAME bgsim.simulate_units_json
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' --t-end 0.1 -o units.json && grep -q '\"units\":{\"t\":\"s\",\"body_acc\":\"m/s^2\",\"deflection_rate\":\"m/s\",\"tyre_force\":\"N\"' units.json")
# --summary with the CSV on stdout: the table first, then the CSV (gathered meanwhile).
add_test(NAME bgsim.simulate_summary_then_csv
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/series_rlc.bg' --summary --output v_C -o - > summary.out && head -1 summary.out | grep -q '^output  *min  *max  *mean  *rms  *unit$' && sed -n 3p summary.out | grep -q '^t,v_C$' && test $(grep -c '^[0-9]' summary.out) -eq $(wc -l < summary.out | awk '{print $1 - 4}')"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.simulate_dae_kinsol
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg --solver cvode-bdf --stats -o -)
set_tests_properties(bgsim.simulate_dae_kinsol PROPERTIES PASS_REGULAR_EXPRESSION "KINSOL: [0-9]+ solves")
add_test(NAME bgsim.equations_c_dae
  COMMAND bgsim equations ${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg --format c)
set_tests_properties(bgsim.equations_c_dae PROPERTIES PASS_REGULAR_EXPRESSION
  "#define MODEL_NUM_ALGEBRAIC 1\n.*void model_residual\\(double t, const double\\* x, const double\\* z,")
add_test(NAME bgsim.equations_c_dae_compiles
  COMMAND sh -c "rm -rf dae-c && mkdir dae-c && '$<TARGET_FILE:bgsim>' equations '${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg' --format c -o dae-c/loop.c && test -s dae-c/loop.h && '${BONDGRAPH_CC}' -std=c99 -Wall -Wextra -Werror -c dae-c/loop.c -o dae-c/loop.o"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A misspelt command or option is a usage error (2) naming the one meant.
add_test(NAME bgsim.did_you_mean_command
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' chek m.bg 2> err; test $? -eq 2 && grep -q \"unknown command 'chek'; did you mean 'check'?\" err && '$<TARGET_FILE:bgsim>' equations --fromat json m.bg 2> err; test $? -eq 2 && grep -q \"did you mean '--format'?\" err && '$<TARGET_FILE:bgsim>' simulate m.bg --tend 1 2> err; test $? -eq 2 && grep -q \"unknown option '--tend'; did you mean '--t-end'?\" err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.equations_text_dae
  COMMAND bgsim equations ${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg)
set_tests_properties(bgsim.equations_text_dae PROPERTIES PASS_REGULAR_EXPRESSION
  "dp_coil/dt = .*algebraic equations:\n  f_b4: 0 = f_b4 - sign\\(E - R1\\*\\(f_b4 \\+ p_coil/L\\)\\)")
add_test(NAME bgsim.equations_octave_dae
  COMMAND bgsim equations ${PROJECT_SOURCE_DIR}/models/examples/nonlinear_loop.bg --format octave)
set_tests_properties(bgsim.equations_octave_dae PROPERTIES PASS_REGULAR_EXPRESSION
  "function \\[res, out\\] = model_rhs\\(t, y, yp, u, p\\)\n.*decic\\(@model_rhs, ")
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

# bgsim fmt: --check on a canonical file, on a messy copy (which it must leave alone), in-place
# rewrite to exactly the expected text, stdout, a broken file, and every committed model.
add_test(NAME fmt.check_canonical COMMAND bgsim fmt --check ${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg)
add_test(NAME fmt.check_messy
  COMMAND sh -c "rm -rf fmt-check && mkdir fmt-check && cp '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.bg' fmt-check/ && '$<TARGET_FILE:bgsim>' fmt --check fmt-check/messy.bg; rc=$?; test $rc -eq 1 && cmp fmt-check/messy.bg '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.bg' && echo check-messy-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(fmt.check_messy PROPERTIES PASS_REGULAR_EXPRESSION
  "fmt-check/messy.bg: not in canonical form\n  @@ line 2 @@\n  -# A quarter car, written in a hurry\\.\\\\t\n  \\+# A quarter car, written in a hurry\\.\n1 file is not in canonical form.*check-messy-ok")
add_test(NAME fmt.rewrite
  COMMAND sh -c "rm -rf fmt-rewrite && mkdir fmt-rewrite && cp '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.bg' fmt-rewrite/ && '$<TARGET_FILE:bgsim>' fmt fmt-rewrite/messy.bg && '$<TARGET_FILE:bgsim>' fmt --check fmt-rewrite/messy.bg && cmp fmt-rewrite/messy.bg '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.canonical' && test $(ls fmt-rewrite | wc -l) -eq 1 && '$<TARGET_FILE:bgsim>' check fmt-rewrite/messy.bg"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# Rewriting keeps the file's permissions and writes through a symbolic link, which stays a link.
add_test(NAME fmt.rewrite_keeps_mode_and_link
  COMMAND sh -c "rm -rf fmt-link && mkdir fmt-link && cp '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.bg' fmt-link/model.bg && chmod 600 fmt-link/model.bg && ln -s model.bg fmt-link/link.bg && '$<TARGET_FILE:bgsim>' fmt fmt-link/link.bg && test -L fmt-link/link.bg && test $(stat -c %a fmt-link/model.bg) = 600 && cmp fmt-link/model.bg '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.canonical' && test $(ls fmt-link | wc -l) -eq 2"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME fmt.stdout
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' fmt '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.bg' -o - | cmp - '${CMAKE_CURRENT_SOURCE_DIR}/format/messy.canonical'")
add_test(NAME fmt.broken
  COMMAND sh -c "rm -rf fmt-broken && mkdir fmt-broken && cp '${CMAKE_CURRENT_SOURCE_DIR}/parser/fail/several_syntax_errors.bg' fmt-broken/ && '$<TARGET_FILE:bgsim>' fmt fmt-broken/several_syntax_errors.bg 2> fmt-broken/err; rc=$?; cat fmt-broken/err; test $rc -eq 1 && cmp fmt-broken/several_syntax_errors.bg '${CMAKE_CURRENT_SOURCE_DIR}/parser/fail/several_syntax_errors.bg' && grep -q '^fmt-broken/several_syntax_errors.bg:[0-9]*:[0-9]*: error: ' fmt-broken/err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME fmt.help COMMAND bgsim fmt --help)
set_tests_properties(fmt.help PROPERTIES PASS_REGULAR_EXPRESSION "^usage: bgsim fmt FILE\\.\\.\\. \\[--check\\] \\[-o OUT\\]")
add_test(NAME fmt.usage
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' fmt a.bg b.bg -o out.bg; test $? -eq 2 && '$<TARGET_FILE:bgsim>' fmt; test $? -eq 2")
# The repository's own models, and the models shown in the docs, stay canonical.
add_test(NAME fmt.repository_models
  COMMAND sh -c "find models -name '*.bg' -exec '$<TARGET_FILE:bgsim>' fmt --check {} +"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME fmt.docs_examples
  COMMAND ${CMAKE_COMMAND} -DBGSIM=$<TARGET_FILE:bgsim> -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/fmt-docs
    "-DDOCS=${PROJECT_SOURCE_DIR}/README.md;${PROJECT_SOURCE_DIR}/docs"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/format/check_docs.cmake)

# The truck: the committed model is what its spec generates; the analysis commands and the study.
add_test(NAME truck.paper_bg_fresh
  COMMAND bgsim beam ${PROJECT_SOURCE_DIR}/models/truck/paper.json -o ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --check --quiet)
add_test(NAME truck.full_bg_fresh
  COMMAND bgsim beam ${PROJECT_SOURCE_DIR}/models/truck/full.json -o ${PROJECT_SOURCE_DIR}/models/truck/full.bg --check --quiet)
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
  COMMAND sh -c "rm -f bode.svg && '$<TARGET_FILE:bgsim>' response '${PROJECT_SOURCE_DIR}/models/truck/paper.bg' --input front_road --output cg.acc,cab.acc --points 50 --plot bode.svg -o bode.csv && grep -q '<svg' bode.svg && test $(wc -l < bode.csv) -eq 52 && sed -n 2p bode.csv | grep -qx '# units: Hz,1/s,deg,1/s,deg'"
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

# Every shipped model simulates as shipped (the state-modulated ones too, the trucks on their
# roads); the linear analyses linearise a nonlinear model about the operating point they print
# (the initial state, or --at).
# The exact solver: the paper's truck on its harmonic road; refused, saying why, for a model
# whose input is not harmonic (the quarter car's bump ends with a step).
add_test(NAME bgsim.simulate_exact
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --solver exact --stats --no-progress -o exact.csv
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_exact PROPERTIES PASS_REGULAR_EXPRESSION
  "solver exact: 10000 output steps by the matrix exponential of dt \\(dense\\)")
# Above kMostDenseExactStates states the exact run steps a sparse e^{A dt}, and --stats says so
# with what it stored and the bound on what it dropped (the chain of 100 cells: 199 states).
add_test(NAME bgsim.simulate_exact_sparse
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/tests/bench/chain.bg --set cells=100 --solver exact --stats --no-progress -o exact_sparse.csv
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_exact_sparse PROPERTIES PASS_REGULAR_EXPRESSION
  "solver exact: 10000 output steps by the matrix exponential of dt \\(sparse, [0-9]+ entries stored, the dropped ones bounded by [0-9.e+-]+\\)")
# Above 128 states the exact run is chosen by itself where its step is sparse: the JSON results
# name the method, what it stores and the bound on what it drops.
add_test(NAME bgsim.simulate_exact_sparse_chosen
  COMMAND sh -c "rm -f chosen_sparse.json && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/tests/bench/chain.bg' --set cells=100 --stats --no-progress -o chosen_sparse.json && grep -q '\"method\":\"sparse\"' chosen_sparse.json && grep -q '\"stored\":[1-9]' chosen_sparse.json && grep -q '\"dropped_bound\":[0-9]' chosen_sparse.json && echo json-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_exact_sparse_chosen PROPERTIES PASS_REGULAR_EXPRESSION
  "solver exact \\(chosen: [^)]*\\): 10000 output steps by the matrix exponential of dt \\(sparse, [0-9]+ entries stored, the dropped ones bounded by [0-9.e+-]+\\).*json-ok")
# With nothing naming the integrator, a linear circuit on a sine source is solved exactly, and
# --stats says it was chosen; naming a tolerance runs CVODE.
add_test(NAME bgsim.simulate_exact_chosen
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/parallel_rlc.bg --stats --no-progress -o chosen.csv
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_exact_chosen PROPERTIES PASS_REGULAR_EXPRESSION
  "solver exact \\(chosen: the model is linear and its inputs constant or harmonic, or switched by steps")
add_test(NAME bgsim.simulate_exact_not_chosen
  COMMAND bgsim simulate ${PROJECT_SOURCE_DIR}/models/examples/parallel_rlc.bg --stats --no-progress --rtol 1e-8 -o not_chosen.csv
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_exact_not_chosen PROPERTIES PASS_REGULAR_EXPRESSION
  "solver cvode-bdf: [0-9]+ steps")
add_test(NAME bgsim.simulate_exact_refused
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' --solver exact --input zdot=t -o refused.csv 2> refused.err; rc=$?; cat refused.err; test $rc -eq 2 && grep -q 'an input is not a constant or a sum of harmonics' refused.err && test ! -e refused.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.simulate_examples
  COMMAND sh -c "n=0; for f in '${PROJECT_SOURCE_DIR}'/models/*/*.bg; do m=$(basename $f .bg); '$<TARGET_FILE:bgsim>' simulate $f -o $m.csv --no-progress || exit 1; test $(wc -l < $m.csv) -gt 100 || exit 1; n=$((n+1)); done; echo simulated $n models"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.modes_linearised COMMAND bgsim modes ${PROJECT_SOURCE_DIR}/models/examples/maglev.bg)
set_tests_properties(bgsim.modes_linearised PROPERTIES PASS_REGULAR_EXPRESSION
  "linearised about the operating point \\(the initial state; --at to change it\\): p_coil = 0.39151[0-9]*, p_ball_mass = 0, q_gap = 0.01")
add_test(NAME bgsim.modes_at COMMAND bgsim modes ${PROJECT_SOURCE_DIR}/models/examples/pendulum.bg --at angle=0deg --json)
set_tests_properties(bgsim.modes_at PROPERTIES PASS_REGULAR_EXPRESSION "\"frequency_hz\": 0.49848")
add_test(NAME bgsim.modes_at_unknown COMMAND bgsim modes ${PROJECT_SOURCE_DIR}/models/examples/pendulum.bg --at angel=0)
set_tests_properties(bgsim.modes_at_unknown PROPERTIES PASS_REGULAR_EXPRESSION "no state is called 'angel'. did you mean 'q_angle'")  # no ';': CMake splits there
# A random excitation gives an unstable model no stationary RMS: refused, not a number.
add_test(NAME bgsim.rms_unstable
  COMMAND sh -c "sed 's/^bond strut -> body -> body_mass$/bond strut -> body -> body_mass\\nMSe neg = 2 * ks * state(spring)\\nbond neg -> deflection/' '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' > unstable.bg && grep -q 'MSe neg' unstable.bg && '$<TARGET_FILE:bgsim>' rms unstable.bg"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.rms_unstable PROPERTIES PASS_REGULAR_EXPRESSION "is unstable \\(poles [0-9.]+ 1/s\\): a random excitation gives it no stationary RMS")

# bgsim sweep: a two-axis grid draws heat maps; the folder appears whole, nothing left beside it.
add_test(NAME sweep.heatmaps
  COMMAND sh -c "rm -rf sweep-grid2 && '$<TARGET_FILE:bgsim>' sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/grid2.json' -o sweep-grid2 --no-progress && test $(wc -l < sweep-grid2/table.csv) -eq 14 && grep -q '<svg' sweep-grid2/heatmap_q.spectral_rms.svg && grep -q '<svg' sweep-grid2/heatmap_mode1.f_n.svg && ! ls sweep-grid2.tmp* 2>/dev/null"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A failed case: exit 3, its row in the table with its error, the other rows computed.
add_test(NAME sweep.failed_cases_exit_3
  COMMAND sh -c "rm -rf sweep-fail && '$<TARGET_FILE:bgsim>' sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/mpi.json' -o sweep-fail --no-plots --jobs 2; rc=$?; test $rc -eq 3 && test $(grep -c ',failed,' sweep-fail/table.csv) -eq 30 && test $(grep -c ',ok,' sweep-fail/table.csv) -eq 60"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# An interrupted sweep (SIGINT) leaves its checkpoint and no folder; --resume runs the cases it
# lacks and writes the files of an uninterrupted run byte for byte (on another thread count);
# a checkpoint cut short mid-line (a killed job) resumes the same. The success removes it.
add_test(NAME sweep.resume_matches_uninterrupted
  COMMAND sh -c "s='${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/resume.json'; b='$<TARGET_FILE:bgsim>'; rm -rf resume-full resume-part resume-part.checkpoint resume-cut resume-cut.checkpoint; \"$b\" sweep \"$s\" -o resume-full --no-plots --jobs 2; test $? -eq 3 || exit 1; timeout --foreground --preserve-status -s INT 1.5 \"$b\" sweep \"$s\" -o resume-part --no-plots --jobs 1; rc=$?; test $rc -eq 130 || { echo \"not interrupted: $rc\"; exit 1; }; test ! -e resume-part && ! ls resume-part.tmp* 2>/dev/null || exit 1; n=$(($(wc -l < resume-part.checkpoint) - 1)); echo \"interrupted after $n of 60 cases\"; test $n -lt 60 || exit 1; head -n $((n / 2 + 1)) resume-part.checkpoint > resume-cut.checkpoint; sed -n $((n / 2 + 2))p resume-part.checkpoint | head -c 25 >> resume-cut.checkpoint; \"$b\" sweep \"$s\" -o resume-part --no-plots --jobs 2 --resume > resume.log; rc=$?; cat resume.log; test $rc -eq 3 || exit 1; test $n -eq 0 || grep -q ' read from the checkpoint)' resume.log || exit 1; \"$b\" sweep \"$s\" -o resume-cut --no-plots --jobs 1 --resume; test $? -eq 3 || exit 1; for d in resume-part resume-cut; do for f in table.csv table.json summary.csv; do cmp resume-full/$f $d/$f || exit 1; done; test ! -e $d.checkpoint || exit 1; done; echo resume-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(sweep.resume_matches_uninterrupted PROPERTIES COST 60
  PASS_REGULAR_EXPRESSION "interrupted by SIGINT: temporary files removed, the checkpoint 'resume-part.checkpoint' is kept.*interrupted after [0-9]+ of 60 cases.*resume-ok" TIMEOUT 120)
# A checkpoint of another sweep (or of this one, edited since) is refused, named, and kept.
add_test(NAME sweep.resume_refuses_foreign_checkpoint
  COMMAND sh -c "s='${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep'; b='$<TARGET_FILE:bgsim>'; rm -rf foreign foreign.checkpoint; timeout --foreground --preserve-status -s INT 1 \"$b\" sweep \"$s/resume.json\" -o foreign --no-plots --jobs 1; test -s foreign.checkpoint || exit 1; cp foreign.checkpoint foreign.kept; \"$b\" sweep \"$s/grid2.json\" -o foreign --no-plots --resume 2> foreign.err; rc=$?; cat foreign.err; test $rc -eq 1 && test ! -e foreign && cmp foreign.checkpoint foreign.kept && echo foreign-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(sweep.resume_refuses_foreign_checkpoint PROPERTIES
  PASS_REGULAR_EXPRESSION "foreign.checkpoint: error: the checkpoint is of another sweep \\(identity [0-9a-f]+. this sweep file and model give [0-9a-f]+\\).*foreign-ok")
# The checkpoint's identity covers every file the model reads (one that defines nothing too): after an imported file is edited,
# --resume refuses the checkpoint, naming that file, and leaves it as it was.
add_test(NAME sweep.resume_refuses_changed_include
  COMMAND sh -c "b='$<TARGET_FILE:bgsim>'; rm -rf inc inc.checkpoint inc.kept inc-src; mkdir inc-src; cp '${CMAKE_CURRENT_SOURCE_DIR}/../models/truck/paper.bg' inc-src/part.bg; printf 'bondgraph 1\\nimport \"part.bg\"\\nimport \"note.bg\"\\n' > inc-src/main.bg; printf 'bondgraph 1\\n# a file that defines nothing\\n' > inc-src/note.bg; cp '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/include.json' inc-src/; timeout --foreground --preserve-status -s INT 1 \"$b\" sweep inc-src/include.json -o inc --no-plots --jobs 1; test -s inc.checkpoint || exit 1; grep -q '\"file\":\"inc-src/part.bg\"' inc.checkpoint || exit 1; grep -q '\"file\":\"inc-src/note.bg\"' inc.checkpoint || exit 1; cp inc.checkpoint inc.kept; echo '# edited' >> inc-src/part.bg; \"$b\" sweep inc-src/include.json -o inc --no-plots --resume 2> inc.err; rc=$?; cat inc.err; test $rc -eq 1 && test ! -e inc && cmp inc.checkpoint inc.kept && echo include-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(sweep.resume_refuses_changed_include PROPERTIES
  PASS_REGULAR_EXPRESSION "inc.checkpoint: error: the checkpoint is of another sweep \\(identity [0-9a-f]+. this sweep file and model give [0-9a-f]+\\).*changed since: inc-src/part.bg. remove it.*include-ok")
# A DIR.tmpPID that a killed run left (its PID not running) is removed by the next run of DIR, in
# one line; one of a live process (this shell's) and a name that is not TARGET.tmpPID are not.
add_test(NAME sweep.stale_temporary_removed
  COMMAND sh -c "b='$<TARGET_FILE:bgsim>'; rm -rf stale stale.tmp*; sh -c 'exit 0' & dead=$!; wait $dead; mkdir stale.tmp$dead stale.tmp$$ stale.tmpx1; touch stale.tmp$dead/table.csv; \"$b\" sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/grid2.json' -o stale --no-plots 2> stale.err; rc=$?; cat stale.err; test $rc -eq 0 && test -d stale && test ! -e stale.tmp$dead && test -d stale.tmp$$ && test -d stale.tmpx1 && grep -q \"^note: removed 'stale.tmp$dead', left by process $dead, which is no longer running\" stale.err && test $(grep -c removed stale.err) -eq 1 && rmdir stale.tmp$$ stale.tmpx1 && echo stale-ok"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(sweep.stale_temporary_removed PROPERTIES PASS_REGULAR_EXPRESSION "stale-ok")
# bgsim study with its grids as sweep files (tests/bgsim/study_sweeps: tests/truck/mini-study.json
# said as sweeps) writes the same files as with them inline, report.md aside from its run-time line.
add_test(NAME study.sweep_files_match_inline
  COMMAND sh -c "b='$<TARGET_FILE:bgsim>'; s='${CMAKE_CURRENT_SOURCE_DIR}'; rm -rf study-inline study-files; \"$b\" study \"$s/truck/mini-study.json\" -o study-inline --no-progress --jobs 1 > /dev/null || exit 1; \"$b\" study \"$s/bgsim/study_sweeps/mini-study.json\" -o study-files --no-progress --jobs 2 > /dev/null || exit 1; test \"$(ls study-inline)\" = \"$(ls study-files)\" || exit 1; n=0; for f in $(ls study-inline); do if test $f = report.md; then grep -v '^Generated by' study-inline/$f > inline.md; grep -v '^Generated by' study-files/$f > files.md; cmp inline.md files.md || exit 1; else cmp study-inline/$f study-files/$f || exit 1; fi; n=$((n+1)); done; test $n -ge 8 && echo \"$n files the same\""
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(study.sweep_files_match_inline PROPERTIES PASS_REGULAR_EXPRESSION "[0-9]+ files the same" TIMEOUT 300)
# A study whose sweep files do not say what its report reads is refused before anything runs,
# naming the file and what it lacks (tests/bgsim/study_sweeps_bad), exit 1, no folder.
add_test(NAME study.sweep_files_checked
  COMMAND sh -c "n=0; for case in \"both_forms:both_forms.json: random: the study's grids are in the sweep files 'sweeps' names\" 'axes_order:axes_order_random.json.axes: a study'\"'\"'s random grid has the axes road_class, speed [km/h] and damping, in this order' \"missing_column:random.json: the study reads the column 'cab.acc.rms_paper', which the sweep 'mini-study-random' does not give\" \"other_spec:random.json.spec: the study '\"; do f=${CMAKE_CURRENT_SOURCE_DIR}/bgsim/study_sweeps_bad/\${case%%:*}.json; '$<TARGET_FILE:bgsim>' study \"\$f\" -o study-bad-sweeps --no-progress 2> study-sweeps.err; rc=$?; cat study-sweeps.err; test $rc -eq 1 || exit 1; grep -qF \"\${case#*:}\" study-sweeps.err || exit 1; test ! -e study-bad-sweeps || exit 1; n=$((n+1)); done; test $n -eq 4 && echo checked-4"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(study.sweep_files_checked PROPERTIES PASS_REGULAR_EXPRESSION "checked-4")
# Under mpirun, the static bgsim (no MPI) refuses rather than run the sweep once per rank.
find_program(BONDGRAPH_MPIRUN NAMES mpirun)
if(BONDGRAPH_MPIRUN AND NOT BONDGRAPH_SANITIZE)
  add_test(NAME sweep.bgsim_refuses_ranks
    COMMAND sh -c "'${BONDGRAPH_MPIRUN}' -n 2 --oversubscribe --allow-run-as-root '$<TARGET_FILE:bgsim>' sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/grid2.json' -o sweep-refused 2>&1; test ! -e sweep-refused"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(sweep.bgsim_refuses_ranks PROPERTIES PASS_REGULAR_EXPRESSION "this bgsim was built without MPI")
endif()
# bgsim-mpi over 2 ranks writes byte for byte the files of bgsim on 2 threads (failed rows too).
# Not under the sanitizers: OpenMPI's own allocations would be reported as leaks.
if(TARGET bgsim-mpi AND BONDGRAPH_MPIRUN AND NOT BONDGRAPH_SANITIZE)
  add_test(NAME sweep.mpi_matches_threads
    COMMAND sh -c "rm -rf sweep-threads sweep-ranks; '$<TARGET_FILE:bgsim>' sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/mpi.json' -o sweep-threads --no-plots --jobs 2; test $? -eq 3 || exit 1; '${BONDGRAPH_MPIRUN}' -n 2 --oversubscribe --allow-run-as-root '$<TARGET_FILE:bgsim-mpi>' sweep '${CMAKE_CURRENT_SOURCE_DIR}/bgsim/sweep/mpi.json' -o sweep-ranks --no-plots; test $? -eq 3 || exit 1; for f in table.csv table.json summary.csv; do cmp sweep-threads/$f sweep-ranks/$f || exit 1; done; echo mpi-ok"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(sweep.mpi_matches_threads PROPERTIES PASS_REGULAR_EXPRESSION "on 2 ranks.*mpi-ok" TIMEOUT 120)
endif()

# Options that name no time or no column are refused, not run (issue 18).
add_test(NAME bgsim.simulate_refuses_empty_options
  COMMAND sh -c "m='${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg'; for o in '--max-step=-1' '--max-step=0' '--initial-step=-0.1' '--output=' '--output=,'; do '$<TARGET_FILE:bgsim>' simulate \"$m\" $o -o refused.csv 2> empty-options.err; rc=$?; cat empty-options.err; test $rc -eq 2 || exit 1; test ! -e refused.csv || exit 1; done; '$<TARGET_FILE:bgsim>' simulate \"$m\" --output '' -o refused.csv 2> empty-options.err; test $? -eq 2 && grep -q 'names no column' empty-options.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# Devices, FIFOs and directories are refused before reading: /dev/zero would never end.
add_test(NAME bgsim.check_refuses_devices
  COMMAND sh -c "for f in /dev/zero /tmp; do timeout 10 '$<TARGET_FILE:bgsim>' check $f 2> dev.err; rc=$?; cat dev.err; test $rc -eq 1 || exit 1; done; timeout 10 '$<TARGET_FILE:bgsim>' fmt /dev/zero 2> dev.err; test $? -eq 1 && grep -q 'not a regular file' dev.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A target in a folder that does not exist is named as given, not through its temporary.
add_test(NAME bgsim.draw_names_the_target
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' draw '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' -o /nonexistent/x.svg 2> draw.err; rc=$?; cat draw.err; test $rc -eq 4 && grep -q \"cannot write '/nonexistent/x.svg': its folder does not exist\" draw.err && ! grep -q tmp draw.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A FIFO (or a device: -o /dev/null) is written straight; a temporary renamed over it would
# replace it with a regular file.
add_test(NAME bgsim.simulate_into_a_fifo
  COMMAND sh -c "rm -f fifo.csv got.csv && mkfifo fifo.csv && (cat fifo.csv > got.csv &) && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' -o fifo.csv && sleep 1 && test -p fifo.csv && '$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg' > direct.csv && cmp got.csv direct.csv && ! ls fifo.csv.tmp* 2>/dev/null"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A value given with --init is read as in the model file: an expression that is not finite is
# the same error (exit 1); text that is no value at all is a usage mistake (exit 2).
add_test(NAME bgsim.init_values_as_in_the_file
  COMMAND sh -c "m='${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg'; b='$<TARGET_FILE:bgsim>'; \"$b\" simulate \"$m\" --t-end 0.01 --init spring=0/0 -o init.csv 2> init.err; rc=$?; cat init.err; test $rc -eq 1 && grep -q \"'0/0' is not a finite number (nan)\" init.err && test ! -e init.csv && \"$b\" simulate \"$m\" --t-end 0.01 --init 'body_spring=2 * 0.005 [m]' -o init.csv && \"$b\" simulate \"$m\" --t-end 0.01 --init spring=abc -o init.csv 2> init.err; test $? -eq 2"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# --limit sets the model's bounds (docs/limits.md); commands that read no model refuse it.
add_test(NAME bgsim.limit_option
  COMMAND sh -c "m='${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg'; b='$<TARGET_FILE:bgsim>'; \"$b\" check --limit statements=10 \"$m\" 2> limit.err; rc=$?; cat limit.err; test $rc -eq 1 && grep -q 'more than 10 statements' limit.err && \"$b\" check --limit file-bytes=100 \"$m\" 2> limit.err; test $? -eq 1 && grep -q 'bytes, more than the 100 read at most' limit.err && \"$b\" check --limit road-harmonics=10 '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' 2> limit.err; test $? -eq 1 && grep -q 'more than the 10 allowed in all' limit.err && \"$b\" check --limit statements=2e7 \"$m\" && \"$b\" check --limit lines=10 \"$m\" 2> limit.err; test $? -eq 2 && \"$b\" beam '${PROJECT_SOURCE_DIR}/models/truck/paper.json' --limit statements=10 2> limit.err; test $? -eq 2 && grep -q 'beam takes no --limit' limit.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A number past double's range in a beam spec is located, not an uncaught exception (exit 134).
add_test(NAME bgsim.beam_spec_number_overflow
  COMMAND sh -c "sed 's/\"EI\": [0-9.e+]*/\"EI\": 1e400/' '${PROJECT_SOURCE_DIR}/models/truck/paper.json' > overflow.json && '$<TARGET_FILE:bgsim>' beam overflow.json -o overflow.bg 2> overflow.err; rc=$?; cat overflow.err; test $rc -eq 1 && grep -q \"^overflow.json:4:[0-9]*: error: invalid JSON: number overflow parsing '1e400'\" overflow.err && test ! -e overflow.bg"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# JSON nested past 100 levels is refused at its bracket by every reader of JSON files (150 levels:
# 10⁵ overflowed the stack where a message quoted the value).
add_test(NAME bgsim.json_nesting_is_bounded
  COMMAND sh -c "f='${CMAKE_CURRENT_SOURCE_DIR}/bgsim/deep_nesting.json'; for c in beam study sweep; do '$<TARGET_FILE:bgsim>' $c \"$f\" -o deep-out 2> nesting.err; rc=$?; cat nesting.err; test $rc -eq 1 && grep -q 'deep_nesting.json:1:109: error: invalid JSON: nested more than 100 levels deep' nesting.err && test ! -e deep-out || exit 1; done"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# User text on stderr has its control characters escaped: a file name cannot drive the terminal.
add_test(NAME bgsim.messages_escape_control_characters
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' check \"$(printf 'no\\033]0;title\\007.bg')\" 2> esc.err; rc=$?; cat esc.err; test $rc -eq 1 && grep -q 'no\\\\x1b]0;title\\\\x07.bg' esc.err && ! grep -q \"$(printf '\\033')\" esc.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
if(NOT BONDGRAPH_SANITIZE)  # sanitizers reserve terabytes of address space: no ulimit -v
  # Memory running out is a message and exit 1, not an abort, and leaves no file behind.
  add_test(NAME bgsim.out_of_memory_is_an_error
    COMMAND sh -c "printf 'bondgraph 1\\nSe F = 1\\n1 j0\\nbond F -> j0\\nfor i = 1 .. 200000\\n  I m{i} = 1\\n  C c{i} = 1\\n  1 j{i}\\n  0 z{i}\\n  bond j{i-1} -> z{i} -> c{i}\\n  bond z{i} -> j{i} -> m{i}\\nend\\n' > oom.bg && (ulimit -v 150000; '$<TARGET_FILE:bgsim>' equations --format json oom.bg -o oom.json 2> oom.err); rc=$?; cat oom.err; test $rc -eq 1 && grep -q 'out of memory running .bgsim equations' oom.err && ! ls oom.json* 2>/dev/null"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endif()
# A law that cannot be evaluated stops the run with the element, its equation, the values it
# read and the time, at the element's line; the rows up to then are kept (issue 18).
add_test(NAME bgsim.law_evaluation_failure_is_located
  COMMAND sh -c "b='$<TARGET_FILE:bgsim>'; d='${CMAKE_CURRENT_SOURCE_DIR}/bgsim'; \"$b\" simulate \"$d/law_divides_by_zero.bg\" --t-end 1 -o law0.csv 2> law0.err; rc=$?; cat law0.err; test $rc -eq 3 && grep -q \"law_divides_by_zero.bg:6:3: error: element 'd' (R): its equation e_b3 = f_b3/0 is nan at t = 0 s (f_b3 = 0)\" law0.err && \"$b\" simulate \"$d/law_log_of_negative.bg\" --t-end 10 -o law1.csv 2> law1.err; rc=$?; cat law1.err; test $rc -eq 3 && grep -q \"law_log_of_negative.bg:5:3: error: element 'd' (R): its equation e_b3 = log(-f_b3 + 1) is nan at t = 0.59\" law1.err && grep -q '^0.595,' law1.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# SIGINT and SIGTERM while integrating: the run stops at its next output time, the rows so far
# are written and said so, no temporary is left, and the exit code is 128 + the signal (130,
# 143). (timeout --preserve-status returns the program's own status; --foreground makes it
# signal the program once, not also its process group: a second signal ends a run at once.)
add_test(NAME bgsim.simulate_interrupted
  COMMAND sh -c "m='${PROJECT_SOURCE_DIR}/models/examples/quarter_car.bg'; b='$<TARGET_FILE:bgsim>'; for s in INT:130 TERM:143; do rm -f int.csv int.err; timeout --foreground --preserve-status -s \${s%:*} 2 \"$b\" simulate \"$m\" --solver cvode-bdf --t-end 1e5 --dt 1e-3 --max-rows 2e8 --no-progress -o int.csv 2> int.err; rc=$?; cat int.err; test $rc -eq \${s#*:} || exit 1; grep -q \"^bgsim: interrupted by SIG\${s%:*}; results up to t = [0-9.e+]* s written to 'int.csv'\" int.err || exit 1; test $(wc -l < int.csv) -gt 100 || exit 1; ! ls int.csv.tmp* 2>/dev/null || exit 1; done"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.simulate_interrupted PROPERTIES TIMEOUT 60)
# A study file whose values have the wrong type is refused naming the key (found by the fuzzer:
# the JSON library's type errors had ended the process).
add_test(NAME bgsim.study_file_types
  COMMAND sh -c "n=0; for case in 'enabled_not_bool:json: sine.enabled: expected true or false, got 1' 'name_not_string:json: name: expected a string, got 1' 'plot_format_not_string:json: plot_format: expected a string, got 1' 'plots_not_bool:json: plots: expected true or false, got \"no\"' 'seed_out_of_range:json: random.seed: expected a whole number from 0 to 2^64 - 1, got 1e+300'; do f=${CMAKE_CURRENT_SOURCE_DIR}/bgsim/study_bad/\${case%%:*}.json; '$<TARGET_FILE:bgsim>' study \"\$f\" -o study-bad 2> study.err; rc=$?; cat study.err; test $rc -eq 1 || exit 1; grep -qF \"\${case#*:}\" study.err || exit 1; test ! -e study-bad || exit 1; n=$((n+1)); done; test $n -eq $(ls '${CMAKE_CURRENT_SOURCE_DIR}'/bgsim/study_bad/*.json | wc -l)"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# Issue 15, honest road defaults. The paper's truck keeps its 100 harmonics (to 0.4 cycles/m,
# 11.1 Hz at 100 km/h), below its three flexible modes: warned of at the road's line, with the
# modes and the setting that reaches them. The tutorial's road has the default band, ISO 8608's
# to 2.83 cycles/m (56.6 Hz at 72 km/h), above the wheel hop (11 Hz): no warning. Cut to the
# paper's 100 harmonics, the same quarter car is warned of its wheel hop, which needs 141.
add_test(NAME bgsim.road_band_warning
  COMMAND bgsim rms ${PROJECT_SOURCE_DIR}/models/truck/paper.bg --output cg.acc)
set_tests_properties(bgsim.road_band_warning PROPERTIES PASS_REGULAR_EXPRESSION
  "paper.bg:[0-9]+:[0-9]+: warning: the road 'road' stops at 0.4 cycles/m, 11.11 Hz at 100 km/h, below 3 modes that the outputs see: 1[0-9.]+ Hz")
add_test(NAME bgsim.road_band_default_covers
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' -o default_band.csv 2> default_band.err; rc=$?; cat default_band.err; test $rc -eq 0 && ! grep -q warning default_band.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.road_band_harmonics
  COMMAND sh -c "sed 's/seed = 1)/seed = 1, harmonics = 100)/' '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' > band100.bg && grep -q 'harmonics = 100' band100.bg && '$<TARGET_FILE:bgsim>' simulate band100.bg -o band100.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.road_band_harmonics PROPERTIES PASS_REGULAR_EXPRESSION
  "band100.bg:14:[0-9]+: warning: the road 'z' stops at 0.4 cycles/m, 8 Hz at 72 km/h, below the mode that the outputs see: 1[01].[0-9]+ Hz \\(damping ratio 0.[0-9]+, seen by body_acc, tyre_force\\).*harmonics = 14[0-9] or more reaches it, and leaving harmonics out gives ISO 8608's band")
# --speed sets the road's speed through the parameter it names (v here), the delays with it:
# the same numbers as --set v=...; a road whose speed is a number is a located error.
add_test(NAME bgsim.speed_sets_the_roads_parameter
  COMMAND sh -c "sed 's/param speed =/param vel =/; s/speed = speed,/speed = vel,/; s/rear_lag \\/ speed)/rear_lag \\/ vel)/' '${PROJECT_SOURCE_DIR}/models/truck/paper.bg' > vel.bg && grep -q 'rear_lag / vel)' vel.bg && ! grep -q 'param speed' vel.bg && B='$<TARGET_FILE:bgsim>' && $B rms vel.bg --speed 80km/h --json > speed_a.json && $B rms vel.bg --set 'vel=80 [km/h]' --json > speed_b.json && cmp speed_a.json speed_b.json && $B rms vel.bg --json > speed_c.json && ! cmp -s speed_a.json speed_c.json && grep -q '\"speed_m_s\": 22.22' speed_a.json && $B simulate '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' --speed 90km/h -o speed_c.csv && $B simulate '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' --set 'v=90 [km/h]' -o speed_d.csv && cmp speed_c.csv speed_d.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.speed_needs_a_parameter
  COMMAND sh -c "sed 's/speed = v,/speed = 20 [m\\/s],/' '${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg' > fixed_speed.bg && rm -f fixed.csv && grep -q 'speed = 20' fixed_speed.bg && '$<TARGET_FILE:bgsim>' simulate fixed_speed.bg --speed 10 -o fixed.csv 2> fixed.err; rc=$?; cat fixed.err; test $rc -eq 1 && test ! -e fixed.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(bgsim.speed_needs_a_parameter PROPERTIES PASS_REGULAR_EXPRESSION
  "fixed_speed.bg:14:[0-9]+: error: --speed: the road 'z' takes its speed from an expression that is not one parameter")
add_test(NAME bgsim.speed_and_set_conflict
  COMMAND bgsim rms ${PROJECT_SOURCE_DIR}/models/tutorial/quarter_car_road.bg --speed 90km/h --set v=20)
set_tests_properties(bgsim.speed_and_set_conflict PROPERTIES PASS_REGULAR_EXPRESSION
  "--speed sets 'v' \\(the speed of the model's road\\), which --set v=20 sets too")

# --input NAME=EXPRESSION: replaces the model's own input (no force: the mass stays at rest),
# defines one the model leaves open (the same run as the shipped file's), and is checked as the
# model's input statement is, its mistakes located under the command line's text.
add_test(NAME bgsim.input_replaces
  COMMAND sh -c "'$<TARGET_FILE:bgsim>' simulate '${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg' --input 'force=0 [N]' --summary -o rest.csv && test $(cut -d, -f2 rest.csv | sort -u | grep -c -v '^0$') -eq 2"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.input_defines
  COMMAND sh -c "grep -v '^input force' '${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg' > open_msd.bg && ! grep -q '^input' open_msd.bg && B='$<TARGET_FILE:bgsim>' && ! $B simulate open_msd.bg -o open.csv 2> open.err && grep -q 'or give it with --input force=EXPRESSION' open.err && $B simulate open_msd.bg --input 'force=10 * step(t - 0.5) [N]' -o given.csv && $B simulate '${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg' -o shipped.csv && cmp given.csv shipped.csv"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.input_checked
  COMMAND sh -c "B='$<TARGET_FILE:bgsim>'; M='${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg'; $B simulate $M --input 'force=3 [m]' -o bad.csv 2> unit.err; a=$?; $B check $M --input 'force=10 * (t' 2> syntax.err; b=$?; $B check $M --input 'forc=1 [N]' 2> typo.err; c=$?; cat unit.err syntax.err typo.err; test $a -eq 1 && test $b -eq 1 && test $c -eq 0 && test ! -e bad.csv && grep -q \"its effort is in m, but the effort on a mechanical translation bond\" unit.err && grep -q \"^--input force:1:22: error: expected ')'\" syntax.err && grep -q '^  input force = 10 [*] (t$' syntax.err && grep -q \"^--input forc:1:7: warning: --input forc: no element, input or output reads the signal 'forc', so it changes nothing. did you mean 'force'\" typo.err"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# Issue 15, conventions: `-` is stdout for every -o (no file called '-') and stdin for a model;
# options with units read like the file (road --speed 72km/h); --init and --state-atol checked
# against the state's unit as the file's init is; a plot type that cannot be drawn refused
# before the run.
add_test(NAME bgsim.dash_is_stdin_and_stdout
  COMMAND sh -c "rm -rf dash && mkdir dash && cd dash && B='$<TARGET_FILE:bgsim>' && M='${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg' && $B modes $M -o - | grep -q 'f_n' && $B response $M --input F --output x --points 5 -o - | grep -q '^frequency' && $B equations $M -o - | grep -q 'dq_spring/dt' && $B draw $M -o - | grep -q '<svg' && test ! -e ./- && cat $M | $B simulate - -o - --output x | sed -n 1p | grep -qx 't,x' && cat $M | $B simulate - --speed 10 2> nospeed.err; test $? -eq 1 && grep -q 'no iso8608 road' nospeed.err && $B road --speed 72km/h --t-end 0.01 -o road.csv && test $(wc -l < road.csv) -eq 13 && test ! -e ./-"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.init_unit_checked
  COMMAND sh -c "B='$<TARGET_FILE:bgsim>'; M='${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg'; rm -f unit_init.csv; $B simulate $M --init 'spring=1 [kg]' -o unit_init.csv 2> unit_init.err; a=$?; $B simulate $M --state-atol 'spring=1e-9 [s]' -o unit_init.csv 2>> unit_init.err; b=$?; $B simulate $M --plot p.jpg -o unit_init.csv 2>> unit_init.err; c=$?; cat unit_init.err; test $a -eq 1 && test $b -eq 1 && test $c -eq 2 && test ! -e unit_init.csv && grep -q -e \"--init spring: '1 \\\\[kg\\\\]' is in kg, but q_spring is in m\" unit_init.err && grep -q 'unknown plot type' unit_init.err && $B simulate $M --init 'spring=1 [cm]' --output x -o - | sed -n 3p | grep -qx '0,0.01'"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME bgsim.fmt_stdin
  COMMAND sh -c "B='$<TARGET_FILE:bgsim>'; printf 'bondgraph 1\\nparam   m=1 [kg]\\n' | $B fmt - > fmt_stdin.out && grep -qx 'param m = 1 \\\\[kg\\\\]' fmt_stdin.out && printf 'bondgraph 1\\nparam   m=1 [kg]\\n' | $B fmt - --check; test $? -eq 1 && $B fmt - --check < fmt_stdin.out"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# The man page says what --help says; the completion offers the commands and a command's options.
if(BONDGRAPH_HELP2MAN)
  add_test(NAME bgsim.man_page
    COMMAND sh -c "grep -q '^[.]TH BGSIM \"1\"' '${PROJECT_BINARY_DIR}/tools/bgsim/bgsim.1' && grep -q 'simulate MODEL' '${PROJECT_BINARY_DIR}/tools/bgsim/bgsim.1' && grep -q 'speed' '${PROJECT_BINARY_DIR}/tools/bgsim/bgsim.1'")
endif()
# The help and the parser are made from the same declarations (tools/bgsim/cli.cpp): no option
# named by a command's help is refused, every listed command dispatches.
add_test(NAME bgsim.help_matches_parser
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/bgsim/help_matches_parser.sh $<TARGET_FILE:bgsim>)
# The command line as it was read by hand: values that start with '-', --name=value and
# --name value, an empty --name=, -o - and the model on stdin, repeated options in order.
add_test(NAME bgsim.command_line_forms
  COMMAND sh -c "B='$<TARGET_FILE:bgsim>'; M='${PROJECT_SOURCE_DIR}/models/examples/mass_spring_damper.bg'; $B simulate $M --t-end=0.01 --init spring=-0.001 --init spring=-0.002 --output x -o - | sed -n 3p | grep -qx '0,-0.002' || exit 1; test $($B simulate $M --t-end 0.01 --dt=0.005 --output=x -o- | wc -l) -eq 5 || exit 1; cat $M | $B modes - --at x=-0.1 -o - | grep -q f_n || exit 1; $B simulate $M --output= 2> empty.err; test $? -eq 2 && grep -q 'names no column' empty.err || exit 1; $B simulate $M --set k=1 --set k=-1 -o - 2> set.err; test $? -eq 1 && grep -q 'got -1' set.err || exit 1; test $($B road --length=10 --dx 5 | wc -l) -eq 5 || exit 1; $B road --harmonics 2 extra 2> road.err; test $? -eq 2 && grep -q \"road takes no argument 'extra'\" road.err || exit 1; $B fmt --check=1 $M 2> flag.err; test $? -eq 2 && grep -q -e \"--check takes no value\" flag.err")
add_test(NAME bgsim.bash_completion
  COMMAND bash -c "source '${PROJECT_SOURCE_DIR}/tools/bgsim/bgsim-completion.bash' && COMP_WORDS=('$<TARGET_FILE:bgsim>' sim) && COMP_CWORD=1 && _bgsim && test \"\${COMPREPLY[*]}\" = simulate && COMP_WORDS=('$<TARGET_FILE:bgsim>' simulate --sp) && COMP_CWORD=2 && _bgsim && test \"\${COMPREPLY[*]}\" = --speed && COMP_WORDS=('$<TARGET_FILE:bgsim>' rms --cl) && _bgsim && test \"\${COMPREPLY[*]}\" = --class")
# A loop whose expansion would not fit the memory allowed is refused before it runs, with the
# estimate: 2.4e6 statements at 400 bytes each against a limit of 100 MB.
add_test(NAME bgsim.memory_estimate_refuses
  COMMAND bgsim check ${CMAKE_CURRENT_SOURCE_DIR}/bench/chain.bg --set cells=200000 --limit memory=1e8)
set_tests_properties(bgsim.memory_estimate_refuses PROPERTIES TIMEOUT 20 PASS_REGULAR_EXPRESSION
  "chain.bg:[0-9]+:1: error: for n = 1 .. 199999 makes the model at least [0-9.e+]+ statements, which need about 1 GB to build and check \\(400 bytes a statement at least\\). the limit is 0.1 GB \\(ParseLimits::max_memory_bytes. bgsim --limit memory=BYTES\\)")
