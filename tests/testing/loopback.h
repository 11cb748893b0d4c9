// loopback.h: a BlendSegServer started in-process on 127.0.0.1:0 with a
// connected reference client, and the small requests the server tests send,
// for test suites that do not need a fixture of their own.
//
// Header-only: link the test with blendseg_server_lib and
// blendseg_client_core.
#ifndef BLENDSEG_TESTS_TESTING_LOOPBACK_H_
#define BLENDSEG_TESTS_TESTING_LOOPBACK_H_

#include <chrono>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "server/server.h"
#include "server/test_support.h"

namespace blendseg::testing {

// LoopbackConfig listens on a free loopback port with few workers and a
// short queue, so that a test sees admission and stalls quickly.
inline server::ServerConfig LoopbackConfig(int workers = 2, int max_queue = 4) {
  server::ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = workers;
  config.max_queue = max_queue;
  config.shutdown_grace = std::chrono::milliseconds(5000);
  return config;
}

// Loopback owns a started server and a client connected to it.
struct Loopback {
  std::unique_ptr<server::BlendSegServer> server;
  std::string target;  // "127.0.0.1:<port>"
  std::unique_ptr<client::Client> client;
};

// ConnectTo connects a client to `target` whose every call has `timeout`.
inline absl::StatusOr<std::unique_ptr<client::Client>> ConnectTo(
    const std::string& target, std::chrono::milliseconds timeout = kWaitLimit) {
  client::ConnectionOptions options;
  options.target = target;
  options.timeout = timeout;
  return client::Client::Connect(options);
}

// StartLoopback starts the server (`runner` null = the real pipeline),
// connects a client with call timeout `timeout` and checks that health is
// SERVING. Errors: those of BlendSegServer::Start and Client::Connect, and
// UNAVAILABLE when the fresh server does not report SERVING.
inline absl::StatusOr<Loopback> StartLoopback(const server::ServerConfig& config,
                                              server::SegmentRunner runner = nullptr,
                                              std::chrono::milliseconds timeout = kWaitLimit) {
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> server =
      server::BlendSegServer::Start(config, std::move(runner));
  if (!server.ok()) return server.status();
  Loopback out;
  out.server = *std::move(server);
  out.target = absl::StrCat("127.0.0.1:", out.server->port());
  absl::StatusOr<std::unique_ptr<client::Client>> c = ConnectTo(out.target, timeout);
  if (!c.ok()) return c.status();
  out.client = *std::move(c);
  if (absl::Status health = out.client->CheckHealth(); !health.ok()) return health;
  return out;
}

// CubeRequest is an ordinary Segment request: the subdivided cube of
// MakeSubdividedCube(n) (12 n^2 faces) as a RawMesh, default options. The
// real pipeline segments n = 3 in milliseconds.
inline v1::SegmentRequest CubeRequest(int n = 3) {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(n));
  return request;
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_TESTING_LOOPBACK_H_
