// Prometheus metrics of the server (prometheus-cpp), all named mixmatch_*:
//   mixmatch_rpcs_total{method, code}            RPCs finished, by final status code
//   mixmatch_rpc_duration_seconds{method}         RPC wall time (streams: whole session)
//   mixmatch_step_duration_seconds                one batched model step
//   mixmatch_step_batch_size                      sessions per batched step
//   mixmatch_active_sessions                      running StreamReaction sessions
//   mixmatch_session_limit                        --max-sessions
//   mixmatch_frame_latency_seconds                leader frame arrival to its answer queued
//                                                 (FollowerFrame.server_latency_seconds); a
//                                                 bucket at 11.1 ms, the 90 fps budget
//   mixmatch_frames_in_total / _out_total / _dropped_total   leader frames, answers, drops
//   mixmatch_models_loaded                        model versions serving
//   mixmatch_model_load_duration_seconds          one version's load time
//   mixmatch_model_load_failures_total            failed version loads
//   mixmatch_model_load_ok{model, version}        1: the last load of the version's folder
//                                                 succeeded; 0: it failed (an older copy may
//                                                 serve, see ListModels' load_ok)
//   mixmatch_grpc_calls_total{result}             gRPC's own count of calls (channelz, sampled
//                                                 once a second): started, succeeded, failed.
//                                                 A call gRPC refuses before any handler (a
//                                                 unary message over --max-message-bytes) is
//                                                 started but neither succeeded nor failed,
//                                                 and is in no mixmatch_rpcs_total series
//   mixmatch_generate_queued                      Generate calls waiting for a work thread
//   mixmatch_generate_rejected_total              Generate calls refused: the queue was full
//   mixmatch_build_info{version}                  1
//
// Thread safety: every member is thread-safe (prometheus-cpp metrics are atomic).
#ifndef MIXMATCH_SERVER_METRICS_H_
#define MIXMATCH_SERVER_METRICS_H_

#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"

namespace mixmatch::server {

inline constexpr char kServerVersion[] = "0.1.0";

class Metrics {
 public:
  Metrics();
  const std::shared_ptr<prometheus::Registry>& registry() const { return registry_; }
  // The readiness registry: mixmatch_serving alone, served at /ready as well as in /metrics,
  // for proxies whose HTTP checks cannot speak gRPC's health protocol (HAProxy: `http-check
  // expect string "mixmatch_serving 1"`; the help text must not hold that string). 1 while the
  // health service says SERVING.
  const std::shared_ptr<prometheus::Registry>& ready_registry() const { return ready_registry_; }
  prometheus::Gauge& serving() { return *serving_; }
  // The text exposition of every metric (what /metrics serves).
  std::string Serialize() const;

  void RpcDone(const std::string& method, const std::string& code, double seconds);
  prometheus::Histogram& step_seconds() { return *step_seconds_; }
  prometheus::Histogram& batch_size() { return *batch_size_; }
  prometheus::Gauge& active_sessions() { return *active_sessions_; }
  prometheus::Gauge& session_limit() { return *session_limit_; }
  prometheus::Histogram& frame_latency() { return *frame_latency_; }
  prometheus::Counter& frames_in() { return *frames_in_; }
  prometheus::Counter& frames_out() { return *frames_out_; }
  prometheus::Counter& frames_dropped() { return *frames_dropped_; }
  prometheus::Counter& resume_points() { return *resume_points_; }
  prometheus::Counter& sessions_resumed() { return *sessions_resumed_; }
  prometheus::Gauge& models_loaded() { return *models_loaded_; }
  prometheus::Histogram& load_seconds() { return *load_seconds_; }
  prometheus::Counter& load_failures() { return *load_failures_; }
  prometheus::Gauge& generate_queued() { return *generate_queued_; }
  prometheus::Counter& generate_rejected() { return *generate_rejected_; }
  // One entry per version folder on disk after a reload: (model, version, ok). Versions no
  // longer on disk lose their series.
  // Adds what gRPC's channelz counted since the last call (every server of the process).
  void SampleGrpcCalls() ABSL_LOCKS_EXCLUDED(grpc_mu_);
  void SetLoadStatus(const std::vector<std::pair<std::pair<std::string, std::string>, bool>>& all)
      ABSL_LOCKS_EXCLUDED(load_ok_mu_);

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>* rpcs_;
  prometheus::Family<prometheus::Histogram>* rpc_seconds_;
  prometheus::Histogram* step_seconds_;
  prometheus::Histogram* batch_size_;
  prometheus::Gauge* active_sessions_;
  prometheus::Gauge* session_limit_;
  prometheus::Histogram* frame_latency_;
  prometheus::Counter* frames_in_;
  prometheus::Counter* frames_out_;
  prometheus::Counter* frames_dropped_;
  std::shared_ptr<prometheus::Registry> ready_registry_;
  prometheus::Gauge* serving_;
  prometheus::Counter* resume_points_;
  prometheus::Counter* sessions_resumed_;
  prometheus::Gauge* models_loaded_;
  prometheus::Histogram* load_seconds_;
  prometheus::Counter* load_failures_;
  prometheus::Gauge* generate_queued_;
  prometheus::Counter* generate_rejected_;
  prometheus::Family<prometheus::Gauge>* load_ok_;
  prometheus::Family<prometheus::Counter>* grpc_calls_;
  absl::Mutex grpc_mu_;
  int64_t grpc_seen_[3] ABSL_GUARDED_BY(grpc_mu_) = {0, 0, 0};
  absl::Mutex load_ok_mu_;
  std::set<std::pair<std::string, std::string>> load_ok_series_ ABSL_GUARDED_BY(load_ok_mu_);
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_METRICS_H_
