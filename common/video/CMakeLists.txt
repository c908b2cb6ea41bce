# Video input (OpenCV videoio; no DDS): frames from a file or a camera device
# for the vision service. Its own target because videoio loads about 230
# shared libraries (GStreamer, FFmpeg), which only a process that reads video
# should pay for at start-up.
add_library(formation_video STATIC
  video_source.cpp)
add_library(formation::video ALIAS formation_video)
target_include_directories(formation_video PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_video PUBLIC opencv_core opencv_videoio)
