add_library(bondgraph_parser
  src/parse.cpp src/elaborate.cpp src/elaborate_statements.cpp src/check.cpp src/lower.cpp src/lower_signals.cpp src/check_units.cpp src/signals.cpp
  src/source_manager.cpp src/frontend.cpp src/format.cpp src/table.cpp src/model_simulation.cpp)
add_library(bondgraph::parser ALIAS bondgraph_parser)
target_include_directories(bondgraph_parser
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src)
# PEGTL stays out of the public header, so consumers do not need it.
target_link_libraries(bondgraph_parser PUBLIC bondgraph::bondgraph
  PRIVATE $<BUILD_INTERFACE:taocpp::pegtl> $<BUILD_INTERFACE:bondgraph_warnings>
          $<BUILD_INTERFACE:bondgraph_fuzz_coverage>)
set_target_properties(bondgraph_parser PROPERTIES EXPORT_NAME parser POSITION_INDEPENDENT_CODE ON)
install(TARGETS bondgraph_parser EXPORT bondgraphTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/bondgraph DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
