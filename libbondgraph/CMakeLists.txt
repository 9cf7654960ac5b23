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
  src/exact_linear.cpp
  src/sparse_exponential.cpp
  src/road.cpp
  src/same_equations.cpp
  src/simulation.cpp
  src/export.cpp
  src/expression.cpp
  src/fe_beam.cpp
  src/linearize.cpp
  src/suggest.cpp
  src/sweep.cpp
  src/truck.cpp
)
add_library(bondgraph::bondgraph ALIAS bondgraph)
target_include_directories(bondgraph
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src)
target_compile_features(bondgraph PUBLIC cxx_std_20)
# The sweep's thread pool (sweep.cpp).
find_package(Threads REQUIRED)
target_link_libraries(bondgraph PUBLIC Threads::Threads)
# Boost.Graph stays out of the public headers, so consumers do not need Boost.
# SUNDIALS stays out of the public headers; the static library still needs it at link time.
# The shared libraries, unless the executable being linked sets the target property
# BONDGRAPH_STATIC_SUNDIALS (bgsim does): then the static archives of SUNDIALS and KLU, when the
# system has them, so that a run does not load eleven libraries before main() (issue 14,
# start-up). The choice is made per executable ($<TARGET_PROPERTY> is read on the target that
# links), so tests and consumers keep the shared ones.
set(bondgraph_sundials_components cvode arkode ida kinsol nvecserial sunmatrixdense sunmatrixsparse
    sunlinsoldense sunlinsolklu sunnonlinsolfixedpoint)
set(bondgraph_sundials_shared)
foreach(c IN LISTS bondgraph_sundials_components)
  list(APPEND bondgraph_sundials_shared SUNDIALS::${c}_shared)
endforeach()
set(bondgraph_sundials_static)
set(BONDGRAPH_HAVE_STATIC_SUNDIALS ON CACHE INTERNAL "")
foreach(name IN LISTS bondgraph_sundials_components ITEMS sunnonlinsolnewton generic)
  list(APPEND bondgraph_static_archives sundials_${name})
endforeach()
foreach(name IN LISTS bondgraph_static_archives ITEMS klu amd colamd btf suitesparseconfig)
  find_library(BONDGRAPH_ARCHIVE_${name} NAMES lib${name}.a)
  if(BONDGRAPH_ARCHIVE_${name})
    list(APPEND bondgraph_sundials_static ${BONDGRAPH_ARCHIVE_${name}})
  else()
    set(BONDGRAPH_HAVE_STATIC_SUNDIALS OFF CACHE INTERNAL "")
  endif()
endforeach()
if(BONDGRAPH_HAVE_STATIC_SUNDIALS)
  set(bondgraph_sundials
      "$<IF:$<BOOL:$<TARGET_PROPERTY:BONDGRAPH_STATIC_SUNDIALS>>,${bondgraph_sundials_static};m,${bondgraph_sundials_shared}>")
else()
  set(bondgraph_sundials ${bondgraph_sundials_shared})
endif()
target_link_libraries(bondgraph PUBLIC Eigen3::Eigen PRIVATE "${bondgraph_sundials}")
target_link_libraries(bondgraph PRIVATE $<BUILD_INTERFACE:Boost::headers> $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> $<BUILD_INTERFACE:bondgraph_warnings> $<BUILD_INTERFACE:bondgraph_fuzz_coverage>)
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

# bondgraph/version.hpp: the project version as macros, generated beside the other headers.
configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/include/bondgraph/version.hpp @ONLY)
target_include_directories(bondgraph PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/bondgraph/version.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/bondgraph)

# bondgraph.pc for pkg-config, relocatable (its prefix is found from where it lies, so
# `cmake --install --prefix DIR` works). Static libraries (the default) list SUNDIALS in Libs,
# since every program that links them needs it; shared ones in Libs.private.
set(bondgraph_pc_dir ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
file(RELATIVE_PATH BONDGRAPH_PC_PREFIX /root/${bondgraph_pc_dir} /root)
string(REGEX REPLACE "/$" "" BONDGRAPH_PC_PREFIX "${BONDGRAPH_PC_PREFIX}")
foreach(kind LIBDIR INCLUDEDIR)
  if(IS_ABSOLUTE "${CMAKE_INSTALL_${kind}}")
    set(BONDGRAPH_PC_${kind} "${CMAKE_INSTALL_${kind}}")
  else()
    set(BONDGRAPH_PC_${kind} "\${prefix}/${CMAKE_INSTALL_${kind}}")
  endif()
endforeach()
set(bondgraph_pc_sundials)
foreach(c IN LISTS bondgraph_sundials_components)
  string(APPEND bondgraph_pc_sundials " -lsundials_${c}")
endforeach()
string(STRIP "${bondgraph_pc_sundials}" bondgraph_pc_sundials)
if(BUILD_SHARED_LIBS)
  set(BONDGRAPH_PC_LIBS "")
  set(BONDGRAPH_PC_LIBS_PRIVATE "${bondgraph_pc_sundials}")
else()
  set(BONDGRAPH_PC_LIBS "${bondgraph_pc_sundials}")
  set(BONDGRAPH_PC_LIBS_PRIVATE "")
endif()
configure_file(cmake/bondgraph.pc.in ${CMAKE_CURRENT_BINARY_DIR}/bondgraph.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bondgraph.pc DESTINATION ${bondgraph_pc_dir})
