add_subdirectory(bgsim)
add_subdirectory(python)
