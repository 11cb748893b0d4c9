// Tests of the server's transport security and authentication: the token
// file parser and comparison (unit), and BlendSegServer on 127.0.0.1:0 with
// TLS, mutual TLS and bearer tokens, driven by the reference client's
// connection library over loopback. The certificates come from a throwaway
// PKI made with the openssl command line (test_certs.h).
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "pipeline/segment.h"
#include "server/auth.h"
#include "server/counting_proxy.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_certs.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::IsOkAndHolds;
using ::blendseg::testing::kTestServerName;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::TestPki;
using ::blendseg::testing::ToRawMesh;
using ::testing::_;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// ---------------------------------------------------------------------------
// Token files and comparison.

TEST(ParseTokensTest, OneTokenPerLineTrimmedWithBlankLinesSkipped) {
  EXPECT_THAT(ParseTokens("alpha\n  beta\t\r\n\n\n gamma-1.2_3~\n"),
              IsOkAndHolds(ElementsAre("alpha", "beta", "gamma-1.2_3~")));
  EXPECT_THAT(ParseTokens("single"), IsOkAndHolds(ElementsAre("single")));
}

TEST(ParseTokensTest, TokenWithASpaceOrControlCharacterIsRefusedNamingItsLine) {
  EXPECT_THAT(ParseTokens("good\ntwo words\n"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("line 2")));
  EXPECT_THAT(ParseTokens("\n\nbad\x01token\n"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("line 3")));
  EXPECT_THAT(ParseTokens("caf\xc3\xa9\n"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("line 1")));
}

TEST(ParseTokensTest, FileWithoutATokenIsRefused) {
  EXPECT_THAT(ParseTokens(""), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no token")));
  EXPECT_THAT(ParseTokens(" \n\t\n"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no token")));
}

TEST(ConstantTimeEqualsTest, EqualOnlyForIdenticalStrings) {
  EXPECT_TRUE(ConstantTimeEquals("s3cret", "s3cret"));
  EXPECT_TRUE(ConstantTimeEquals("", ""));
  EXPECT_FALSE(ConstantTimeEquals("s3creT", "s3cret"));
  EXPECT_FALSE(ConstantTimeEquals("X3cret", "s3cret"));
  EXPECT_FALSE(ConstantTimeEquals("s3cre", "s3cret"));
  EXPECT_FALSE(ConstantTimeEquals("s3crets3cret", "s3cret"));  // the expected one repeated
  EXPECT_FALSE(ConstantTimeEquals("", "s3cret"));
  EXPECT_FALSE(ConstantTimeEquals("s3cret", ""));
}

TEST(TokenAuthenticatorTest, AcceptsEveryConfiguredTokenAsABearerCredential) {
  const TokenAuthenticator auth({"first-token", "second-token"});
  EXPECT_THAT(auth.CheckValue("Bearer first-token"), IsOk());
  EXPECT_THAT(auth.CheckValue("Bearer second-token"), IsOk());
  // The scheme is case-insensitive (RFC 7235).
  EXPECT_THAT(auth.CheckValue("bearer first-token"), IsOk());
}

TEST(TokenAuthenticatorTest, RefusesMissingMalformedAndUnknownCredentials) {
  const TokenAuthenticator auth({"first-token"});
  EXPECT_THAT(auth.CheckValue(std::nullopt),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("missing credentials")));
  EXPECT_THAT(auth.CheckValue("first-token"),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("not a bearer token")));
  EXPECT_THAT(auth.CheckValue("Basic first-token"),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("not a bearer token")));
  for (const char* wrong : {"Bearer first-toke", "Bearer first-tokenX", "Bearer ", "Bearer  x"}) {
    const absl::Status status = auth.CheckValue(wrong);
    EXPECT_THAT(status, StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("not accepted")))
        << wrong;
    EXPECT_THAT(std::string(status.message()), ::testing::Not(HasSubstr("first")));
  }
}

TEST(TokenAuthenticatorTest, RefusesARepeatedAuthorizationEntry) {
  const TokenAuthenticator auth({"t"});
  std::multimap<grpc::string_ref, grpc::string_ref> metadata;
  metadata.emplace("authorization", "Bearer t");
  EXPECT_THAT(auth.Check(metadata), IsOk());
  metadata.emplace("authorization", "Bearer other");
  EXPECT_THAT(auth.Check(metadata),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("more than one")));
}

class CredentialFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("blendseg_credfile_", ::getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& content) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path, std::ios::binary) << content;
    return path;
  }
  std::filesystem::path dir_;
};

