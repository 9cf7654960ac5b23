# Installs the build tree's package into WORK_DIR/prefix and builds and runs the consumer against it.
file(REMOVE_RECURSE ${WORK_DIR})
function(run)
  execute_process(COMMAND ${ARGV} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGV}\n${out}\n${err}")
  endif()
  message("${out}")
endfunction()
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix)
set(flags "")
if(SANITIZE)
  set(flags "-fsanitize=address,undefined")
endif()
run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/build
    -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_CXX_COMPILER=${CXX_COMPILER}
    -DCMAKE_CXX_FLAGS=${flags} -DCMAKE_EXE_LINKER_FLAGS=${flags} -DCMAKE_BUILD_TYPE=Release)
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/consumer)

# The same program through the installed bondgraph.pc, as a Makefile would build it with
# `c++ main.cpp $(pkg-config --cflags --libs bondgraph)`.
find_program(PKG_CONFIG NAMES pkg-config pkgconf REQUIRED)
file(GLOB pc_dirs LIST_DIRECTORIES true ${WORK_DIR}/prefix/lib*/pkgconfig ${WORK_DIR}/prefix/lib/*/pkgconfig)
string(REPLACE ";" ":" pc_path "${pc_dirs}")
set(ENV{PKG_CONFIG_PATH} "${pc_path}")
function(pkg_config out)
  execute_process(COMMAND ${PKG_CONFIG} ${ARGN} bondgraph RESULT_VARIABLE rc OUTPUT_VARIABLE text
                  ERROR_VARIABLE err OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "pkg-config ${ARGN} bondgraph failed (PKG_CONFIG_PATH=${pc_path}): ${err}")
  endif()
  set(${out} "${text}" PARENT_SCOPE)
endfunction()
pkg_config(pc_version --modversion)
pkg_config(pc_flags --cflags --libs)
separate_arguments(pc_flags UNIX_COMMAND "${pc_flags}")
separate_arguments(sanitize_flags UNIX_COMMAND "${flags}")
run(${CXX_COMPILER} ${sanitize_flags} -O1 ${SOURCE_DIR}/main.cpp "-DEXPECTED_VERSION=\"${pc_version}\""
    ${pc_flags} -o ${WORK_DIR}/consumer-pkg-config)
# With shared libraries (BUILD_SHARED_LIBS) under a prefix the loader does not search, a program
# linked by pkg-config finds them as its user would: through LD_LIBRARY_PATH (pkg-config gives
# no run path; CMake's imported targets do).
pkg_config(pc_libdir --variable=libdir)
run(${CMAKE_COMMAND} -E env "LD_LIBRARY_PATH=${pc_libdir}" ${WORK_DIR}/consumer-pkg-config)

# The Python package, where `cmake --install` put it under the prefix (when the build has it).
if(PYTHON AND PYTHON_SITE AND NOT IS_ABSOLUTE "${PYTHON_SITE}")
  set(ENV{PYTHONPATH} "${WORK_DIR}/prefix/${PYTHON_SITE}")
  run(${PYTHON} ${SOURCE_DIR}/installed_python.py "${WORK_DIR}/prefix/${PYTHON_SITE}")
endif()
