# The commands live in a static library so that tests can call them; main.cpp only dispatches.
add_library(bgsim_commands STATIC cli.cpp common.cpp plot.cpp simulate_command.cpp beam_command.cpp linear_commands.cpp study.cpp fmt_command.cpp
            sweep_command.cpp sweep_model.cpp sweep_checkpoint.cpp json_config.cpp interrupt.cpp)
target_include_directories(bgsim_commands PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(bgsim_commands PUBLIC bondgraph::bondgraph bondgraph::parser PRIVATE nlohmann_json::nlohmann_json bondgraph_warnings)
find_package(Threads REQUIRED)
target_link_libraries(bgsim_commands PUBLIC Threads::Threads)
# The command line is declared on CLI11 (header-only; Debian libcli11-dev, which tools/setup.sh
# installs), in cli.cpp alone: compiled on its own, out of the unity build, so that editing a
# command does not compile CLI11 again, nor editing the declarations every command.
find_package(CLI11 2.1 CONFIG QUIET)
if(NOT CLI11_FOUND)
  message(FATAL_ERROR "CLI11 not found: bgsim's command line is declared on it "
                      "(Debian: apt-get install libcli11-dev; tools/setup.sh installs it)")
endif()
target_link_libraries(bgsim_commands PRIVATE CLI11::CLI11)
set_source_files_properties(cli.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

# Which processes a sweep runs on is the executable's choice (sweep_ranks.hpp): bgsim (and the
# tests, the benchmarks and the Python module) run them in their own process; bgsim-mpi, below,
# over the ranks of mpirun.
add_library(bgsim_ranks_local OBJECT sweep_ranks_local.cpp)
target_link_libraries(bgsim_ranks_local PUBLIC bgsim_commands PRIVATE bondgraph_warnings)
add_executable(bgsim main.cpp)
target_link_libraries(bgsim PRIVATE bgsim_ranks_local bondgraph_warnings)
# Start-up (issue 14): linked dynamically, bgsim maps 15 shared libraries and the loader resolves about
# 4100 relocations before main() (3.7 of the 4.2 million instructions of `bgsim --version`, and
# 195 page faults); linked statically, `--version` is 0.14 million instructions and 63 page
# faults (docs/performance.md). Sanitizers need the dynamic runtime, so they keep it; so does a
# build of shared libraries (BUILD_SHARED_LIBS), whose bgsim links them.
option(BONDGRAPH_STATIC_BGSIM "Link the bgsim executable statically (SUNDIALS, KLU, libstdc++, libc)" ON)
if(BONDGRAPH_STATIC_BGSIM AND BONDGRAPH_HAVE_STATIC_SUNDIALS AND NOT BONDGRAPH_SANITIZE AND
   NOT BUILD_SHARED_LIBS)
  set_target_properties(bgsim PROPERTIES BONDGRAPH_STATIC_SUNDIALS ON)
  target_link_options(bgsim PRIVATE -static)
endif()
target_compile_definitions(bgsim PRIVATE BGSIM_VERSION="${PROJECT_VERSION}")
install(TARGETS bgsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# Bash completion, read from bgsim's help when completing (tools/bgsim/bgsim-completion.bash).
install(FILES bgsim-completion.bash DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions
        RENAME bgsim)
# The man page, generated from `bgsim --help` by help2man (Debian's help2man, which
# tools/setup.sh installs), so that it says what the program says.
find_program(BONDGRAPH_HELP2MAN help2man)
if(BONDGRAPH_HELP2MAN)
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/bgsim.1
    COMMAND ${BONDGRAPH_HELP2MAN} --no-info --version-string=${PROJECT_VERSION}
            "--name=check, derive, simulate and analyse bond-graph models"
            -o ${CMAKE_CURRENT_BINARY_DIR}/bgsim.1 $<TARGET_FILE:bgsim>
    DEPENDS bgsim
    COMMENT "bgsim.1 from bgsim --help (help2man)")
  add_custom_target(bgsim_man ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/bgsim.1)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bgsim.1 DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(STATUS "help2man not found: no man page for bgsim (tools/setup.sh installs it)")
endif()
# The text form of equations, which the Python module shares (tools/python).
target_sources(bgsim_commands PRIVATE equations_text.cpp)

# bgsim-mpi: the same program with `bgsim sweep` spread over the ranks of mpirun (docs/sweeps.md).
# An executable of its own so that bgsim keeps its static link and its start-up (issue 14):
# OpenMPI is a dozen shared libraries, and mpirun starts every rank through them.
option(BONDGRAPH_MPI "Build bgsim-mpi when MPI is found" ON)
if(BONDGRAPH_MPI)
  find_package(MPI COMPONENTS CXX)
  if(MPI_CXX_FOUND)
    add_executable(bgsim-mpi main.cpp sweep_ranks_mpi.cpp)
    target_link_libraries(bgsim-mpi PRIVATE bgsim_commands MPI::MPI_CXX bondgraph_warnings)
    target_compile_definitions(bgsim-mpi PRIVATE BGSIM_VERSION="${PROJECT_VERSION}")
    install(TARGETS bgsim-mpi RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  else()
    message(STATUS "MPI not found: bgsim-mpi is not built (Debian: libopenmpi-dev)")
  endif()
endif()
