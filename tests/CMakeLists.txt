find_package(doctest 2.4 REQUIRED)
include(doctest)

add_executable(core_tests
  main.cpp
  core/bond_graph_test.cpp
  core/causality_test.cpp
  core/equations_test.cpp
  core/expression_test.cpp
)
target_include_directories(core_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(core_tests PRIVATE bondgraph::bondgraph doctest::doctest bondgraph_warnings)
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

add_test(NAME bgsim.demo COMMAND bgsim demo quarter-car)
set_tests_properties(bgsim.demo PROPERTIES PASS_REGULAR_EXPRESSION "causality: integral; 4 state")
add_test(NAME bgsim.bad_command COMMAND bgsim frobnicate)
set_tests_properties(bgsim.bad_command PROPERTIES WILL_FAIL TRUE)

if(BONDGRAPH_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
