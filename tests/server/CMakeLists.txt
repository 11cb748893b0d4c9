# tests/server: the gRPC adapter (server/): request/result conversion, the
# job pool, and the whole service started in-process and driven by the
# reference client's connection library (client/client.h).

# Unit tests: protobuf <-> lib conversion, result splitting, status mapping.
blendseg_add_test(convert_test
  SOURCES convert_test.cc
  LIBS blendseg_server_lib
  LABELS server)

# Unit tests: job admission, FIFO order, dropping and shutdown.
blendseg_add_test(job_pool_test
  SOURCES job_pool_test.cc
  LIBS blendseg_server_lib
  LABELS server)

# Integration: BlendSegServer on 127.0.0.1:0 against blendseg::client::Client.
blendseg_add_test(service_test
  SOURCES service_test.cc
  LIBS blendseg_server_lib blendseg_client_core
  LABELS server integration)
