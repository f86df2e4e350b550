// The mixmatch reaction server: the gRPC services (mixmatch.v1.Reaction, mixmatch.v1.Admin,
// grpc.health.v1.Health, reflection), the model registry, the step batcher and the metrics
// endpoint, wired together. main.cc only parses flags into ServerOptions.
//
// Life cycle: Start() binds the port and serves at once, with health NOT_SERVING and the
// model RPCs answering UNAVAILABLE until the first load completes (in the background); then
// health is SERVING. Reload() swaps models atomically (and re-reads the tokens file).
// Drain() turns health NOT_SERVING, refuses new streams and Generate calls with UNAVAILABLE
// and waits (up to a deadline) for running streams to end, then ends the rest with UNAVAILABLE
// "server is draining: ..."; Shutdown() then stops everything: queued Generate calls and
// reloads end UNAVAILABLE unrun, running ones are waited for (a process bounds that wait
// itself: server/main.cc).
//
// Thread safety: all public methods are thread-safe.
#ifndef MIXMATCH_SERVER_SERVER_H_
#define MIXMATCH_SERVER_SERVER_H_

#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "server/jobs/jobs_options.h"
#include "server/model_registry.h"

namespace mixmatch::server {

// Where the server listens. Closed by default: loopback only; another address needs tokens or
// TLS, or SecurityOptions::allow_insecure.
struct ListenOptions {
  std::string host = "127.0.0.1";  // default loopback
  int port = 50051;                // default 50051; 0 picks a free port (see port())
  // Default empty. A path: also listen on this Unix-domain socket (gRPC address unix:PATH, the
  // same services, credentials and tokens) for clients on the same machine, which then skip
  // the TCP/IP stack. A socket left at the path (a crashed server's) is replaced; any other file
  // there fails the start.
  std::string unix_socket;
  int metrics_port = 9464;                 // default 9464; 0 picks a free port; -1 disables
  std::string metrics_host = "127.0.0.1";  // default loopback only
  int web_port = -1;                   // the live page (server/live_page.h): -1 = off (default);
                                       // 0 picks a free port (logged)
  std::string web_host = "127.0.0.1";  // default loopback only
  int max_message_bytes = 4 << 20;     // default 4 MiB per message (RESOURCE_EXHAUSTED)
  // gRPC's callback threads that serve RPCs (server/callback_threads.h); the rest are parked.
  // Default 0: all that gRPC starts (1.51: max(2, min(16, cores / 2))).
  int callback_threads = 0;
};

// The step batcher (server/step_batcher.h): streams' model steps batched across sessions.
struct BatchingOptions {
  int step_threads = 2;  // default 2 batcher workers (server/README.md)
  int max_batch = 64;    // default 64 sessions per batched step
  absl::Duration max_batch_wait = absl::Milliseconds(1);  // default 1 ms
  // Default false. True: the batcher's workers run under SCHED_FIFO (BatcherOptions::realtime);
  // without the privilege the server logs a warning and runs them at normal priority.
  bool step_realtime = false;
};

// Streams (StreamReaction) and their sessions.
struct StreamLimits {
  int max_sessions = 1024;    // default 1024 concurrent streams (RESOURCE_EXHAUSTED)
  int stream_queue = 64;      // default 64 answers queued per stream (then drop oldest)
  int max_pending_ticks = 8;  // default 8 unstepped ticks per stream (then stop reading)
  absl::Duration idle_timeout = absl::Seconds(30);  // default 30 s without a frame
  int label_blend_frames = 4;                       // default 4 model frames
  double forecast_gain = 0.5;  // default 0.5: RESAMPLE_FORECAST's forecast share (SessionOptions)
  // Default false: each session's model grid starts at its first frame (streams equal offline
  // inference). True (--tick-phase spread): session k's grid starts frac(k * 0.618...) of a
  // model period later (SessionOptions::tick_phase), so that the model steps of clients that
  // send in lockstep are spread over the period instead of falling due in the same frame.
  bool spread_tick_phase = false;
  absl::Duration drain_timeout = absl::Seconds(10);  // default 10 s for Drain
};

// Unary Generate calls, and model reloads, run on a work queue of their own.
struct GenerateOptions {
  int work_threads = 1;             // default 1 thread for Generate and reloads
  int max_generate_frames = 10000;  // default 10000 frames per Generate (RESOURCE_EXHAUSTED)
  // Default 16 Generate calls waiting for a work thread (RESOURCE_EXHAUSTED beyond). A waiting
  // call whose client cancelled or whose deadline passed is dropped unrun; at shutdown the
  // waiting calls end UNAVAILABLE.
  int max_generate_queue = 16;
};

struct SecurityOptions {
  // TLS: both files set = TLS with this certificate chain and private key (PEM); default
  // empty = plaintext.
  std::string tls_cert_file;
  std::string tls_key_file;
  // Bearer tokens, one per line ("TOKEN [admin] [name=NAME]"; # comments). Default empty = no
  // authentication. With tokens, every Reaction and Admin RPC needs "authorization: Bearer
  // TOKEN" (UNAUTHENTICATED otherwise) and ReloadModels an admin token (PERMISSION_DENIED).
  // A token's identity (NAME, else "token-" and 12 hex digits of the token's SHA-256) owns the
  // augmentation jobs it submits: other identities get NOT_FOUND for them, admins see all.
  // Health is always open; reflection (schema only) too. The file is re-read on every reload
  // (SIGHUP or ReloadModels); a file that fails to parse keeps the previous tokens
  // (server/auth.h).
  std::string tokens_file;
  // Default false: Start refuses a non-loopback `host` (or `web_host`) without tokens or TLS
  // (FailedPrecondition naming the flags). True (--insecure yes): serve it open anyway, e.g.
  // behind a proxy that authenticates.
  bool allow_insecure = false;
};

// Every setting of a server, grouped as the flags are (server/flags.cc, `--help`).
struct ServerOptions {
  std::string models_dir = "models";  // default "models": <name>/<version>/ folders
  ListenOptions listen;
  BatchingOptions batching;
  StreamLimits streams;
  GenerateOptions generate;
  SecurityOptions security;
  // Default 100 metres: the largest |coordinate| any request (stream frame, Generate, job
  // leader, rig) may carry.
  float max_coordinate = 100;
  // Augmentation jobs (mixmatch.v1.Augmentation, server/jobs/): the --jobs-db, --job-* flags.
  // Default no database: the service answers UNAVAILABLE. Tokens apply to it as to Reaction.
  jobs::JobsOptions jobs;
  // Test seam: runs on the loading thread before the first load (e.g. to hold it).
  std::function<void()> before_first_load;
  // Test seam: runs on the work thread as each Generate call starts (e.g. to hold it).
  std::function<void()> before_generate;
};

class ReactionServer {
 public:
  // Starts serving (binding the port) and begins loading models in the background.
  // Unavailable when the port cannot be bound.
  static absl::StatusOr<std::unique_ptr<ReactionServer>> Start(const ServerOptions& options);
  ~ReactionServer();  // Shutdown()

  int port() const;          // the bound port
  int metrics_port() const;  // the bound metrics port, -1 when disabled
  int web_port() const;      // the live page's port, -1 when off
  // Blocks until the first model load has finished (or the timeout passed). True if loaded.
  bool WaitUntilLoaded(absl::Duration timeout);
  // Reloads the models directory (blocking; file I/O). Per-version results.
  absl::StatusOr<std::vector<LoadResult>> Reload();
  // Queues Reload() on the work threads and returns at once (SIGHUP: the signal thread must
  // stay free for SIGTERM).
  void ReloadInBackground();
  void Drain(absl::Duration timeout);
  void Shutdown();
  // Blocks until Shutdown() has been called and completed.
  void Wait();

  int active_sessions() const;
  const ModelRegistry& registry() const;
  std::string MetricsText() const;

  class Impl;

 private:
  explicit ReactionServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_SERVER_H_
