# The hostile-network sender (tests only): spoofed and malformed RTPS on a domain.
add_executable(formation_hostile hostile_sender.cpp)
target_link_libraries(formation_hostile PRIVATE formation::rtps CLI11::CLI11)