TEST_F(CredentialFileTest, ReadsTheWholeFile) {
  EXPECT_THAT(ReadCredentialFile(Write("t", "a\nb\n")), IsOkAndHolds(std::string("a\nb\n")));
}

TEST_F(CredentialFileTest, MissingEmptyAndDirectoryAreErrorsNamingThePath) {
  const std::string missing = (dir_ / "missing").string();
  EXPECT_THAT(ReadCredentialFile(missing),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr(missing)));
  const std::string empty = Write("empty", "");
  EXPECT_THAT(ReadCredentialFile(empty),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("is empty")));
  EXPECT_THAT(ReadCredentialFile(dir_.string()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a regular file")));
}

// ---------------------------------------------------------------------------
// Config checks.

ServerConfig LoopbackConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 1;
  config.max_queue = 2;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  return config;
}

TEST(SecurityConfigTest, InconsistentTlsAndBadTokensAreInvalidArgument) {
  ServerConfig cert_only = LoopbackConfig();
  cert_only.tls.cert_chain_pem = "-----BEGIN CERTIFICATE-----";
  EXPECT_THAT(BlendSegServer::Start(cert_only),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("both")));
  ServerConfig ca_only = LoopbackConfig();
  ca_only.tls.client_ca_pem = "-----BEGIN CERTIFICATE-----";
  EXPECT_THAT(BlendSegServer::Start(ca_only),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("client CA")));
  ServerConfig bad_token = LoopbackConfig();
  bad_token.auth_tokens = {"good", "has space"};
  EXPECT_THAT(BlendSegServer::Start(bad_token),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("auth token 2")));
}

TEST(SecurityConfigTest, GarbagePemFailsToStart) {
  ServerConfig config = LoopbackConfig();
  config.tls.cert_chain_pem = "not a certificate";
  config.tls.private_key_pem = "not a key";
  EXPECT_THAT(BlendSegServer::Start(config),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("PEM")));
}

// ---------------------------------------------------------------------------
// Over loopback.

v1::SegmentRequest CubeRequest() {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
  return request;
}

// CountingRunner runs the real pipeline and counts its calls, to show that
// a refused call never reached a worker.
SegmentRunner CountingRunner(std::shared_ptr<std::atomic<int>> calls) {
  return [calls](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                 const MeshLimits& limits, const RunContext& context) {
    calls->fetch_add(1);
    return RunSegmentation(mesh, options, outputs, limits, context);
  };
}

class SecureServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<TestPki> pki = ::blendseg::testing::MakeTestPki("security_test");
    ASSERT_THAT(pki, IsOk());
    pki_ = new TestPki(*std::move(pki));
  }
  static void TearDownTestSuite() {
    if (pki_ != nullptr) std::filesystem::remove_all(pki_->dir);
    delete pki_;
    pki_ = nullptr;
  }

  void SetUp() override { ASSERT_NE(pki_, nullptr); }

  void Start(const ServerConfig& config) {
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, CountingRunner(runner_calls_));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
  }

  ServerConfig TlsConfig(bool mutual) const {
    ServerConfig config = LoopbackConfig();
    config.tls.cert_chain_pem = pki_->server.cert_pem;
    config.tls.private_key_pem = pki_->server.key_pem;
    if (mutual) config.tls.client_ca_pem = pki_->ca.cert_pem;
    return config;
  }

  // Options of a client that trusts the test CA and expects the test name.
  client::ConnectionOptions TrustingClient() const {
    client::ConnectionOptions options = PlainClient();
    options.tls.enabled = true;
    options.tls.root_certs_pem = pki_->ca.cert_pem;
    options.tls.server_name_override = kTestServerName;
    return options;
  }

  client::ConnectionOptions PlainClient() const {
    client::ConnectionOptions options;
    options.target = absl::StrCat("127.0.0.1:", server_->port());
    // Failures here are handshake failures; no need to wait long for them.
    options.timeout = std::chrono::milliseconds(5000);
    return options;
  }

  static std::unique_ptr<client::Client> Connect(const client::ConnectionOptions& options) {
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    EXPECT_THAT(c, IsOk());
    return c.ok() ? *std::move(c) : nullptr;
  }

  static TestPki* pki_;
  std::shared_ptr<std::atomic<int>> runner_calls_ = std::make_shared<std::atomic<int>>(0);
  std::unique_ptr<BlendSegServer> server_;
};

TestPki* SecureServerTest::pki_ = nullptr;

