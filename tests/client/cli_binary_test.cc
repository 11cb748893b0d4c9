// End-to-end tests of the built `blendseg` executable (BLENDSEG_CLI_PATH)
// against an in-process server running the real pipeline: exit codes, output
// files and the error line.
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client/json_value.h"
#include "mesh/mesh_io.h"
#include "server/server.h"
#include "server/test_certs.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using ::blendseg::testing::ParseJsonFile;
using ::testing::HasSubstr;

struct CliResult {
  int code = -1;
  std::string out, err;
};

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Quote(const std::string& s) {
  std::string q = "'";
  for (const char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

class CliBinaryTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    server::ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.workers = 2;
    absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s = server::BlendSegServer::Start(config);
    ASSERT_THAT(s, IsOk());
    server_ = s->release();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }
  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("blendseg_cli_bin_", getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::string Target() const { return absl::StrCat("127.0.0.1:", server_->port()); }

  // Runs the binary with `args` (stdout and stderr captured to files) and
  // BLENDSEG_AUTH_TOKEN set to `auth_token_env` (unset when empty).
  CliResult Blendseg(const std::vector<std::string>& args,
                     const std::string& auth_token_env = "") const {
    std::string cmd = auth_token_env.empty()
                          ? std::string("env -u BLENDSEG_AUTH_TOKEN ")
                          : absl::StrCat("env BLENDSEG_AUTH_TOKEN=", Quote(auth_token_env), " ");
    cmd += Quote(BLENDSEG_CLI_PATH);
    for (const std::string& a : args) cmd += " " + Quote(a);
    const std::string out = Path("stdout.txt"), err = Path("stderr.txt");
    cmd += " >" + Quote(out) + " 2>" + Quote(err) + " </dev/null";
    CliResult r;
    const int rc = std::system(cmd.c_str());
    r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    r.out = Slurp(out);
    r.err = Slurp(err);
    return r;
  }

  static server::BlendSegServer* server_;
  std::filesystem::path dir_;
};

server::BlendSegServer* CliBinaryTest::server_ = nullptr;

// CliSecureTest runs the binary against a server with mutual TLS and a
// bearer token (throwaway PKI from tests/server/test_certs.h).
class CliSecureTest : public CliBinaryTest {
 protected:
  static constexpr char kToken[] = "cli-test-token";

  static void SetUpTestSuite() {
    absl::StatusOr<testing::TestPki> pki = testing::MakeTestPki("cli_binary_test");
    ASSERT_THAT(pki, IsOk());
    pki_ = new testing::TestPki(*std::move(pki));
    token_file_ = new std::string((pki_->dir / "token").string());
    std::ofstream(*token_file_) << "\n  " << kToken << "  \n";
    server::ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.workers = 1;
    config.tls.cert_chain_pem = pki_->server.cert_pem;
    config.tls.private_key_pem = pki_->server.key_pem;
    config.tls.client_ca_pem = pki_->ca.cert_pem;
    config.auth_tokens = {kToken};
    absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s =
        server::BlendSegServer::Start(config);
    ASSERT_THAT(s, IsOk());
    server_ = s->release();
  }
  static void TearDownTestSuite() {
    CliBinaryTest::TearDownTestSuite();
    if (pki_ != nullptr) std::filesystem::remove_all(pki_->dir);
    delete pki_;
    pki_ = nullptr;
    delete token_file_;
    token_file_ = nullptr;
  }

  // The TLS flags of a client that trusts the test CA and presents the
  // test client certificate.
  static std::vector<std::string> TlsFlags() {
    return {"--tls-ca",   pki_->ca.cert_file,     "--tls-cert",        pki_->client.cert_file,
            "--tls-key",  pki_->client.key_file,  "--tls-server-name", testing::kTestServerName};
  }
  static std::vector<std::string> With(std::vector<std::string> a,
                                       const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  }

  static testing::TestPki* pki_;
  static std::string* token_file_;
};

testing::TestPki* CliSecureTest::pki_ = nullptr;
std::string* CliSecureTest::token_file_ = nullptr;

Mesh SmallRoundedBox() {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(40, 30, 20);
  spec.radius = 4;
  spec.edge_length = 2.5;
  return MakeRoundedBox(spec).mesh;
}

TEST_F(CliBinaryTest, SegmentWritesResultAndSegmentationAndExitsZero) {
  const Mesh mesh = SmallRoundedBox();
  ASSERT_THAT(WriteMeshFile(Path("part.obj"), mesh), IsOk());
  const CliResult r = Blendseg({"segment", Path("part.obj"), "--server", Target(), "--out",
                          Path("out"), "--option", "initial_labelling.sigma1=0.3"});
  ASSERT_EQ(r.code, 0) << r.err;
  // Not a terminal: one plain line per stage start and finish.
  EXPECT_THAT(r.err, HasSubstr("stage decode started\n"));
  EXPECT_THAT(r.err, HasSubstr("stage curvature finished in "));
  EXPECT_THAT(r.err, ::testing::Not(HasSubstr("\r")));
  EXPECT_THAT(r.out, HasSubstr("patches  "));
  EXPECT_THAT(r.out, HasSubstr(Path("out/result.json")));

  absl::StatusOr<JsonValue> doc = ParseJsonFile(Path("out/result.json"));
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["face_patch"].array.size(), mesh.num_faces());
  EXPECT_EQ((*doc)["mesh"]["faces"].number, static_cast<double>(mesh.num_faces()));
  EXPECT_GE((*doc)["patches"].array.size(), 1u);
  absl::StatusOr<Mesh> seg = ReadMeshFile(Path("out/segmentation.ply"));
  ASSERT_THAT(seg, IsOk());
  EXPECT_EQ(seg->faces, mesh.faces);
}

