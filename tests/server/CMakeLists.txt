# tests/server: the gRPC adapter (server/): request/result conversion, the
# job pool, and the whole service started in-process and driven by the
# reference client's connection library (client/client.h).

# Unit tests: protobuf <-> lib conversion, result splitting, status mapping.
blendseg_add_test(convert_test
  SOURCES convert_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking
  LABELS server)

# Unit tests: job admission, FIFO order, dropping and shutdown.
blendseg_add_test(job_pool_test
  SOURCES job_pool_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking
  LABELS server)

# Integration: BlendSegServer on 127.0.0.1:0 against blendseg::client::Client.
blendseg_add_test(service_test
  SOURCES service_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Unit + loopback: token files, TLS, mutual TLS and bearer tokens (a
# throwaway PKI made with the openssl command line, test_certs.h).
blendseg_add_test(security_test
  SOURCES security_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Loopback: connection age (GOAWAY, grace) and client-side round_robin over
# two servers.
blendseg_add_test(connection_test
  SOURCES connection_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Loopback HTTP: the Prometheus endpoint scraped after real calls.
blendseg_add_test(metrics_test
  SOURCES metrics_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Unit + loopback: the memory estimate, --max-memory sizes, the cgroup
# limit on a fake tree, reservations, and admission with a tiny budget.
blendseg_add_test(memory_guard_test
  SOURCES memory_guard_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Unit: MemoryAccount charged by server/allocation_tracking.cc's operator
# new/delete (limits, frees on other threads, ParallelFor's TBB threads).
blendseg_add_test(memory_account_test
  SOURCES memory_account_test.cc
  LIBS blendseg_common blendseg_allocation_tracking
  LABELS server)

# Not a test: measure_memory.sh --raw sends meshes with it. Built on demand
# (cmake --build DIR --target raw_segment_tool).
add_executable(raw_segment_tool EXCLUDE_FROM_ALL raw_segment_tool.cc)
target_link_libraries(raw_segment_tool PRIVATE blendseg_client_core blendseg_lib)

# The built blendseg-server under load gets SIGTERM: drains, exits 0.
blendseg_add_test(server_sigterm_test
  SOURCES sigterm_test.cc
  LIBS blendseg_client_core blendseg_shapes blendseg_mesh
  LABELS server integration)
target_compile_definitions(server_sigterm_test PRIVATE
  BLENDSEG_SERVER_PATH="$<TARGET_FILE:blendseg-server>")
add_dependencies(server_sigterm_test blendseg-server)

# The option range table against the proto, and loopback: every option out
# of range, NaN or infinite, and oversized patch_ids, refused before queueing.
blendseg_add_test(option_validation_test
  SOURCES option_validation_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking
  LABELS server integration)

# Conversion + loopback: the Edit RPC (validation, errors, cancellation,
# deadlines, the queue, and a whole edit of a rounded box).
blendseg_add_test(edit_service_test
  SOURCES edit_service_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core blendseg_shapes
  LABELS server integration)

# Loopback, the real pipeline: a client that cancels, or whose deadline
# passes, in every stage of a Segment and an Edit job; the worker must be free
# within 100 ms. One ctest test for the whole binary (blendseg_add_test would
# make one process per case): the cases of a suite share one server and one
# warm-up job per RPC that measures when each stage starts and how long it
# runs. ~35 s on 2 cores.
add_executable(stage_cancel_test stage_cancel_test.cc)
target_include_directories(stage_cancel_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(stage_cancel_test PRIVATE
  blendseg_server_lib blendseg_allocation_tracking blendseg_client_core blendseg_shapes
  GTest::gmock_main)
add_test(NAME stage_cancel_test COMMAND stage_cancel_test)
set_tests_properties(stage_cancel_test PROPERTIES LABELS "server;integration" TIMEOUT 300)

# Loopback, the real pipeline: a Segment job whose mesh and options make a
# stage run for minutes is stopped there by its deadline or a cancel; the
# worker must be free within 100 ms.
blendseg_add_test(option_cancel_test
  SOURCES option_cancel_test.cc
  LIBS blendseg_server_lib blendseg_client_core
  LABELS server integration)

# Loopback: calls whose client deadline (over a second: gRPC rounds the
# timeout it sends up) passes while their job runs or waits are recorded
# DEADLINE_EXCEEDED; a cancel shortly before the deadline stays CANCELLED.
blendseg_add_test(deadline_test
  SOURCES deadline_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core
  LABELS server integration)

# Loopback: a client that stops reading keeps its memory reservation until
# the server's max write stall cancels its call; concurrent streams per
# connection are capped; keepalive ends the calls of a peer that is gone.
blendseg_add_test(stream_limits_test
  SOURCES stream_limits_test.cc
  LIBS blendseg_server_lib blendseg_client_core
  LABELS server integration)

# Loopback, the real pipeline, one worker: hostile requests (malformed Draco,
# absurd coordinates, degenerate meshes, every option at NaN/inf/0/negative/
# huge, absurd edit profiles and id lists) are answered with an expected
# status within a time bound, and the server keeps serving; with lib's option
# range table, every option at both ends of its range and just outside. One
# ctest per case; cases waiting for another change of the hardening issue
# skip (testing/hostile_case.h, kLanded).
blendseg_add_test(hostile_test
  SOURCES hostile_test.cc hostile_ranges_test.cc
  LIBS blendseg_server_lib blendseg_allocation_tracking blendseg_client_core blendseg_shapes
       blendseg_option_ranges
  LABELS server integration)

# Not a test: how long RunSegmentation overruns its deadline for a mesh and
# options (cancel_probe_tool.cc). Built on demand.
add_executable(cancel_probe_tool EXCLUDE_FROM_ALL cancel_probe_tool.cc)
target_link_libraries(cancel_probe_tool PRIVATE blendseg_server_lib blendseg_client_lib)