TEST_F(SecureServerTest, TlsClientThatTrustsTheCaSegments) {
  ASSERT_NO_FATAL_FAILURE(Start(TlsConfig(/*mutual=*/false)));
  std::unique_ptr<client::Client> c = Connect(TrustingClient());
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->CheckHealth(), IsOk());
  absl::StatusOr<client::SegmentReply> reply = c->Segment(CubeRequest());
  ASSERT_THAT(reply, IsOk());
  EXPECT_EQ(reply->face_patch.size(), 108u);
  EXPECT_EQ(runner_calls_->load(), 1);
}

TEST_F(SecureServerTest, PlaintextClientAgainstTlsServerIsUnavailable) {
  ASSERT_NO_FATAL_FAILURE(Start(TlsConfig(/*mutual=*/false)));
  std::unique_ptr<client::Client> c = Connect(PlainClient());
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->GetServerInfo(), StatusIs(absl::StatusCode::kUnavailable, _));
  EXPECT_THAT(c->Segment(CubeRequest()), StatusIs(absl::StatusCode::kUnavailable, _));
  EXPECT_EQ(runner_calls_->load(), 0);
}

TEST_F(SecureServerTest, ServerIsVerifiedByCaAndName) {
  ASSERT_NO_FATAL_FAILURE(Start(TlsConfig(/*mutual=*/false)));
  // The certificate names blendseg.test, not 127.0.0.1.
  client::ConnectionOptions no_name = TrustingClient();
  no_name.tls.server_name_override.clear();
  std::unique_ptr<client::Client> c = Connect(no_name);
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->GetServerInfo(), StatusIs(absl::StatusCode::kUnavailable, _));
  // A client that trusts another CA.
  client::ConnectionOptions other_ca = TrustingClient();
  other_ca.tls.root_certs_pem = pki_->rogue_ca.cert_pem;
  c = Connect(other_ca);
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->GetServerInfo(), StatusIs(absl::StatusCode::kUnavailable, _));
}

TEST_F(SecureServerTest, MutualTlsNeedsAClientCertificateFromTheClientCa) {
  ASSERT_NO_FATAL_FAILURE(Start(TlsConfig(/*mutual=*/true)));
  std::unique_ptr<client::Client> anonymous = Connect(TrustingClient());
  ASSERT_NE(anonymous, nullptr);
  EXPECT_THAT(anonymous->Segment(CubeRequest()), StatusIs(absl::StatusCode::kUnavailable, _));
  EXPECT_THAT(anonymous->CheckHealth(), StatusIs(absl::StatusCode::kUnavailable, _));

  client::ConnectionOptions rogue = TrustingClient();
  rogue.tls.cert_chain_pem = pki_->rogue_client.cert_pem;
  rogue.tls.private_key_pem = pki_->rogue_client.key_pem;
  std::unique_ptr<client::Client> impostor = Connect(rogue);
  ASSERT_NE(impostor, nullptr);
  EXPECT_THAT(impostor->Segment(CubeRequest()), StatusIs(absl::StatusCode::kUnavailable, _));
  EXPECT_EQ(runner_calls_->load(), 0);

  client::ConnectionOptions mutual = TrustingClient();
  mutual.tls.cert_chain_pem = pki_->client.cert_pem;
  mutual.tls.private_key_pem = pki_->client.key_pem;
  std::unique_ptr<client::Client> c = Connect(mutual);
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->Segment(CubeRequest()), IsOk());
  EXPECT_EQ(runner_calls_->load(), 1);
}

TEST_F(SecureServerTest, BearerTokenIsRequiredByEveryServiceRpcButNotByHealth) {
  ServerConfig config = LoopbackConfig();
  config.auth_tokens = {"old-token", "new-token"};
  ASSERT_NO_FATAL_FAILURE(Start(config));

  client::ConnectionOptions none = PlainClient();
  std::unique_ptr<client::Client> anonymous = Connect(none);
  ASSERT_NE(anonymous, nullptr);
  EXPECT_THAT(anonymous->Segment(CubeRequest()),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("missing credentials")));
  EXPECT_THAT(anonymous->GetServerInfo(), StatusIs(absl::StatusCode::kUnauthenticated, _));
  // Probes need no token, for the whole server and for the service.
  EXPECT_THAT(anonymous->CheckHealth(), IsOk());
  EXPECT_THAT(anonymous->CheckHealth(v1::BlendSegService::service_full_name()), IsOk());

  client::ConnectionOptions wrong = PlainClient();
  wrong.auth_token = "old-tokenX";
  std::unique_ptr<client::Client> guesser = Connect(wrong);
  ASSERT_NE(guesser, nullptr);
  EXPECT_THAT(guesser->Segment(CubeRequest()),
              StatusIs(absl::StatusCode::kUnauthenticated, HasSubstr("not accepted")));
  EXPECT_THAT(guesser->GetServerInfo(), StatusIs(absl::StatusCode::kUnauthenticated, _));
  EXPECT_EQ(runner_calls_->load(), 0);

  // Both tokens of the file are accepted (rotation).
  for (const char* token : {"old-token", "new-token"}) {
    client::ConnectionOptions right = PlainClient();
    right.auth_token = token;
    std::unique_ptr<client::Client> c = Connect(right);
    ASSERT_NE(c, nullptr);
    EXPECT_THAT(c->GetServerInfo(), IsOk()) << token;
    EXPECT_THAT(c->Segment(CubeRequest()), IsOk()) << token;
  }
  EXPECT_EQ(runner_calls_->load(), 2);
}