TEST_F(CliBinaryTest, GarbageDracoExitsOneWithInvalidArgument) {
  {
    std::ofstream f(Path("garbage.drc"), std::ios::binary);
    f << "DRACO? no: just some bytes that are not a mesh";
  }
  const CliResult r = Blendseg({"segment", Path("garbage.drc"), "--server", Target(), "--out",
                          Path("out")});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: INVALID_ARGUMENT: "));
  EXPECT_FALSE(std::filesystem::exists(Path("out/result.json")));
}

TEST_F(CliBinaryTest, OptionRejectedByTheServerExitsOneWithItsMessage) {
  ASSERT_THAT(WriteMeshFile(Path("part.ply"), SmallRoundedBox()), IsOk());
  const CliResult r = Blendseg({"segment", Path("part.ply"), "--server", Target(), "--out",
                          Path("out"), "--option", "initial_labelling.sigma1=-1"});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: INVALID_ARGUMENT: "));
  EXPECT_THAT(r.err, HasSubstr("sigma1"));
}

TEST_F(CliBinaryTest, UnknownOptionExitsTwo) {
  const CliResult r = Blendseg({"segment", Path("part.ply"), "--server", Target(), "--out",
                          Path("out"), "--option", "curvature.radius=3"});
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("unknown option 'curvature.radius'"));
  EXPECT_THAT(r.err, HasSubstr("curvature.neighbourhood_radius"));
}

TEST_F(CliBinaryTest, HealthAndInfoExitZero) {
  CliResult r = Blendseg({"health", "--server", Target()});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("SERVING"));
  r = Blendseg({"info", "--server", Target()});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("curvature.neighbourhood_radius = 2.5  range (0, 10]\n"));
  EXPECT_THAT(r.out, HasSubstr("refinement.normal_tolerance = 0.2  range (0, pi/2)\n"));
  EXPECT_THAT(r.out, HasSubstr("blend_fitting.alternate = false\n"));
}

TEST_F(CliBinaryTest, RoundRobinOverADnsTargetReachesTheServer) {
  const std::string target = absl::StrCat("dns:///localhost:", server_->port());
  CliResult r = Blendseg({"health", "--server", target, "--lb", "round_robin"});
  EXPECT_EQ(r.code, 0) << r.err;
  r = Blendseg({"info", "--server", target, "--lb", "round_robin"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("version   "));
}

TEST_F(CliBinaryTest, TlsAgainstAPlaintextServerFailsUnavailable) {
  const CliResult r = Blendseg({"info", "--server", Target(), "--tls", "--timeout", "5"});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: UNAVAILABLE: "));
}

TEST_F(CliSecureTest, SegmentOverMutualTlsWithATokenFile) {
  ASSERT_THAT(WriteMeshFile(Path("part.ply"), SmallRoundedBox()), IsOk());
  const CliResult r =
      Blendseg(With({"segment", Path("part.ply"), "--server", Target(), "--out", Path("out"),
                     "--auth-token-file", *token_file_},
                    TlsFlags()));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(Path("out/result.json")));
}

