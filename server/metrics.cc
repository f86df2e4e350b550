#include "server/metrics.h"

#include "prometheus/text_serializer.h"

namespace mixmatch::server {
namespace {

prometheus::Histogram::BucketBoundaries LatencyBuckets() {
  // 10 us .. ~10 s, a factor of about 2.5 per bucket.
  return {1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3,
          1e-2, 2.5e-2, 5e-2, 0.1,  0.25,   0.5,  1,    2.5,    10};
}

}  // namespace

Metrics::Metrics() : registry_(std::make_shared<prometheus::Registry>()) {
  using prometheus::BuildCounter;
  using prometheus::BuildGauge;
  using prometheus::BuildHistogram;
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

std::string Metrics::Serialize() const {
  prometheus::TextSerializer s;
  return s.Serialize(registry_->Collect());
}

}  // namespace mixmatch::server
