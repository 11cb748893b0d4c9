# server: the blendseg gRPC service. blendseg_server_lib holds everything but
# main(), so that the integration tests start exactly what blendseg-server
# runs. Include paths are relative to the project root ("server/server.h").

add_library(blendseg_server_lib STATIC
  auth.cc
  convert.cc
  job_pool.cc
  memory_guard.cc
  metrics.cc
  service.cc
  write_watchdog.cc
  server.cc)
target_include_directories(blendseg_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
# Debian's prometheus-cpp-dev: prometheus-cpp::pull is the HTTP endpoint
# (civetweb), ::core the metric types.
find_package(prometheus-cpp CONFIG REQUIRED)
target_link_libraries(blendseg_server_lib PUBLIC
  blendseg_lib blendseg_proto gRPC::grpc++ gRPC::grpc++_reflection spdlog::spdlog
  prometheus-cpp::core prometheus-cpp::pull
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

# The replaced global operator new/delete that charge each job's memory
# account (allocation_tracking.cc). An object library, linked into
# blendseg-server and the server tests only: nothing refers to it by name,
# so from an archive the linker would not be made to take it.
add_library(blendseg_allocation_tracking OBJECT allocation_tracking.cc)
target_link_libraries(blendseg_allocation_tracking PRIVATE blendseg_common)
target_link_libraries(blendseg-server PRIVATE blendseg_allocation_tracking)
