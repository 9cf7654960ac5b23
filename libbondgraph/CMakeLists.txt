add_library(bondgraph
  src/analysis.cpp
  src/beam.cpp
  src/bond_graph.cpp
  src/causality.cpp
  src/comfort.cpp
  src/compiled.cpp
  src/diagnostic.cpp
  src/diagram.cpp
  src/dimensions.cpp
  src/element.cpp
  src/equations.cpp
  src/examples.cpp
  src/road.cpp
  src/simulation.cpp
  src/export.cpp
  src/expression.cpp
  src/fe_beam.cpp
  src/linearize.cpp
  src/suggest.cpp
  src/truck.cpp
)
add_library(bondgraph::bondgraph ALIAS bondgraph)
target_include_directories(bondgraph
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src)
target_compile_features(bondgraph PUBLIC cxx_std_20)
# Boost.Graph stays out of the public headers, so consumers do not need Boost.
# SUNDIALS stays out of the public headers; the static library still needs it at link time.
target_link_libraries(bondgraph PUBLIC Eigen3::Eigen
  PRIVATE SUNDIALS::cvode_shared SUNDIALS::arkode_shared SUNDIALS::ida_shared SUNDIALS::kinsol_shared SUNDIALS::nvecserial_shared SUNDIALS::sunmatrixdense_shared
          SUNDIALS::sunmatrixsparse_shared SUNDIALS::sunlinsoldense_shared SUNDIALS::sunlinsolklu_shared
          SUNDIALS::sunnonlinsolfixedpoint_shared)
target_link_libraries(bondgraph PRIVATE $<BUILD_INTERFACE:Boost::headers> $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> $<BUILD_INTERFACE:bondgraph_warnings>)
set_target_properties(bondgraph PROPERTIES EXPORT_NAME bondgraph POSITION_INDEPENDENT_CODE ON)

install(TARGETS bondgraph EXPORT bondgraphTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/bondgraph DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT bondgraphTargets NAMESPACE bondgraph:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bondgraph)
configure_package_config_file(cmake/bondgraphConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/bondgraphConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bondgraph)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/bondgraphConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bondgraphConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/bondgraphConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bondgraph)
