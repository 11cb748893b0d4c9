// hostile_case.h: the machinery of the hostile-request suite
// (tests/server/hostile_test.cc, hostile_ranges_test.cc): one HostileCase
// per request, the fixture that sends it to a one-worker loopback server
// with the real pipeline, the bounds, and the switch of the cases that wait
// for another change of the hardening issue. See hostile_test.cc.
#ifndef BLENDSEG_TESTS_TESTING_HOSTILE_CASE_H_
#define BLENDSEG_TESTS_TESTING_HOSTILE_CASE_H_

#include <cctype>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <memory>
#include <ostream>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/status/status.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "mesh/mesh.h"
#include "server/test_support.h"
#include "shapes/shapes.h"
#include "testing/loopback.h"
#include "testing/status_matchers.h"

namespace blendseg::server::hostile {

using ::blendseg::testing::CubeRequest;
using ::blendseg::testing::IsOk;
using ::blendseg::testing::ToRawMesh;
using Clock = std::chrono::steady_clock;
using Code = absl::StatusCode;
using std::chrono::milliseconds;

// ---------------------------------------------------------------------------
// Changes of the hardening issue that other branches make. A case that needs
// one is skipped until its kLanded entry is true.

enum class Fix {
  kNone,
  // h/validation: option ranges, NaN/inf refused, one validation in lib,
  // O(n log n) pre-queue checks.
  kValidation,
  // h/memory: real per-job memory bounds, Draco header counts checked
  // against the limits before decoding, --max-vertices.
  kMemory,
  // h/time: cancellation within 100 ms whatever the options,
  // --max-job-seconds, unreferenced / outlier vertices.
  kTime,
  // Found by this suite or the fuzzers, in no change of the issue yet.
  kUnassigned,
};

// Set an entry to true when that change is merged (it must make its cases
// pass).
inline constexpr bool kLanded[] = {
    /*kNone=*/true,
    /*kValidation=*/true,
    /*kMemory=*/true,
    /*kTime=*/true,
    /*kUnassigned=*/false,
};

inline const char* FixName(Fix fix) {
  switch (fix) {
    case Fix::kNone: return "none";
    case Fix::kValidation: return "the validation change (h/validation)";
    case Fix::kMemory: return "the memory-bounds change (h/memory)";
    case Fix::kTime: return "the cancellation/time change (h/time)";
    case Fix::kUnassigned: return "a fix (no change of the issue has it yet)";
  }
  return "?";
}

inline bool RunPending() {
  const char* value = std::getenv("BLENDSEG_HOSTILE_PENDING");
  return value != nullptr && std::string(value) == "1";
}

// ---------------------------------------------------------------------------
// Bounds. Generous for a loaded 2-core machine: the requests are small, and
// each bound is 10-100 times what a correct server needs.

// A hostile Segment request is answered within this, an Edit (two
// segmentations and the edit of a 3,296-face box: ~0.7 s on an idle core,
// 2.7 s on a loaded one) within kEditAnswerBound.
inline constexpr milliseconds kAnswerBound{5000};
inline constexpr milliseconds kEditAnswerBound{15000};
// After it, the next ordinary request is served within this.
inline constexpr milliseconds kFollowUpBound{3000};
// Deadline of the hostile call itself: past it the server is stalled.
inline constexpr milliseconds kCallDeadline{30000};
// The server's memory budget (ServerConfig::max_memory_bytes).
inline constexpr uint64_t kMemoryBudgetBytes = uint64_t{1} << 30;
// Default growth of the process's peak RSS (server and client share it).
inline constexpr int64_t kDefaultRssGrowthMb = 1024;

// PeakRssMb is VmHWM of this process, MB; -1 when /proc is not readable.
inline int64_t PeakRssMb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::strtoll(line.c_str() + 6, nullptr, 10) / 1024;
  }
  return -1;
}

// ---------------------------------------------------------------------------
// Cases.

inline const std::set<Code>& Processable() {
  static const std::set<Code>* const codes = new std::set<Code>{
      Code::kOk, Code::kInvalidArgument, Code::kFailedPrecondition, Code::kResourceExhausted};
  return *codes;
}
inline const std::set<Code>& Refused() {
  static const std::set<Code>* const codes = new std::set<Code>{Code::kInvalidArgument};
  return *codes;
}
inline const std::set<Code>& EditOutcomes() {
  static const std::set<Code>* const codes =
      new std::set<Code>{Code::kOk, Code::kInvalidArgument, Code::kFailedPrecondition,
                         Code::kNotFound, Code::kResourceExhausted};
  return *codes;
}

struct HostileCase {
  std::string name;  // the test's name: letters, digits and _
  // Exactly one of the two builds the request (lazily: some are megabytes).
  std::function<v1::SegmentRequest()> segment;
  std::function<v1::EditRequest()> edit;
  std::set<Code> expected;
  // An error's message must contain this ("" = any message).
  std::string names;
  Fix pending = Fix::kNone;
  std::string finding;  // what fails until `pending` lands
  milliseconds bound = kAnswerBound;
  int64_t rss_growth_mb = kDefaultRssGrowthMb;
};