TEST_F(CliSecureTest, TokenFromTheEnvironment) {
  CliResult r = Blendseg(With({"info", "--server", Target()}, TlsFlags()), kToken);
  EXPECT_EQ(r.code, 0) << r.err;
  r = Blendseg(With({"info", "--server", Target()}, TlsFlags()), "not-the-token");
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: UNAUTHENTICATED: the bearer token is not accepted"));
}

TEST_F(CliSecureTest, WithoutATokenCallsAreUnauthenticatedButHealthServes) {
  CliResult r = Blendseg(With({"info", "--server", Target()}, TlsFlags()));
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: UNAUTHENTICATED: missing credentials"));
  r = Blendseg(With({"health", "--server", Target()}, TlsFlags()));
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("SERVING"));
}

TEST_F(CliSecureTest, WithoutAClientCertificateTheHandshakeFails) {
  const CliResult r =
      Blendseg({"health", "--server", Target(), "--tls-ca", pki_->ca.cert_file,
                "--tls-server-name", testing::kTestServerName, "--timeout", "5"});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.out, HasSubstr("NOT SERVING (UNAVAILABLE"));
}

TEST_F(CliSecureTest, BadSecurityFlagsExitTwoAndUnreadableFilesExitOne) {
  CliResult r = Blendseg({"info", "--server", Target(), "--tls-cert", pki_->client.cert_file});
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("--tls-cert and --tls-key go together"));
  const std::string missing = Path("missing-ca.pem");
  r = Blendseg({"info", "--server", Target(), "--tls-ca", missing});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr(absl::StrCat("error: NOT_FOUND: --tls-ca: cannot open ", missing)));
  {
    std::ofstream(Path("blank-token")) << "\n \n";
  }
  r = Blendseg(With({"info", "--server", Target(), "--auth-token-file", Path("blank-token")},
                    TlsFlags()));
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("holds no token"));
}

TEST_F(CliBinaryTest, SegmentHtmlAndViewWriteTheViewerPageAndViewChecksItsFlags) {
  if (!std::filesystem::exists("/usr/share/javascript/three/three.min.js")) {
    GTEST_SKIP() << "libjs-three is not installed (bash deploy/install-deps.sh)";
  }
  ASSERT_THAT(WriteMeshFile(Path("part.ply"), SmallRoundedBox()), IsOk());
  CliResult r = Blendseg({"segment", Path("part.ply"), "--server", Target(), "--out",
                          Path("out"), "--html"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr(Path("out/view.html")));
  const std::string page = Slurp(Path("out/view.html"));
  EXPECT_THAT(page, HasSubstr("REVISION=\"111\""));  // three.js from libjs-three
  EXPECT_THAT(page, HasSubstr("OrbitControls"));
  EXPECT_THAT(page, HasSubstr("\"face_patch\""));
  std::filesystem::remove(Path("out/view.html"));
  r = Blendseg({"view", Path("out")});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(Slurp(Path("out/view.html")), page);  // the same page both ways

  r = Blendseg({"view", Path("out"), "--size", "800x600"});
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("--size and --page-options go with --png"));
  r = Blendseg({"view", Path("out"), "--png", Path("x.png"), "--size", "800"});
  EXPECT_EQ(r.code, 2);
  EXPECT_THAT(r.err, HasSubstr("--size must be WxH"));
  r = Blendseg({"view"});
  EXPECT_EQ(r.code, 2);
  r = Blendseg({"view", Path("nothing")});
  EXPECT_EQ(r.code, 1);
  EXPECT_THAT(r.err, HasSubstr("error: NOT_FOUND: "));
}

TEST_F(CliBinaryTest, SampleWritesTheRoundedBoxWithTrueLabels) {
  const CliResult r = Blendseg({"sample", Path("sample.ply")});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("26 true patches"));
  absl::StatusOr<Mesh> mesh = ReadMeshFile(Path("sample.ply"));
  ASSERT_THAT(mesh, IsOk());
  const LabelledMesh expected = MakeRoundedBox(RoundedBoxSpec{});
  EXPECT_EQ(mesh->faces, expected.mesh.faces);
  const std::string header = Slurp(Path("sample.ply")).substr(0, 400);
  EXPECT_THAT(header, HasSubstr("property int patch"));
  EXPECT_THAT(header, HasSubstr("property int class"));
}

}  // namespace
}  // namespace blendseg::client
