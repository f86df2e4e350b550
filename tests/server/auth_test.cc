// server/auth.h without a server: the tokens file, the identities it gives, the checks of a
// presented token, reload, credentials and the exposure rule. (security_test.cc covers the same
// through a running server's RPCs.)
#include "server/auth.h"

#include <string>

#include "gtest/gtest.h"
#include "model/util/file.h"

namespace mixmatch::server {
namespace {

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/auth_test_" + name;
  EXPECT_TRUE(WriteFileAtomic(path, text).ok());
  return path;
}

TEST(Auth, TokensFileGivesIdentitiesAndNamesTheLineOfAnError) {
  const std::string path =
      Write("ok.txt", "# clients\n\nuser-token\n  admin-token admin name=ops  # the operators\n");
  auto tokens = ReadTokensFile(path);
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  ASSERT_EQ(tokens->size(), 2u);
  for (const Token& t : *tokens) {
    if (t.secret == "admin-token") {
      EXPECT_TRUE(t.admin);
      EXPECT_EQ(t.identity, "ops");
    } else {
      EXPECT_FALSE(t.admin);
      // Derived from the secret, never the secret itself.
      EXPECT_EQ(t.identity.substr(0, 6), "token-");
      EXPECT_EQ(t.identity.size(), 18u);
      EXPECT_EQ(t.identity.find("user-token"), std::string::npos);
    }
  }
  for (const auto& [text, want] : std::vector<std::pair<std::string, std::string>>{
           {"a\nb admin admin\n", ":2: expected \"TOKEN [admin] [name=NAME]\""},
           {"a\nb sudo\n", ":2: expected"},
           {"a name=\n", ":1: expected"},
           {"a\n# again\na admin\n", ":3: the token of an earlier line again"},
           {"# nothing\n\n", ": no tokens"}}) {
    const std::string bad = Write("bad.txt", text);
    auto r = ReadTokensFile(bad);
    ASSERT_FALSE(r.ok()) << text;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_NE(r.status().message().find(bad + want), std::string::npos) << r.status();
  }
  EXPECT_EQ(ReadTokensFile(path + ".missing").status().code(), absl::StatusCode::kNotFound);
}

TEST(Auth, CheckTokenWantsAKnownTokenAndAnAdminOneForAdminCalls) {
  auto open = Authenticator::Create("");
  ASSERT_TRUE(open.ok());
  auto anyone = (*open)->CheckToken("whatever", /*admin=*/true);
  ASSERT_TRUE(anyone.ok());
  EXPECT_TRUE(anyone->admin);  // no tokens: the anonymous admin

  const std::string path = Write("check.txt", "user-token name=alice\nadmin-token admin\n");
  auto auth = Authenticator::Create(path);
  ASSERT_TRUE(auth.ok()) << auth.status();
  auto alice = (*auth)->CheckToken("user-token", false);
  ASSERT_TRUE(alice.ok());
  EXPECT_EQ(alice->identity, "alice");
  EXPECT_FALSE(alice->admin);
  EXPECT_EQ((*auth)->CheckToken("user-token", true).status().code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE((*auth)->CheckToken("admin-token", true).ok());
  for (const char* wrong : {"", "user-toke", "user-token2", "USER-TOKEN"}) {
    EXPECT_EQ((*auth)->CheckToken(wrong, false).status().code(), absl::StatusCode::kUnauthenticated)
        << wrong;
  }

  // Reload swaps the tokens; a file that fails to parse keeps those in force.
  ASSERT_TRUE(WriteFileAtomic(path, "new-token\n").ok());
  (*auth)->Reload();
  EXPECT_TRUE((*auth)->CheckToken("new-token", false).ok());
  EXPECT_FALSE((*auth)->CheckToken("user-token", false).ok());
  ASSERT_TRUE(WriteFileAtomic(path, "a b c\n").ok());
  (*auth)->Reload();
  EXPECT_TRUE((*auth)->CheckToken("new-token", false).ok());

  EXPECT_EQ(Authenticator::Create(path + ".missing").status().code(), absl::StatusCode::kNotFound);
}

TEST(Auth, ConstantTimeEqualsIsEquality) {
  EXPECT_TRUE(ConstantTimeEquals("", ""));
  EXPECT_TRUE(ConstantTimeEquals("secret", "secret"));
  EXPECT_FALSE(ConstantTimeEquals("secret", "secreT"));
  EXPECT_FALSE(ConstantTimeEquals("secret", "secret2"));
  EXPECT_FALSE(ConstantTimeEquals("secret", ""));
}

TEST(Auth, CredentialsNeedBothTlsFilesAndExposureNeedsAGuard) {
  SecurityOptions s;
  EXPECT_TRUE(MakeServerCredentials(s).ok());  // plaintext
  s.tls_cert_file = Write("cert.pem", "x");
  auto one = MakeServerCredentials(s);
  EXPECT_EQ(one.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(one.status().message().find("--tls-cert and --tls-key"), std::string::npos);

  ServerOptions o;
  EXPECT_TRUE(CheckExposure(o).ok());  // loopback
  o.listen.host = "0.0.0.0";
  const absl::Status open = CheckExposure(o);
  EXPECT_EQ(open.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(open.message().find("--host 0.0.0.0"), std::string::npos) << open;
  o.security.tokens_file = "tokens.txt";
  EXPECT_TRUE(CheckExposure(o).ok());
  o.security.tokens_file.clear();
  o.security.allow_insecure = true;
  EXPECT_TRUE(CheckExposure(o).ok());
  ServerOptions web;
  web.listen.web_host = "10.0.0.1";
  EXPECT_TRUE(CheckExposure(web).ok());  // the live page is off
  web.listen.web_port = 0;
  EXPECT_NE(CheckExposure(web).message().find("--web-host 10.0.0.1"), std::string::npos);
}

}  // namespace
}  // namespace mixmatch::server
