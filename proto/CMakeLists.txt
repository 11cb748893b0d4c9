# blendseg_proto: the generated messages and gRPC stubs of the public API,
# plus grpc.health.v1 for the client's health probe. Server and client link it.
set(BLENDSEG_PROTO_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(HEALTH_PROTO_DIR /usr/share/grpc-proto)

set(api_proto ${CMAKE_CURRENT_SOURCE_DIR}/blendseg/v1/blendseg.proto)
set(health_proto ${HEALTH_PROTO_DIR}/grpc/health/v1/health.proto)
set(gen_srcs
  ${BLENDSEG_PROTO_GEN}/blendseg/v1/blendseg.pb.cc
  ${BLENDSEG_PROTO_GEN}/blendseg/v1/blendseg.grpc.pb.cc
  ${BLENDSEG_PROTO_GEN}/grpc/health/v1/health.pb.cc
  ${BLENDSEG_PROTO_GEN}/grpc/health/v1/health.grpc.pb.cc)
set(gen_hdrs
  ${BLENDSEG_PROTO_GEN}/blendseg/v1/blendseg.pb.h
  ${BLENDSEG_PROTO_GEN}/blendseg/v1/blendseg.grpc.pb.h
  ${BLENDSEG_PROTO_GEN}/grpc/health/v1/health.pb.h
  ${BLENDSEG_PROTO_GEN}/grpc/health/v1/health.grpc.pb.h)

add_custom_command(
  OUTPUT ${gen_srcs} ${gen_hdrs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${BLENDSEG_PROTO_GEN}
  COMMAND protobuf::protoc
          --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${BLENDSEG_PROTO_GEN} --grpc_out=${BLENDSEG_PROTO_GEN}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          ${api_proto}
  COMMAND protobuf::protoc
          --proto_path=${HEALTH_PROTO_DIR}
          --cpp_out=${BLENDSEG_PROTO_GEN} --grpc_out=${BLENDSEG_PROTO_GEN}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          ${health_proto}
  DEPENDS ${api_proto} ${health_proto} protobuf::protoc gRPC::grpc_cpp_plugin
  COMMENT "Generating blendseg and health protos")

add_library(blendseg_proto STATIC ${gen_srcs})
target_include_directories(blendseg_proto PUBLIC ${BLENDSEG_PROTO_GEN})
target_link_libraries(blendseg_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_compile_options(blendseg_proto PRIVATE -w)
