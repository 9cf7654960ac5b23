add_executable(bgsim main.cpp)
target_link_libraries(bgsim PRIVATE bondgraph::bondgraph bondgraph::parser bondgraph_warnings)
target_compile_definitions(bgsim PRIVATE BGSIM_VERSION="${PROJECT_VERSION}")
install(TARGETS bgsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
