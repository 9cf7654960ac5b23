# Benchmarks are built with the project but never run by ctest: speed is measured, not asserted.
find_package(benchmark REQUIRED)
add_executable(causality_bench causality_bench.cpp)
target_link_libraries(causality_bench PRIVATE bondgraph::bondgraph benchmark::benchmark bondgraph_warnings)
add_executable(equations_bench equations_bench.cpp)
target_link_libraries(equations_bench PRIVATE bondgraph::bondgraph benchmark::benchmark bondgraph_warnings)
add_executable(parser_bench parser_bench.cpp)
target_link_libraries(parser_bench PRIVATE bondgraph::parser benchmark::benchmark bondgraph_warnings)
