# The commands live in a static library so that tests can call them; main.cpp only dispatches.
add_library(bgsim_commands STATIC common.cpp plot.cpp simulate_command.cpp beam_command.cpp linear_commands.cpp study.cpp fmt_command.cpp)
target_include_directories(bgsim_commands PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(bgsim_commands PUBLIC bondgraph::bondgraph bondgraph::parser PRIVATE nlohmann_json::nlohmann_json bondgraph_warnings)
find_package(Threads REQUIRED)
target_link_libraries(bgsim_commands PUBLIC Threads::Threads)

add_executable(bgsim main.cpp)
target_link_libraries(bgsim PRIVATE bgsim_commands bondgraph_warnings)
target_compile_definitions(bgsim PRIVATE BGSIM_VERSION="${PROJECT_VERSION}")
install(TARGETS bgsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