// gtest prints a parameter in failure messages; the name says which case.
inline void PrintTo(const HostileCase& c, std::ostream* os) { *os << c.name; }

inline HostileCase SegmentCase(std::string name, std::function<v1::SegmentRequest()> build,
                        std::set<Code> expected, std::string names = "") {
  HostileCase c;
  c.name = std::move(name);
  c.segment = std::move(build);
  c.expected = std::move(expected);
  c.names = std::move(names);
  return c;
}

inline HostileCase EditCase(std::string name, std::function<v1::EditRequest()> build,
                     std::set<Code> expected, std::string names = "") {
  HostileCase c;
  c.name = std::move(name);
  c.edit = std::move(build);
  c.bound = kEditAnswerBound;
  c.expected = std::move(expected);
  c.names = std::move(names);
  return c;
}

inline HostileCase Pending(HostileCase c, Fix fix, std::string finding) {
  c.pending = fix;
  c.finding = std::move(finding);
  return c;
}

// ---------------------------------------------------------------------------
// Meshes.

// A rounded box small enough to segment in well under a second, with blends
// (cylinder fillets, sphere corners) between fitted planes, so that every
// stage, blend fitting and editing included, has work to do.
inline const Mesh& BlendBox() {
  static const Mesh* const mesh = [] {
    RoundedBoxSpec spec;
    spec.size = Eigen::Vector3d(20, 16, 14);
    spec.radius = 4;
    spec.edge_length = 1;
    return new Mesh(MakeRoundedBox(spec).mesh);
  }();
  return *mesh;
}

inline Mesh Scaled(const Mesh& mesh, double scale, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
  Mesh out = mesh;
  for (Eigen::Vector3d& p : out.positions) p = p * scale + offset;
  return out;
}

// Both meshes in one, the second's indices shifted.
inline Mesh Joined(const Mesh& a, const Mesh& b) {
  Mesh out = a;
  const int32_t base = static_cast<int32_t>(a.positions.size());
  out.positions.insert(out.positions.end(), b.positions.begin(), b.positions.end());
  for (const Triangle& t : b.faces) out.faces.push_back({t[0] + base, t[1] + base, t[2] + base});
  return out;
}

inline Mesh MeshOf(std::vector<Eigen::Vector3d> positions, std::vector<Triangle> faces) {
  Mesh mesh;
  mesh.positions = std::move(positions);
  mesh.faces = std::move(faces);
  return mesh;
}

inline v1::SegmentRequest RawRequest(const Mesh& mesh) {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(mesh);
  return request;
}

inline v1::SegmentRequest DracoRequest(std::string bytes) {
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(std::move(bytes));
  return request;
}

inline std::string TestName(std::string text) {
  for (char& c : text) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return text;
}

inline v1::EditRequest SetRadiusOnBlendBox(double radius = 3.0) {
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(BlendBox());
  request.mutable_set_radius()->set_radius(radius);
  return request;
}

// ---------------------------------------------------------------------------
// The fixture and the one test every case runs.

class HostileTest : public ::testing::TestWithParam<HostileCase> {
 protected:
  void SetUp() override {
    // A memory budget, as blendseg-server takes from its cgroup: jobs are
    // admitted against their estimate and held to their reservation.
    server::ServerConfig config = testing::LoopbackConfig(/*workers=*/1, /*max_queue=*/4);
    config.max_memory_bytes = kMemoryBudgetBytes;
    absl::StatusOr<testing::Loopback> loopback =
        testing::StartLoopback(config, nullptr, kCallDeadline);
    ASSERT_THAT(loopback, IsOk());
    loopback_ = *std::move(loopback);
    absl::StatusOr<std::unique_ptr<client::Client>> follow_up =
        testing::ConnectTo(loopback_.target, kFollowUpBound);
    ASSERT_THAT(follow_up, IsOk());
    follow_up_ = *std::move(follow_up);
  }

  void TearDown() override {
    if (stalled_) {
      // Shutdown would wait for a job that does not stop: leave the server
      // to the process's exit rather than hang the test binary.
      (void)loopback_.server.release();
    }
  }

  // ExpectStillServing: health SERVING and the ordinary cube segmented in
  // time. Marks the server stalled otherwise.
  void ExpectStillServing() {
    EXPECT_THAT(follow_up_->CheckHealth(), IsOk()) << "health after the hostile request";
    const Clock::time_point start = Clock::now();
    const absl::StatusOr<client::SegmentReply> reply = follow_up_->Segment(CubeRequest());
    const auto elapsed = std::chrono::duration_cast<milliseconds>(Clock::now() - start);
    if (!reply.ok()) stalled_ = true;
    EXPECT_THAT(reply, IsOk()) << "the ordinary request after the hostile one, " << elapsed.count()
                               << " ms";
    EXPECT_LT(elapsed, kFollowUpBound);
  }

  testing::Loopback loopback_;
  std::unique_ptr<client::Client> follow_up_;
  bool stalled_ = false;
};

inline std::string CaseName(const ::testing::TestParamInfo<HostileCase>& info) {
  return TestName(info.param.name);
}

}  // namespace blendseg::server::hostile

#endif  // BLENDSEG_TESTS_TESTING_HOSTILE_CASE_H_
