# client: the reference CLI `blendseg` and the library the tests drive.
# blendseg_client_core (client.h / client.cc, the gRPC connection) comes from
# client_core.cmake.
if(NOT TARGET blendseg_client_core)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client_core.cmake)
    include(${CMAKE_CURRENT_SOURCE_DIR}/client_core.cmake)
  endif()
endif()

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
  trajectories_ply.cc)
target_include_directories(blendseg_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(blendseg_client_lib PRIVATE BLENDSEG_VERSION="${PROJECT_VERSION}")
target_link_libraries(blendseg_client_lib PUBLIC
  blendseg_client_core blendseg_lib blendseg_proto
  absl::status absl::statusor absl::strings Threads::Threads)

add_executable(blendseg main.cc)
target_link_libraries(blendseg PRIVATE blendseg_client_lib)
