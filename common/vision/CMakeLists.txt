# Vision: synthetic panoramic camera, HSV blob detector (OpenCV core and imgproc; no DDS).
add_library(formation_vision STATIC
  synthetic_camera.cpp
  blob_detector.cpp
  scene.cpp)
add_library(formation::vision ALIAS formation_vision)
target_include_directories(formation_vision PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_vision PUBLIC formation::scenario formation::core
  opencv_core opencv_imgproc)
