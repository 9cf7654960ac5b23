# The Python module `bondgraph` (docs/python.md): pybind11 bindings of the library and the parser,
# built when pybind11, Python's headers and NumPy are found, and skipped (with a note) otherwise.
option(BONDGRAPH_PYTHON "Build the Python module when pybind11, Python and NumPy are found" ON)
if(NOT BONDGRAPH_PYTHON)
  return()
endif()
# An extension built with AddressSanitizer loads only into a python that has the ASan runtime
# preloaded (LD_PRELOAD=libasan.so, with leak reports from the interpreter itself), so the
# sanitized build leaves the module out; the Release build builds and tests it.
if(BONDGRAPH_SANITIZE OR BONDGRAPH_FUZZ)
  message(STATUS "Python module: not built under sanitizers (a plain python cannot load it)")
  return()
endif()

# The interpreter: the one given with -DPython3_EXECUTABLE=..., else the first of `python3` on
# PATH and Debian's /usr/bin/python3 that imports numpy (a python3 from pyenv or a virtual
# environment can come first on PATH without the NumPy that python3-numpy installs for Debian's).
if(NOT Python3_EXECUTABLE)
  find_program(bondgraph_path_python3 NAMES python3 NO_CACHE)
  foreach(candidate IN ITEMS "${bondgraph_path_python3}" /usr/bin/python3)
    if(candidate AND EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import numpy" RESULT_VARIABLE rc
                      OUTPUT_QUIET ERROR_QUIET)
      if(rc EQUAL 0)
        set(Python3_EXECUTABLE "${candidate}" CACHE FILEPATH "The Python interpreter of the bondgraph module")
        break()
      endif()
    endif()
  endforeach()
endif()
find_package(Python3 3.8 COMPONENTS Interpreter Development.Module NumPy)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG)
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "Python module: not built (needs Python 3 with its headers and NumPy, and "
                 "pybind11: Debian python3-dev python3-numpy pybind11-dev, see tools/setup.sh)")
  return()
endif()
message(STATUS "Python module: built for ${Python3_EXECUTABLE} (Python ${Python3_VERSION})")

# The package: bondgraph/__init__.py and the rest of the Python side beside the extension
# bondgraph/_core, laid out in the build tree as installed, so that tests import it from here.
pybind11_add_module(bondgraph_python MODULE NO_EXTRAS bindings.cpp)
set_target_properties(bondgraph_python PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/bondgraph)
target_link_libraries(bondgraph_python PRIVATE bondgraph::bondgraph bondgraph::parser bgsim_ranks_local
                                               bondgraph_warnings)
target_compile_definitions(bondgraph_python PRIVATE BONDGRAPH_PYTHON_VERSION="${PROJECT_VERSION}")
# The module shares the commands' random-road RMS and equations text, so their static library is
# linked into a shared object and needs position-independent code.
set_property(TARGET bgsim_commands bgsim_ranks_local PROPERTY POSITION_INDEPENDENT_CODE ON)
set(bondgraph_python_sources __init__.py)
foreach(f IN LISTS bondgraph_python_sources)
  configure_file(bondgraph/${f} ${CMAKE_CURRENT_BINARY_DIR}/bondgraph/${f} COPYONLY)
endforeach()
set(BONDGRAPH_PYTHON_BUILD_DIR ${CMAKE_CURRENT_BINARY_DIR} CACHE INTERNAL "")
set(BONDGRAPH_PYTHON_EXECUTABLE ${Python3_EXECUTABLE} CACHE INTERNAL "")

# Installed into the interpreter's site directory under the install prefix, so that the prefix's
# python finds it: lib/python3.X/dist-packages for Debian's python (on its sys.path for the
# prefixes /usr and /usr/local), lib/python3.X/site-packages for others. Relative to the prefix,
# so that `cmake --install --prefix DIR` puts it under DIR (then PYTHONPATH=DIR/...).
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c
    "import sys; d = 'dist-packages' if any(p.endswith('dist-packages') for p in sys.path) else 'site-packages'; print(f'lib/python{sys.version_info[0]}.{sys.version_info[1]}/{d}')"
  OUTPUT_VARIABLE bondgraph_python_site OUTPUT_STRIP_TRAILING_WHITESPACE)
set(BONDGRAPH_PYTHON_INSTALL_DIR "${bondgraph_python_site}" CACHE STRING
    "Where `cmake --install` puts the Python package bondgraph (relative to the prefix, or absolute)")
install(TARGETS bondgraph_python LIBRARY DESTINATION ${BONDGRAPH_PYTHON_INSTALL_DIR}/bondgraph)
# With shared libraries the installed module finds libbondgraph beside it, relative to itself
# ($ORIGIN up from the package folder to the prefix's library folder), wherever the prefix is.
if(BUILD_SHARED_LIBS AND NOT IS_ABSOLUTE "${BONDGRAPH_PYTHON_INSTALL_DIR}")
  file(RELATIVE_PATH bondgraph_python_to_lib "/prefix/${BONDGRAPH_PYTHON_INSTALL_DIR}/bondgraph"
       "/prefix/${CMAKE_INSTALL_LIBDIR}")
  set_target_properties(bondgraph_python PROPERTIES INSTALL_RPATH "$ORIGIN/${bondgraph_python_to_lib}")
endif()
foreach(f IN LISTS bondgraph_python_sources)
  install(FILES bondgraph/${f} DESTINATION ${BONDGRAPH_PYTHON_INSTALL_DIR}/bondgraph)
endforeach()
