# The live view service (executable formation_view): main + node (DDS) + server
# (websocketpp: HTTP and WebSocket on one port) + the web page, compiled in.
# websocketpp: header-only on Boost.Asio (Debian libwebsocketpp-dev); the
# server Foxglove's own C++ bridge is built on.
set(view_assets ${CMAKE_CURRENT_BINARY_DIR}/view_assets.h)
add_custom_command(OUTPUT ${view_assets}
  COMMAND ${CMAKE_COMMAND} -DOUT=${view_assets} -DINDEX=${CMAKE_CURRENT_SOURCE_DIR}/web/index.html
          -DJS=${CMAKE_CURRENT_SOURCE_DIR}/web/view.js -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS web/index.html web/view.js embed_assets.cmake
  COMMENT "Embedding the view's web page")
add_executable(view_service main.cpp view_node.cpp view_server.cpp ${view_assets})
set_target_properties(view_service PROPERTIES OUTPUT_NAME formation_view)
target_include_directories(view_service PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(view_service PRIVATE formation::view formation::record formation::transport formation::runtime
  formation::proto Boost::headers Threads::Threads)
install(TARGETS view_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
