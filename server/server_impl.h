// Internal to the server layer: the state one ReactionServer shares with its services and
// stream reactors (server.cc wires it; reaction_service.cc, admin_service.cc and
// stream_reactor.cc use it). Not for other layers.
#ifndef MIXMATCH_SERVER_SERVER_IMPL_H_
#define MIXMATCH_SERVER_SERVER_IMPL_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "grpcpp/grpcpp.h"
#include "prometheus/exposer.h"
#include "server/auth.h"
#include "server/callback_threads.h"
#include "server/jobs/augment_service.h"
#include "server/live_page.h"
#include "server/metrics.h"
#include "server/model_registry.h"
#include "server/server.h"
#include "server/step_batcher.h"
#include "server/stream_reactor.h"
#include "server/work_queue.h"

namespace mixmatch::server {

inline constexpr char kReactionService[] = "mixmatch.v1.Reaction";
inline constexpr char kAdminService[] = "mixmatch.v1.Admin";

inline int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// absl and gRPC status codes share the google.rpc.Code numbering.
inline grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

inline std::string CodeName(grpc::StatusCode code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

// The services (reaction_service.cc, admin_service.cc).
std::unique_ptr<grpc::Service> NewReactionService(ReactionServer::Impl* impl);
std::unique_ptr<grpc::Service> NewAdminService(ReactionServer::Impl* impl);

class ReactionServer::Impl {
 public:
  explicit Impl(const ServerOptions& o) : options(o), registry(o.models_dir) {}

  absl::StatusOr<std::vector<LoadResult>> Reload();
  void SetHealth(bool serving);
  // OK without tokens; else the call's "authorization: Bearer TOKEN" must name a known token
  // (an admin one when `admin`): Authenticator::Identify.
  absl::Status Authorize(const grpc::ServerContextBase* ctx, bool admin) const {
    return auth->Identify(*ctx, admin).status();
  }
  void ReapIdle();

  // Session tracking (cap, idle timeout, drain).
  bool AddSession(uint64_t id, const std::shared_ptr<StreamControl>& r) ABSL_LOCKS_EXCLUDED(mu);
  void RemoveSession(uint64_t id) ABSL_LOCKS_EXCLUDED(mu);
  int NumSessions() const ABSL_LOCKS_EXCLUDED(mu);
  // The sessions still alive (the reaper's and the drain's snapshot).
  std::vector<std::shared_ptr<StreamControl>> LiveSessions() const ABSL_LOCKS_EXCLUDED(mu);

  const ServerOptions options;
  Metrics metrics;
  ModelRegistry registry;
  std::unique_ptr<Authenticator> auth;  // set before the port opens
  std::unique_ptr<WorkQueue> work;
  std::unique_ptr<StepBatcher> batcher;
  std::unique_ptr<jobs::JobSystem> jobs;  // outlives grpc_server (its service is registered)
  std::unique_ptr<grpc::Server> grpc_server;
  std::unique_ptr<prometheus::Exposer> exposer;
  std::unique_ptr<LivePage> live;  // before grpc_server goes: its calls are this server's
  std::unique_ptr<grpc::Service> reaction_service, admin_service;
  int port = 0, metrics_port = -1, web_port = -1;
  std::atomic<bool> draining{false};
  std::atomic<uint64_t> next_session{1};
  std::atomic<int> generate_queued{0};  // Generate calls submitted and not yet started
  absl::Notification first_load_done, shutdown_done;
  std::thread loader, reaper;
  std::unique_ptr<CallbackThreadParking> parking;  // after grpc_server: destroyed before it

  mutable absl::Mutex mu;
  std::map<uint64_t, std::weak_ptr<StreamControl>> sessions ABSL_GUARDED_BY(mu);
  bool stop_reaper ABSL_GUARDED_BY(mu) = false;
  bool shutdown_started ABSL_GUARDED_BY(mu) = false;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_SERVER_IMPL_H_
