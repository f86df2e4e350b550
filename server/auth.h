// Who may call the server, and over what: bearer tokens (a tokens file, re-read on reload),
// TLS credentials, and the rule that keeps a server closed unless it is guarded.
//
//   tokens file   one token a line: "TOKEN [admin] [name=NAME]"; # starts a comment; blank
//                 lines are skipped. A token's identity is NAME, else "token-" and 12 hex digits
//                 of its SHA-256 (never the secret itself, which would show in job listings).
//   request       metadata "authorization: Bearer TOKEN".
//
// Thread safety: Authenticator's methods are thread-safe; Reload swaps the tokens atomically.
#ifndef MIXMATCH_SERVER_AUTH_H_
#define MIXMATCH_SERVER_AUTH_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/grpcpp.h"
#include "server/jobs/augment_service.h"
#include "server/server.h"

namespace mixmatch::server {

struct Token {
  std::string secret;
  bool admin = false;
  std::string identity;
};

// The tokens of a tokens file. InvalidArgument "PATH:LINE: ..." for a malformed line or a
// token given twice, "PATH: no tokens" for a file without any; NotFound for a missing file.
absl::StatusOr<std::vector<Token>> ReadTokensFile(const std::string& path);

// Equality in time that depends on the lengths only (not on the first differing byte).
bool ConstantTimeEquals(absl::string_view a, absl::string_view b);

class Authenticator {
 public:
  // Empty `tokens_file`: no authentication (every caller is the anonymous admin). Else the
  // file's error when it cannot be read.
  static absl::StatusOr<std::unique_ptr<Authenticator>> Create(const std::string& tokens_file);

  // The caller of a request: its token's identity, after checking the "authorization" metadata
  // names a known token (an admin one when `admin`). UNAUTHENTICATED (missing, not a bearer
  // token, unknown) or PERMISSION_DENIED (admin needed).
  absl::StatusOr<jobs::Caller> Identify(const grpc::ServerContextBase& ctx, bool admin) const;
  // The same for a token presented some other way (the live page's WebSocket).
  absl::StatusOr<jobs::Caller> CheckToken(absl::string_view presented, bool admin) const;
  // Re-reads the tokens file; a file that fails to parse keeps the previous tokens (logged).
  void Reload();

 private:
  using Tokens = std::vector<Token>;
  Authenticator(std::string tokens_file, Tokens tokens);
  std::shared_ptr<const Tokens> Snapshot() const ABSL_LOCKS_EXCLUDED(mu_);

  const std::string tokens_file_;  // empty: no authentication
  mutable absl::Mutex mu_;
  std::shared_ptr<const Tokens> tokens_ ABSL_GUARDED_BY(mu_);
};

// Plaintext without TLS files; TLS with both; InvalidArgument with one of them only; the read
// error of an unreadable file.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const SecurityOptions& security);

// Closed by default: FailedPrecondition naming the flag for a non-loopback --host (or
// --web-host, when the live page is on) without tokens or TLS, unless allow_insecure.
absl::Status CheckExposure(const ServerOptions& options);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_AUTH_H_
