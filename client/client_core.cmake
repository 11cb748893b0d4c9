# blendseg_client_core: the client's connection library (client.cc, declared
# in client.h), shared by the CLI and the server's integration tests. Both
# client/CMakeLists.txt and server/CMakeLists.txt include this file; the
# guard makes the second include a no-op.
if(TARGET blendseg_client_core)
  return()
endif()

add_library(blendseg_client_core STATIC ${CMAKE_CURRENT_LIST_DIR}/client.cc)
target_include_directories(blendseg_client_core PUBLIC ${PROJECT_SOURCE_DIR}/client)
target_link_libraries(blendseg_client_core PUBLIC
  blendseg_proto gRPC::grpc++ absl::status absl::statusor absl::strings)
