// Bearer tokens, TLS and server reflection.
#include <string>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/generic/generic_stub.h"
#include "gtest/gtest.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

grpc::Status ListWithToken(pb::Reaction::Stub* stub, const std::string& token) {
  grpc::ClientContext ctx;
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  pb::ListModelsResponse resp;
  return stub->ListModels(&ctx, {}, &resp);
}

TEST_F(ServerFixture, BearerTokensGuardEveryRpcButHealth) {
  WriteTinyModel(root_, "tiny", "1", 1);
  const std::string tokens = root_ + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "# clients\nuser-token\nadmin-token admin\n").ok());
  options_.security.tokens_file = tokens;
  StartServer();
  EXPECT_EQ(ListWithToken(stub_.get(), "").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  const grpc::Status bad = ListWithToken(stub_.get(), "nope");
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_NE(bad.error_message().find("authorization"), std::string::npos);
  EXPECT_TRUE(ListWithToken(stub_.get(), "user-token").ok());
  // Streams too.
  {
    grpc::ClientContext ctx;
    auto rw = stub_->StreamReaction(&ctx);
    pb::StreamRequest r;
    *r.mutable_config() = Config("tiny", OneHot(6, 0));
    rw->Write(r);
    rw->WritesDone();
    pb::StreamResponse resp;
    while (rw->Read(&resp)) {
    }
    EXPECT_EQ(rw->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  // Reload needs an admin token.
  for (const auto& [token, code] : {std::pair{"user-token", grpc::StatusCode::PERMISSION_DENIED},
                                    std::pair{"admin-token", grpc::StatusCode::OK}}) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", std::string("Bearer ") + token);
    pb::ReloadModelsResponse resp;
    EXPECT_EQ(admin_->ReloadModels(&ctx, {}, &resp).error_code(), code) << token;
  }
  // Health is open.
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckResponse resp;
  ASSERT_TRUE(health->Check(&ctx, {}, &resp).ok());
  EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(ServerFixture, TokensFileIsReReadOnReloadAndABadFileKeepsTheOldTokens) {
  WriteTinyModel(root_, "tiny", "1", 1);
  const std::string tokens = root_ + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "old-token\n").ok());
  options_.security.tokens_file = tokens;
  StartServer();
  EXPECT_TRUE(ListWithToken(stub_.get(), "old-token").ok());
  // Rotate: the new token works after a reload, the old one no longer does.
  ASSERT_TRUE(WriteFileAtomic(tokens, "new-token\n").ok());
  EXPECT_TRUE(ListWithToken(stub_.get(), "old-token").ok());  // not before the reload
  ASSERT_TRUE(server_->Reload().ok());
  EXPECT_TRUE(ListWithToken(stub_.get(), "new-token").ok());
  EXPECT_EQ(ListWithToken(stub_.get(), "old-token").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // A file that fails to parse keeps the tokens in force.
  ASSERT_TRUE(WriteFileAtomic(tokens, "a b c\n").ok());
  ASSERT_TRUE(server_->Reload().ok());
  EXPECT_TRUE(ListWithToken(stub_.get(), "new-token").ok());
  // A token that is a prefix or an extension of a known one is unknown.
  EXPECT_EQ(ListWithToken(stub_.get(), "new-toke").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(ListWithToken(stub_.get(), "new-token2").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

// Closed by default: loopback unless an address is given, and a non-loopback address only with
// bearer tokens or TLS, or with --insecure yes.
TEST(ServerSecurity, ClosedByDefault) {
  const server::ServerOptions defaults;
  EXPECT_EQ(defaults.listen.host, "127.0.0.1");
  EXPECT_EQ(defaults.listen.metrics_host, "127.0.0.1");
  EXPECT_EQ(defaults.listen.web_host, "127.0.0.1");
  EXPECT_FALSE(defaults.security.allow_insecure);
  const std::string root = TempDir("security_open");
  WriteTinyModel(root, "tiny", "1", 1);
  server::ServerOptions o;
  o.listen.host = "0.0.0.0";
  o.listen.port = 0;
  o.listen.metrics_port = -1;
  o.models_dir = root;
  auto refused = server::ReactionServer::Start(o);
  ASSERT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.status().message().find("--host 0.0.0.0: refusing to serve a non-loopback "
                                            "address without bearer tokens (--tokens-file) or TLS"),
            std::string::npos)
      << refused.status();
  EXPECT_NE(refused.status().message().find("--insecure yes"), std::string::npos);
  o.security.allow_insecure = true;  // explicitly open
  auto open = server::ReactionServer::Start(o);
  ASSERT_TRUE(open.ok()) << open.status();
  (*open)->Shutdown();
  o.security.allow_insecure = false;
  ASSERT_TRUE(WriteFileAtomic(root + "/tokens.txt", "secret\n").ok());
  o.security.tokens_file = root + "/tokens.txt";  // authenticated
  auto guarded = server::ReactionServer::Start(o);
  ASSERT_TRUE(guarded.ok()) << guarded.status();
  (*guarded)->Shutdown();
  // The live page's address too.
  o.security.tokens_file.clear();
  o.listen.host = "127.0.0.1";
  o.listen.web_port = 0;
  o.listen.web_host = "0.0.0.0";
  auto web = server::ReactionServer::Start(o);
  ASSERT_EQ(web.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(web.status().message().find("--web-host 0.0.0.0"), std::string::npos) << web.status();
  std::filesystem::remove_all(root);
}

TEST(ServerSecurity, BadTokensFileOrHalfTlsConfigFailsToStart) {
  const std::string root = TempDir("security_bad");
  server::ServerOptions o;
  o.listen.host = "127.0.0.1";
  o.listen.port = 0;
  o.listen.metrics_port = -1;
  o.models_dir = root;
  o.security.tokens_file = root + "/missing.txt";
  EXPECT_EQ(server::ReactionServer::Start(o).status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(WriteFileAtomic(root + "/bad.txt", "a b c\n").ok());
  o.security.tokens_file = root + "/bad.txt";
  EXPECT_EQ(server::ReactionServer::Start(o).status().code(), absl::StatusCode::kInvalidArgument);
  o.security.tokens_file = "";
  o.security.tls_cert_file = MIXMATCH_SERVER_TESTDATA "/server.crt";
  EXPECT_EQ(server::ReactionServer::Start(o).status().code(), absl::StatusCode::kInvalidArgument);
  std::filesystem::remove_all(root);
}

TEST_F(ServerFixture, TlsServesClientsThatTrustTheCertificate) {
  WriteTinyModel(root_, "tiny", "1", 1);
  options_.security.tls_cert_file = MIXMATCH_SERVER_TESTDATA "/server.crt";
  options_.security.tls_key_file = MIXMATCH_SERVER_TESTDATA "/server.key";
  auto s = server::ReactionServer::Start(options_);
  ASSERT_TRUE(s.ok()) << s.status();
  server_ = *std::move(s);
  ASSERT_TRUE(server_->WaitUntilLoaded(absl::Seconds(10)));
  auto ca = ReadFileToString(MIXMATCH_SERVER_TESTDATA "/server.crt");
  ASSERT_TRUE(ca.ok());
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = *ca;
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                     grpc::SslCredentials(ssl));
  auto stub = pb::Reaction::NewStub(channel);
  const StreamResult r = StreamAll(stub.get(), Config("tiny", OneHot(6, 0)), SyntheticLeader(4));
  EXPECT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.frames.size(), 4u);
  // A plaintext client cannot talk to it.
  auto plain = pb::Reaction::NewStub(grpc::CreateChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  pb::ListModelsResponse resp;
  EXPECT_FALSE(plain->ListModels(&ctx, {}, &resp).ok());
}

// Server reflection over a generic stub: a hand-encoded ServerReflectionRequest
// {list_services: ""} (field 7, length 0) and a scan of the reply for the service names.
TEST_F(ServerFixture, ReflectionListsTheServices) {
  WriteTinyModel(root_, "tiny", "1", 1);
  StartServer();
  grpc::GenericStub stub(channel_);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  auto call =
      stub.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  auto wait = [&cq](intptr_t want) {
    void* tag = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(reinterpret_cast<intptr_t>(tag), want);
    return ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  ASSERT_TRUE(wait(1));
  grpc::Slice slice(std::string("\x3a\x00", 2));
  grpc::ByteBuffer request(&slice, 1);
  call->Write(request, reinterpret_cast<void*>(2));
  ASSERT_TRUE(wait(2));
  call->WritesDone(reinterpret_cast<void*>(3));
  ASSERT_TRUE(wait(3));
  grpc::ByteBuffer reply;
  call->Read(&reply, reinterpret_cast<void*>(4));
  ASSERT_TRUE(wait(4));
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(reply.Dump(&slices).ok());
  std::string bytes;
  for (const grpc::Slice& s : slices)
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_NE(bytes.find("mixmatch.v1.Reaction"), std::string::npos);
  EXPECT_NE(bytes.find("mixmatch.v1.Admin"), std::string::npos);
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  wait(5);
  EXPECT_TRUE(status.ok()) << status.error_message();
  cq.Shutdown();
  void* tag;
  bool ok;
  while (cq.Next(&tag, &ok)) {
  }
}

}  // namespace
}  // namespace mixmatch::testing
