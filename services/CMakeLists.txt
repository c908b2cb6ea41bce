add_subdirectory(formation)
