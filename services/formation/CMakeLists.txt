# The `formation` command: sim, plot (and the tools built on the services).
add_executable(formation
  main.cpp
  sim_command.cpp
  plot_command.cpp
  vision_commands.cpp
  run_command.cpp
  launcher.cpp
  launch_sync.cpp
  record_analysis.cpp
  live_health.cpp
  delay_command.cpp
  check_command.cpp
  reproduce.cpp
  reproduce_command.cpp
  record_command.cpp
  export_command.cpp
  topic_command.cpp
  view_command.cpp
  play_command.cpp)
# libpng, not OpenCV imgcodecs, for the one PNG it writes: imgcodecs brings
# GDAL and DICOM libraries that cost every command 0.1 s to load.
find_package(PNG REQUIRED)
target_link_libraries(formation PRIVATE formation::sim formation::vision formation::scenario
  CLI11::CLI11 nlohmann_json::nlohmann_json PNG::PNG formation::proto formation::runtime formation::netem
  formation::view formation::mcap)
# `formation --version`: the version, the git commit the build was configured
# at (and whether the tree had changes) and the Fast DDS it was built with.
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} rev-parse --short=12 HEAD
  OUTPUT_VARIABLE formation_commit OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} status --porcelain --untracked-files=no
  OUTPUT_VARIABLE formation_dirty OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT formation_commit)
  set(formation_commit "unknown (not a git checkout)")
elseif(formation_dirty)
  string(APPEND formation_commit " with local changes")
endif()
target_compile_definitions(formation PRIVATE FORMATION_VERSION="${PROJECT_VERSION}"
  FORMATION_GIT_COMMIT="${formation_commit}" FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The plotting script ships beside the binary.
configure_file(plot_run.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/formation_plot.py COPYONLY)
configure_file(plot_delay.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/formation_plot_delay.py COPYONLY)
configure_file(reproduce_figures.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/formation_reproduce_figures.py COPYONLY)
if(FORMATION_BUILD_DDS)
  # `formation run` checks a Fast DDS profiles file before any process starts.
  target_link_libraries(formation PRIVATE formation::transport formation::record)
  target_compile_definitions(formation PRIVATE FORMATION_HAS_TRANSPORT)
endif()
install(TARGETS formation RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(PROGRAMS plot_run.py DESTINATION ${CMAKE_INSTALL_BINDIR} RENAME formation_plot.py)
install(PROGRAMS plot_delay.py DESTINATION ${CMAKE_INSTALL_BINDIR} RENAME formation_plot_delay.py)
install(PROGRAMS reproduce_figures.py DESTINATION ${CMAKE_INSTALL_BINDIR} RENAME formation_reproduce_figures.py)
