# A program that uses libbondgraph the way an outside project would.
cmake_minimum_required(VERSION 3.25)
project(bondgraph_consumer LANGUAGES CXX)
find_package(bondgraph CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE bondgraph::bondgraph bondgraph::parser)
# bondgraph/version.hpp must say the version that find_package found.
target_compile_definitions(consumer PRIVATE EXPECTED_VERSION="${bondgraph_VERSION}")
