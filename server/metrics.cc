#include "server/metrics.h"

#include <grpc/grpc.h>
#include <grpc/support/alloc.h>

#include "absl/strings/numbers.h"
#include "model/util/json.h"
#include "prometheus/text_serializer.h"

namespace mixmatch::server {
namespace {

prometheus::Histogram::BucketBoundaries LatencyBuckets() {
  // 10 us .. ~10 s, a factor of about 2.5 per bucket.
  return {1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3,
          1e-2, 2.5e-2, 5e-2, 0.1,  0.25,   0.5,  1,    2.5,    10};
}

}  // namespace

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      ready_registry_(std::make_shared<prometheus::Registry>()) {
  using prometheus::BuildCounter;
  using prometheus::BuildGauge;
  using prometheus::BuildHistogram;
  serving_ = &BuildGauge()
                  .Name("mixmatch_serving")
                  .Help("Whether the server is SERVING: 1 (models loaded, not draining) or 0")
                  .Register(*ready_registry_)
                  .Add({});
  auto& r = *registry_;
  rpcs_ = &BuildCounter().Name("mixmatch_rpcs_total").Help("RPCs finished").Register(r);
  rpc_seconds_ = &BuildHistogram()
                      .Name("mixmatch_rpc_duration_seconds")
                      .Help("RPC wall time (streams: the whole session)")
                      .Register(r);
  step_seconds_ = &BuildHistogram()
                       .Name("mixmatch_step_duration_seconds")
                       .Help("One batched model step")
                       .Register(r)
                       .Add({}, LatencyBuckets());
  batch_size_ =
      &BuildHistogram()
           .Name("mixmatch_step_batch_size")
           .Help("Sessions per batched model step")
           .Register(r)
           .Add({}, prometheus::Histogram::BucketBoundaries{1, 2, 4, 8, 16, 32, 64, 128, 256, 512});
  active_sessions_ = &BuildGauge()
                          .Name("mixmatch_active_sessions")
                          .Help("Running StreamReaction sessions")
                          .Register(r)
                          .Add({});
  session_limit_ = &BuildGauge()
                        .Name("mixmatch_session_limit")
                        .Help("Most concurrent StreamReaction sessions (--max-sessions)")
                        .Register(r)
                        .Add({});
  // Around the 90 fps frame budget (11.1 ms), which has a bucket of its own so that the share
  // of late answers is exact.
  frame_latency_ = &BuildHistogram()
                        .Name("mixmatch_frame_latency_seconds")
                        .Help("Leader frame arrival to its answer queued (server side)")
                        .Register(r)
                        .Add({}, prometheus::Histogram::BucketBoundaries{
                                     2.5e-4, 5e-4, 1e-3, 2e-3, 3e-3, 5e-3, 7.5e-3, 0.0111, 0.015,
                                     0.025, 0.05, 0.1, 0.25, 1});
  frames_in_ = &BuildCounter()
                    .Name("mixmatch_frames_in_total")
                    .Help("Leader frames received")
                    .Register(r)
                    .Add({});
  frames_out_ = &BuildCounter()
                     .Name("mixmatch_frames_out_total")
                     .Help("Follower frames sent")
                     .Register(r)
                     .Add({});
  frames_dropped_ = &BuildCounter()
                         .Name("mixmatch_frames_dropped_total")
                         .Help("Follower frames dropped because a client read too slowly")
                         .Register(r)
                         .Add({});
  resume_points_ = &BuildCounter()
                        .Name("mixmatch_resume_points_total")
                        .Help("Resume points sent to streams (SessionConfig.resume_every)")
                        .Register(r)
                        .Add({});
  sessions_resumed_ = &BuildCounter()
                           .Name("mixmatch_sessions_resumed_total")
                           .Help("Streams that continued a session from a resume token")
                           .Register(r)
                           .Add({});
  models_loaded_ = &BuildGauge()
                        .Name("mixmatch_models_loaded")
                        .Help("Model versions serving")
                        .Register(r)
                        .Add({});
  load_seconds_ = &BuildHistogram()
                       .Name("mixmatch_model_load_duration_seconds")
                       .Help("Load time of one model version")
                       .Register(r)
                       .Add({}, LatencyBuckets());
  load_failures_ = &BuildCounter()
                        .Name("mixmatch_model_load_failures_total")
                        .Help("Model versions that failed to load")
                        .Register(r)
                        .Add({});
  generate_queued_ = &BuildGauge()
                          .Name("mixmatch_generate_queued")
                          .Help("Generate calls waiting for a work thread")
                          .Register(r)
                          .Add({});
  generate_rejected_ = &BuildCounter()
                            .Name("mixmatch_generate_rejected_total")
                            .Help("Generate calls refused because the queue was full")
                            .Register(r)
                            .Add({});
  grpc_calls_ = &BuildCounter()
                     .Name("mixmatch_grpc_calls_total")
                     .Help(
                         "gRPC's own count of calls (channelz), also those refused before a "
                         "handler")
                     .Register(r);
  for (const char* result : {"started", "succeeded", "failed"}) {
    grpc_calls_->Add({{"result", result}});
  }
  load_ok_ = &BuildGauge()
                  .Name("mixmatch_model_load_ok")
                  .Help("1 when the last load of the version's folder succeeded, else 0")
                  .Register(r);
  BuildGauge()
      .Name("mixmatch_build_info")
      .Help("Build information")
      .Register(r)
      .Add({{"version", kServerVersion}})
      .Set(1);
}

void Metrics::RpcDone(const std::string& method, const std::string& code, double seconds) {
  rpcs_->Add({{"method", method}, {"code", code}}).Increment();
  rpc_seconds_->Add({{"method", method}}, LatencyBuckets()).Observe(seconds);
}

void Metrics::SampleGrpcCalls() {
  char* text = grpc_channelz_get_servers(0);
  if (text == nullptr) return;
  auto j = Json::Parse(text);
  gpr_free(text);
  if (!j.ok() || !j->is_object()) return;
  const Json* servers = j->find("server");
  if (servers == nullptr || !servers->is_array()) return;
  static constexpr const char* kKeys[3] = {"callsStarted", "callsSucceeded", "callsFailed"};
  static constexpr const char* kResults[3] = {"started", "succeeded", "failed"};
  int64_t now[3] = {0, 0, 0};
  for (const Json& server : servers->items()) {
    const Json* data = server.find("data");
    if (data == nullptr || !data->is_object()) continue;
    for (int k = 0; k < 3; ++k) {
      const Json* v = data->find(kKeys[k]);
      int64_t n = 0;  // proto3 JSON writes int64 as a string; absent = 0
      if (v != nullptr && v->is_string() && absl::SimpleAtoi(v->as_string(), &n)) now[k] += n;
    }
  }
  absl::MutexLock lock(&grpc_mu_);
  for (int k = 0; k < 3; ++k) {
    // A server that went away takes its counts along: only growth is added.
    if (now[k] > grpc_seen_[k]) {
      grpc_calls_->Add({{"result", kResults[k]}})
          .Increment(static_cast<double>(now[k] - grpc_seen_[k]));
    }
    grpc_seen_[k] = now[k];
  }
}

void Metrics::SetLoadStatus(
    const std::vector<std::pair<std::pair<std::string, std::string>, bool>>& all) {
  absl::MutexLock lock(&load_ok_mu_);
  std::set<std::pair<std::string, std::string>> now;
  for (const auto& [key, ok] : all) {
    load_ok_->Add({{"model", key.first}, {"version", key.second}}).Set(ok ? 1 : 0);
    now.insert(key);
  }
  for (const auto& key : load_ok_series_) {
    if (now.count(key) == 0) {
      load_ok_->Remove(&load_ok_->Add({{"model", key.first}, {"version", key.second}}));
    }
  }
  load_ok_series_ = std::move(now);
}

std::string Metrics::Serialize() const {
  prometheus::TextSerializer s;
  std::vector<prometheus::MetricFamily> all = registry_->Collect();
  for (auto& f : ready_registry_->Collect()) all.push_back(std::move(f));
  return s.Serialize(all);
}

}  // namespace mixmatch::server
