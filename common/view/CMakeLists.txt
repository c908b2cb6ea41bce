# The live view's pure parts: what it shows of a run (view_model), the Foxglove
# WebSocket protocol's messages and one client's subscriptions (foxglove), and
# the 3D scene in Foxglove's schemas (scene), the channels a run is shown on
# (channels: the view's and an MCAP export's). No DDS, no sockets, no clock.
add_library(formation_view STATIC view_model.cpp foxglove.cpp scene.cpp channels.cpp)
add_library(formation::view ALIAS formation_view)
target_include_directories(formation_view PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_view PUBLIC formation::core formation::proto Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
