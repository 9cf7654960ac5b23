add_subdirectory(bgsim)
