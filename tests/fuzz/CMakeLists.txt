# The parser fuzz target (clang's libFuzzer), run by ctest for a bounded time. The seeds are the
# project's own models; new inputs go to a scratch folder in the build tree. Inputs that once
# failed live in tests/parser/fuzz_regressions and are replayed as regression tests.
add_executable(parser_fuzz parser_fuzz.cpp)
target_compile_options(parser_fuzz PRIVATE -fsanitize=fuzzer)
target_link_options(parser_fuzz PRIVATE -fsanitize=fuzzer)
target_link_libraries(parser_fuzz PRIVATE bondgraph::parser bondgraph_warnings)
set(BONDGRAPH_FUZZ_SECONDS 30 CACHE STRING "How long ctest runs each fuzzer [s]")
add_test(NAME fuzz.parser
  COMMAND sh -c "rm -rf corpus && mkdir corpus && '$<TARGET_FILE:parser_fuzz>' -max_total_time=${BONDGRAPH_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10 -max_len=4096 -print_final_stats=1 corpus '${PROJECT_SOURCE_DIR}/models/examples' '${PROJECT_SOURCE_DIR}/tests/parser/fail' '${PROJECT_SOURCE_DIR}/tests/parser/fuzz_regressions' '${PROJECT_SOURCE_DIR}/models/truck'"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(fuzz.parser PROPERTIES TIMEOUT 300)
# Replays the regression inputs once each (no fuzzing): fast, and fails on any crash.
add_test(NAME fuzz.regressions
  COMMAND sh -c "'$<TARGET_FILE:parser_fuzz>' -runs=0 '${PROJECT_SOURCE_DIR}/tests/parser/fuzz_regressions' '${PROJECT_SOURCE_DIR}/models/truck'")

# The canonical printer (bgsim fmt): no crash, idempotent, never a changed token.
add_executable(format_fuzz format_fuzz.cpp)
target_compile_options(format_fuzz PRIVATE -fsanitize=fuzzer)
target_link_options(format_fuzz PRIVATE -fsanitize=fuzzer)
target_link_libraries(format_fuzz PRIVATE bondgraph::parser bondgraph_warnings)
add_test(NAME fuzz.format
  COMMAND sh -c "rm -rf format-corpus && mkdir format-corpus && '$<TARGET_FILE:format_fuzz>' -max_total_time=${BONDGRAPH_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10 -max_len=4096 -print_final_stats=1 format-corpus '${PROJECT_SOURCE_DIR}/models/examples' '${PROJECT_SOURCE_DIR}/tests/parser/fail' '${PROJECT_SOURCE_DIR}/tests/parser/fuzz_regressions' '${PROJECT_SOURCE_DIR}/tests/format'"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(fuzz.format PROPERTIES TIMEOUT 300)