// SendSegment sends `request` to Segment with the metadata
// `authorization` (none when empty) and returns the call's status.
grpc::Status SendSegment(int port, const v1::SegmentRequest& request,
                         const std::string& authorization) {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(-1);
  std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
      grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", port),
                                grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  if (!authorization.empty()) context.AddMetadata("authorization", authorization);
  std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> reader =
      stub->Segment(&context, request);
  v1::SegmentResponse response;
  while (reader->Read(&response)) {
  }
  return reader->Finish();
}

TEST_F(SecureServerTest, UnauthenticatedCallIsRefusedBeforeItsRequestIsRead) {
  ServerConfig config = LoopbackConfig();
  config.auth_tokens = {"token"};
  config.metrics_listen = "127.0.0.1:0";
  ASSERT_NO_FATAL_FAILURE(Start(config));
  // 64 MiB of request body (not a valid mesh: it never gets that far).
  v1::SegmentRequest big;
  big.mutable_mesh()->set_draco(std::string(64 << 20, 'x'));
  // A client write that met a full socket (the proxy's) starts gRPC's TCP
  // backup poller, which polls in 10 s steps; the last grpc_shutdown (in
  // ~BlendSegServer) would then wait up to 10 s for it. Keep gRPC
  // initialised for the rest of the binary instead.
  static const auto* const keep_grpc_initialised = new grpc::GrpcLibraryCodegen();
  (void)keep_grpc_initialised;
  // The calls go through a proxy that counts what the client sent.
  ::blendseg::testing::CountingProxy proxy(server_->port());
  ASSERT_GT(proxy.port(), 0);
  for (const char* authorization : {"", "Bearer wrong"}) {
    const uint64_t sent_before = proxy.upstream_bytes();
    const auto start = std::chrono::steady_clock::now();
    const grpc::Status status = SendSegment(proxy.port(), big, authorization);
    const uint64_t sent = proxy.upstream_bytes() - sent_before;
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
            .count();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << authorization;
    const bool anonymous = *authorization == '\0';
    EXPECT_THAT(status.error_message(), HasSubstr(anonymous ? "missing" : "not accepted"));
    // The client sent no more of the body than the stream's initial HTTP/2
    // window (gRPC 1.51 announces 4 MiB), which the server's transport
    // drops as the stream is reset; not all 64 MiB into a message.
    EXPECT_LT(sent, 8u << 20) << authorization;
    std::printf("authorization '%s': refused in %.1f ms after %llu bytes sent\n", authorization,
                ms, static_cast<unsigned long long>(sent));
  }
  EXPECT_EQ(runner_calls_->load(), 0);
  // No handler saw them, but they are counted.
  EXPECT_EQ(::blendseg::testing::SampleOf(
                server_->metrics_port(),
                ::blendseg::testing::RequestsSeries("Segment", "UNAUTHENTICATED")),
            2);
  // The connection and the server are fine for a caller with the token.
  EXPECT_TRUE(SendSegment(proxy.port(), CubeRequest(), "Bearer token").ok());
  EXPECT_EQ(runner_calls_->load(), 1);
}

