// The built blendseg-server (BLENDSEG_SERVER_PATH) under load receives
// SIGTERM: it drains (the jobs it accepted finish within the grace period),
// refuses what it cannot take with a status, and exits 0; no call is left
// without a final status.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "mesh/draco_codec.h"
#include "server/test_support.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

using Clock = std::chrono::steady_clock;

// A child blendseg-server whose stdout (the "listening on" line) goes to a
// file.
struct ServerProcess {
  pid_t pid = -1;
  std::string stdout_path;

  // The port of the "listening on HOST:PORT" line, once that line is
  // complete (0 before).
  int Port() const {
    std::ifstream in(stdout_path);
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // no newline yet: the line may still be growing
      const size_t colon = line.rfind(':');
      if (line.find("listening on") != std::string::npos && colon != std::string::npos) {
        return std::atoi(line.c_str() + colon + 1);
      }
    }
    return 0;
  }
};

ServerProcess Spawn(const std::vector<std::string>& args, const std::string& stdout_path) {
  ServerProcess p;
  p.stdout_path = stdout_path;
  std::remove(stdout_path.c_str());  // no stale port from an earlier run
  p.pid = fork();
  if (p.pid == 0) {
    FILE* out = std::freopen(stdout_path.c_str(), "w", stdout);
    FILE* err = std::freopen("/dev/null", "w", stderr);
    (void)out;
    (void)err;
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(BLENDSEG_SERVER_PATH));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(BLENDSEG_SERVER_PATH, argv.data());
    _exit(127);
  }
  return p;
}

// Waits for the child to exit within `limit`; its exit code, or -1 (killed
// when it did not exit in time).
int WaitExit(pid_t pid, std::chrono::milliseconds limit) {
  const Clock::time_point end = Clock::now() + limit;
  int status = 0;
  while (Clock::now() < end) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -1;
}

TEST(ServerBinaryTest, SigtermUnderLoadDrainsAcceptedJobsAndExitsZero) {
  const std::string out = ::testing::TempDir() + "/sigterm_server_stdout.txt";
  ServerProcess server = Spawn({"--listen", "127.0.0.1:0", "--workers", "2", "--max-queue", "4",
                                "--shutdown-grace-ms", "30000"},
                               out);
  ASSERT_GT(server.pid, 0);
  ASSERT_TRUE(testing::PollUntil([&] { return server.Port() > 0; }))
      << "the server did not print its port";

  RoundedBoxSpec spec;
  spec.edge_length = 2.0;  // ~13K faces: a few hundred ms per job
  const absl::StatusOr<std::string> draco = EncodeDraco(MakeRoundedBox(spec).mesh);
  ASSERT_TRUE(draco.ok());
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(*draco);

  client::ConnectionOptions options;
  options.target = absl::StrCat("127.0.0.1:", server.Port());
  options.timeout = std::chrono::seconds(60);
  absl::StatusOr<std::unique_ptr<client::Client>> client = client::Client::Connect(options);
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE(testing::PollUntil([&] { return (*client)->CheckHealth().ok(); }));

  constexpr int kCalls = 10;
  std::mutex mu;
  std::vector<absl::Status> statuses;
  std::atomic<int> progressed{0};
  std::vector<std::thread> callers;
  for (int i = 0; i < kCalls; ++i) {
    callers.emplace_back([&] {
      bool counted = false;
      absl::StatusOr<client::SegmentReply> reply =
          (*client)->Segment(request, [&](const v1::Progress&) {
            if (!counted) counted = true, ++progressed;
          });
      std::lock_guard<std::mutex> lock(mu);
      statuses.push_back(reply.status());
    });
  }
  // SIGTERM once jobs are running.
  ASSERT_TRUE(testing::PollUntil([&] { return progressed.load() >= 2; }));
  ASSERT_EQ(kill(server.pid, SIGTERM), 0);
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(WaitExit(server.pid, std::chrono::seconds(40)), 0);

  std::map<absl::StatusCode, int> codes;
  for (const absl::Status& s : statuses) ++codes[s.code()];
  ASSERT_EQ(statuses.size(), static_cast<size_t>(kCalls));
  // Every call ended: finished, refused for a full queue, or refused while
  // draining; the jobs that started all finished (the grace is long enough).
  for (const auto& [code, n] : codes) {
    EXPECT_TRUE(code == absl::StatusCode::kOk || code == absl::StatusCode::kResourceExhausted ||
                code == absl::StatusCode::kUnavailable)
        << absl::StatusCodeToString(code) << " x" << n;
  }
  EXPECT_GE(codes[absl::StatusCode::kOk], progressed.load());
}

}  // namespace
}  // namespace blendseg
