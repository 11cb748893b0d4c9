# client: the reference CLI `blendseg` and the library the tests drive.
# blendseg_client_core (client.h / client.cc, the gRPC connection) comes from
# client_core.cmake.
if(NOT TARGET blendseg_client_core)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client_core.cmake)
    include(${CMAKE_CURRENT_SOURCE_DIR}/client_core.cmake)
  endif()
endif()

# The viewer page (client/view/view.html + view.js) is compiled in, so that
# `blendseg view` needs no installed template.
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/view_assets.cc
  COMMAND ${CMAKE_COMMAND} -DHTML=${CMAKE_CURRENT_SOURCE_DIR}/view/view.html
          -DJS=${CMAKE_CURRENT_SOURCE_DIR}/view/view.js
          -DOUT=${CMAKE_CURRENT_BINARY_DIR}/view_assets.cc
          -P ${CMAKE_CURRENT_SOURCE_DIR}/view/embed_assets.cmake
  DEPENDS view/view.html view/view.js view/embed_assets.cmake
  COMMENT "Embedding the viewer page")

add_library(blendseg_client_lib STATIC
  bench_command.cc
  cli.cc
  edit_command.cc
  json_writer.cc
  load_command.cc
  option_path.cc
  progress.cc
  result_json.cc
  segment_command.cc
  segmentation_ply.cc
  trajectories_ply.cc
  view_command.cc
  ${CMAKE_CURRENT_BINARY_DIR}/view_assets.cc)
target_include_directories(blendseg_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/view)
target_compile_definitions(blendseg_client_lib PRIVATE BLENDSEG_VERSION="${PROJECT_VERSION}")
target_link_libraries(blendseg_client_lib PUBLIC
  blendseg_client_core blendseg_lib blendseg_proto
  absl::status absl::statusor absl::strings Threads::Threads)

add_executable(blendseg main.cc)
target_link_libraries(blendseg PRIVATE blendseg_client_lib)
