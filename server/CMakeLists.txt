# server: the blendseg gRPC service. blendseg_server_lib holds everything but
# main(), so that the integration tests start exactly what blendseg-server
# runs. Include paths are relative to the project root ("server/server.h").

add_library(blendseg_server_lib STATIC
  convert.cc
  job_pool.cc
  service.cc
  server.cc)
target_include_directories(blendseg_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(blendseg_server_lib PUBLIC
  blendseg_lib blendseg_proto gRPC::grpc++ gRPC::grpc++_reflection spdlog::spdlog
  absl::status absl::statusor absl::strings Threads::Threads)
set_source_files_properties(service.cc PROPERTIES
  COMPILE_DEFINITIONS BLENDSEG_VERSION="${PROJECT_VERSION}")

add_executable(blendseg-server main.cc)
target_link_libraries(blendseg-server PRIVATE blendseg_server_lib)

# The client's connection library (client/client.cc). client/CMakeLists.txt
# includes the same file; whichever comes first defines the target.
if(NOT TARGET blendseg_client_core)
  include(${PROJECT_SOURCE_DIR}/client/client_core.cmake)
endif()
