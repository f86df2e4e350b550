#include "server/auth.h"

#include <map>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "model/util/file.h"
#include "model/util/sha256.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server {

bool ConstantTimeEquals(absl::string_view a, absl::string_view b) {
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

absl::StatusOr<std::vector<Token>> ReadTokensFile(const std::string& path) {
  std::map<std::string, Token> tokens;  // by secret
  auto text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  constexpr char kForm[] = "expected \"TOKEN [admin] [name=NAME]\"";
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(*text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line.substr(0, line.find('#')));
    if (line.empty()) continue;
    std::vector<std::string> words = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    Token token;
    token.secret = words[0];
    for (size_t i = 1; i < words.size(); ++i) {
      if (words[i] == "admin" && !token.admin) {
        token.admin = true;
      } else if (absl::StartsWith(words[i], "name=") && token.identity.empty() &&
                 words[i].size() > 5) {
        token.identity = words[i].substr(5);
      } else {
        return absl::InvalidArgumentError(absl::StrCat(path, ":", line_no, ": ", kForm));
      }
    }
    // Without a name, the identity derives from the secret (never the secret itself, which
    // would then show in job listings and logs).
    if (token.identity.empty()) token.identity = "token-" + Sha256Hex(token.secret).substr(0, 12);
    if (tokens.count(token.secret) != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", line_no, ": the token of an earlier line again"));
    }
    tokens[token.secret] = std::move(token);
  }
  if (tokens.empty()) return absl::InvalidArgumentError(path + ": no tokens");
  std::vector<Token> out;
  for (auto& [secret, token] : tokens) out.push_back(std::move(token));
  return out;
}

absl::StatusOr<std::unique_ptr<Authenticator>> Authenticator::Create(
    const std::string& tokens_file) {
  Tokens tokens;
  if (!tokens_file.empty()) {
    auto read = ReadTokensFile(tokens_file);
    if (!read.ok()) return read.status();
    tokens = *std::move(read);
  }
  return std::unique_ptr<Authenticator>(new Authenticator(tokens_file, std::move(tokens)));
}

Authenticator::Authenticator(std::string tokens_file, Tokens tokens)
    : tokens_file_(std::move(tokens_file)),
      tokens_(std::make_shared<const Tokens>(std::move(tokens))) {}

std::shared_ptr<const Authenticator::Tokens> Authenticator::Snapshot() const {
  absl::MutexLock lock(&mu_);
  return tokens_;
}

absl::StatusOr<jobs::Caller> Authenticator::Identify(const grpc::ServerContextBase& ctx,
                                                     bool admin) const {
  if (tokens_file_.empty()) return jobs::Caller{"", true};
  const auto& md = ctx.client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) {
    return absl::UnauthenticatedError(
        "authorization: missing (send the metadata \"authorization: Bearer TOKEN\")");
  }
  const absl::string_view value(it->second.data(), it->second.size());
  if (!absl::StartsWith(value, "Bearer ")) {
    return absl::UnauthenticatedError("authorization: not a bearer token");
  }
  return CheckToken(value.substr(7), admin);
}

absl::StatusOr<jobs::Caller> Authenticator::CheckToken(absl::string_view presented,
                                                       bool admin) const {
  if (tokens_file_.empty()) return jobs::Caller{"", true};
  // Every token is compared, each in time that depends on the lengths only, so the answer's
  // timing does not tell how much of a guess was right.
  const Token* match = nullptr;
  const std::shared_ptr<const Tokens> known = Snapshot();
  for (const Token& token : *known) {
    if (ConstantTimeEquals(presented, token.secret)) match = &token;
  }
  if (match == nullptr) return absl::UnauthenticatedError("authorization: unknown token");
  if (admin && !match->admin) {
    return absl::PermissionDeniedError("authorization: this RPC needs an admin token");
  }
  return jobs::Caller{match->identity, match->admin};
}

void Authenticator::Reload() {
  if (tokens_file_.empty()) return;
  auto read = ReadTokensFile(tokens_file_);
  if (!read.ok()) {
    spdlog::error("tokens reload failed (previous tokens kept): {}", read.status().ToString());
    return;
  }
  spdlog::info("tokens loaded: {} from {}", read->size(), tokens_file_);
  auto fresh = std::make_shared<const Tokens>(*std::move(read));
  absl::MutexLock lock(&mu_);
  tokens_ = std::move(fresh);
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const SecurityOptions& o) {
  if (o.tls_cert_file.empty() && o.tls_key_file.empty()) {
    return grpc::InsecureServerCredentials();
  }
  if (o.tls_cert_file.empty() || o.tls_key_file.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  auto cert = ReadFileToString(o.tls_cert_file);
  if (!cert.ok()) return cert.status();
  auto key = ReadFileToString(o.tls_key_file);
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(ssl);
}

absl::Status CheckExposure(const ServerOptions& options) {
  auto loopback = [](const std::string& h) {
    return h == "localhost" || h == "::1" || h == "[::1]" || absl::StartsWith(h, "127.");
  };
  const SecurityOptions& sec = options.security;
  const bool guarded = !sec.tokens_file.empty() || !sec.tls_cert_file.empty();
  for (const auto& [flag, h] :
       {std::pair<const char*, const std::string*>{"--host", &options.listen.host},
        {"--web-host", &options.listen.web_host}}) {
    if (flag == std::string("--web-host") && options.listen.web_port < 0) continue;
    if (!loopback(*h) && !guarded && !sec.allow_insecure) {
      return absl::FailedPreconditionError(absl::StrCat(
          flag, " ", *h,
          ": refusing to serve a non-loopback address without bearer tokens "
          "(--tokens-file) or TLS (--tls-cert, --tls-key); --insecure yes serves it open"));
    }
  }
  return absl::OkStatus();
}

}  // namespace mixmatch::server