// ReflectionListServices asks server reflection (v1alpha) for its services
// without a token; returns the call's status and the response's bytes.
std::pair<grpc::Status, std::string> ReflectionListServices(int port, const std::string& method) {
  grpc::GenericStub stub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", port),
                                             grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  grpc::CompletionQueue cq;
  auto next = [&cq] {
    void* tag = nullptr;
    bool ok = false;
    return cq.Next(&tag, &ok) && ok;
  };
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call =
      stub.PrepareCall(&context, method, &cq);
  call->StartCall(nullptr);
  next();
  // ServerReflectionRequest{list_services: "*"}: field 7, length 1.
  grpc::Slice slice(std::string("\x3a\x01*", 3));
  call->Write(grpc::ByteBuffer(&slice, 1), nullptr);
  next();
  call->WritesDone(nullptr);
  next();
  grpc::ByteBuffer response;
  call->Read(&response, nullptr);
  std::string bytes;
  if (next()) {
    std::vector<grpc::Slice> slices;
    if (response.Dump(&slices).ok()) {
      for (const grpc::Slice& s : slices) bytes.append(s.begin(), s.end());
    }
  }
  grpc::Status status;
  call->Finish(&status, nullptr);
  next();
  cq.Shutdown();
  while (next()) {
  }
  return {status, bytes};
}

TEST_F(SecureServerTest, ReflectionStaysOpenAndUnknownMethodsNeedAToken) {
  ServerConfig config = LoopbackConfig();
  config.auth_tokens = {"token"};
  ASSERT_NO_FATAL_FAILURE(Start(config));
  auto [status, bytes] = ReflectionListServices(
      server_->port(), "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo");
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_THAT(bytes, HasSubstr(v1::BlendSegService::service_full_name()));
  // A method no one serves is refused for want of a token rather than
  // answered with the status for an unknown method: the open list is
  // explicit.
  std::tie(status, bytes) =
      ReflectionListServices(server_->port(), "/grpc.reflection.v1alpha.Other/Info");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
}

TEST(OpenMethodTest, HealthAndReflectionAreOpenEverythingElseNeedsAToken) {
  EXPECT_TRUE(IsOpenMethod("/grpc.health.v1.Health/Check"));
  EXPECT_TRUE(IsOpenMethod("/grpc.health.v1.Health/Watch"));
  EXPECT_TRUE(IsOpenMethod("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"));
  EXPECT_TRUE(IsOpenMethod("/grpc.reflection.v1.ServerReflection/ServerReflectionInfo"));
  EXPECT_FALSE(IsOpenMethod("/blendseg.v1.BlendSegService/Segment"));
  EXPECT_FALSE(IsOpenMethod("/grpc.health.v1.Health/"));
  EXPECT_FALSE(IsOpenMethod("/grpc.health.v1.HealthX/Check"));
  EXPECT_FALSE(IsOpenMethod(""));
}

TEST_F(SecureServerTest, EditChecksTheTokenBeforeLookingAtTheRequest) {
  ServerConfig config = LoopbackConfig();
  config.auth_tokens = {"token"};
  ASSERT_NO_FATAL_FAILURE(Start(config));
  auto edit = [this](const std::string& token) {
    std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                            grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    std::unique_ptr<grpc::ClientReader<v1::EditResponse>> reader =
        stub->Edit(&context, v1::EditRequest());
    v1::EditResponse response;
    while (reader->Read(&response)) {
    }
    return reader->Finish().error_code();
  };
  // An empty request is invalid, but only a caller with the token learns it.
  EXPECT_EQ(edit(""), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(edit("token"), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(SecureServerTest, TokenOverMutualTls) {
  ServerConfig config = TlsConfig(/*mutual=*/true);
  config.auth_tokens = {"token"};
  ASSERT_NO_FATAL_FAILURE(Start(config));
  client::ConnectionOptions options = TrustingClient();
  options.tls.cert_chain_pem = pki_->client.cert_pem;
  options.tls.private_key_pem = pki_->client.key_pem;
  std::unique_ptr<client::Client> no_token = Connect(options);
  ASSERT_NE(no_token, nullptr);
  EXPECT_THAT(no_token->GetServerInfo(), StatusIs(absl::StatusCode::kUnauthenticated, _));
  EXPECT_THAT(no_token->CheckHealth(), IsOk());
  options.auth_token = "token";
  std::unique_ptr<client::Client> c = Connect(options);
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->Segment(CubeRequest()), IsOk());
}

TEST(ClientSecurityOptionsTest, InconsistentOptionsAreInvalidArgument) {
  client::ConnectionOptions key_only;
  key_only.tls.enabled = true;
  key_only.tls.private_key_pem = "key";
  EXPECT_THAT(client::Client::Connect(key_only),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("certificate")));
  client::ConnectionOptions tls_off;
  tls_off.tls.root_certs_pem = "ca";
  EXPECT_THAT(client::Client::Connect(tls_off),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("TLS is off")));
  client::ConnectionOptions bad_token;
  bad_token.auth_token = "two words";
  EXPECT_THAT(client::Client::Connect(bad_token),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("token")));
}

}  // namespace
}  // namespace blendseg::server
