// Prometheus metrics of the server (prometheus-cpp), all named mixmatch_*:
//   mixmatch_rpcs_total{method, code}            RPCs finished, by final status code
//   mixmatch_rpc_duration_seconds{method}         RPC wall time (streams: whole session)
//   mixmatch_step_duration_seconds                one batched model step
//   mixmatch_step_batch_size                      sessions per batched step
//   mixmatch_active_sessions                      running StreamReaction sessions
//   mixmatch_frames_in_total / _out_total / _dropped_total   leader frames, answers, drops
//   mixmatch_models_loaded                        model versions serving
//   mixmatch_model_load_duration_seconds          one version's load time
//   mixmatch_model_load_failures_total            failed version loads
//   mixmatch_build_info{version}                  1
//
// Thread safety: every member is thread-safe (prometheus-cpp metrics are atomic).
#ifndef MIXMATCH_SERVER_METRICS_H_
#define MIXMATCH_SERVER_METRICS_H_

#include <memory>
#include <string>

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
  // The text exposition of every metric (what /metrics serves).
  std::string Serialize() const;

  void RpcDone(const std::string& method, const std::string& code, double seconds);
  prometheus::Histogram& step_seconds() { return *step_seconds_; }
  prometheus::Histogram& batch_size() { return *batch_size_; }
  prometheus::Gauge& active_sessions() { return *active_sessions_; }
  prometheus::Counter& frames_in() { return *frames_in_; }
  prometheus::Counter& frames_out() { return *frames_out_; }
  prometheus::Counter& frames_dropped() { return *frames_dropped_; }
  prometheus::Gauge& models_loaded() { return *models_loaded_; }
  prometheus::Histogram& load_seconds() { return *load_seconds_; }
  prometheus::Counter& load_failures() { return *load_failures_; }

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>* rpcs_;
  prometheus::Family<prometheus::Histogram>* rpc_seconds_;
  prometheus::Histogram* step_seconds_;
  prometheus::Histogram* batch_size_;
  prometheus::Gauge* active_sessions_;
  prometheus::Counter* frames_in_;
  prometheus::Counter* frames_out_;
  prometheus::Counter* frames_dropped_;
  prometheus::Gauge* models_loaded_;
  prometheus::Histogram* load_seconds_;
  prometheus::Counter* load_failures_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_METRICS_H_
