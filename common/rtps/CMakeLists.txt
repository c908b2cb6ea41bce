# The RTPS wire, read without Fast DDS: the guard that refuses datagrams whose
# submessages Fast DDS 2.9 would mishandle (formation/rtps/guard.h). No DDS, no
# clock, no printing: the transport puts it in front of Fast DDS's receiver.
add_library(formation_rtps STATIC guard.cpp message.cpp)
add_library(formation::rtps ALIAS formation_rtps)
target_include_directories(formation_rtps PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
