// The live page: a browser page where a person picks a leader (an SBU sequence of the server's
// data set, or an uploaded motion file), mixes labels with sliders while it plays, and sees the
// follower react in real time. Off by default (--web-port), loopback by default (--web-host).
//
// Browsers cannot speak bidirectional gRPC, so this is a bridge (civetweb, which the metrics
// endpoint already brings): every WebSocket on /ws becomes one StreamReaction call of this
// same server over its own gRPC port, so a page session is a gRPC stream like any other: the
// same session code, limits (--max-sessions, --idle-timeout, message sizes), validation,
// metrics, logs and drain. Messages are StreamRequest / StreamResponse in protobuf's JSON
// mapping, plus {"writesDone": true}: the page is done sending (the call is half-closed, the
// server answers what is in flight and ends the stream). When the call ends the bridge sends
// {"status": {"code": "OK" | "INVALID_ARGUMENT" | ..., "message": ...}} and closes the socket. A
// message that is not such JSON ends it with INVALID_ARGUMENT.
//
//   GET  /                  the page (viz/web/live.html with live.js and three.js inline)
//   GET  /api/models        [{name, version, default, streamable, native_fps, class_names,
//                             joint_names}] of the loaded models
//   GET  /api/leaders       [{id, class}]: the classes 3..8 of the SBU data set (--sbu-dir)
//   GET  /api/leader?id=ID  that sequence as motion JSON (motion_io.h), metres, Y up
//   POST /api/upload?name=F the body as a motion file named F (.bvh, .json, .csv, .txt):
//                           motion JSON of its leader with the model's joints (by name or a
//                           rig's joint map, model/data/joint_map.h), or 400 with the
//                           parser's message (file and line) or the joints it cannot place
//   GET  /ws?token=T        the WebSocket bridge
// With bearer tokens configured, /api/* and /ws need ?token= (401 otherwise); the page asks.
//
// Thread safety: Start and the destructor from one thread; civetweb's threads serve requests.
#ifndef MIXMATCH_SERVER_LIVE_PAGE_H_
#define MIXMATCH_SERVER_LIVE_PAGE_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/model_registry.h"

namespace mixmatch::server {

struct LivePageOptions {
  std::string host = "127.0.0.1";  // default loopback only
  int port = 0;                    // 0 picks a free port (see LivePage::port())
  std::string grpc_target;         // this server's gRPC address, e.g. "127.0.0.1:50051"
  std::string tls_ca_file;         // the server's certificate chain when it serves TLS
  std::string sbu_dir;             // leaders for /api/leaders; empty: none offered
  int max_connections = 16;        // WebSockets at once (more are refused)
  int max_upload_bytes = 8 << 20;  // default 8 MiB per uploaded file (413 beyond)
  // OK when the token may use the page's API (always OK without tokens).
  std::function<absl::Status(const std::string& token)> authorize;
};

class LivePage {
 public:
  // Unavailable when the port cannot be bound; FailedPrecondition when this build has no page
  // script (viz/web's npm packages missing).
  static absl::StatusOr<std::unique_ptr<LivePage>> Start(const LivePageOptions& options,
                                                         const ModelRegistry* registry);
  ~LivePage();  // closes every WebSocket (cancelling its call) and stops serving
  int port() const;

  class Impl;

 private:
  explicit LivePage(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_LIVE_PAGE_H_
