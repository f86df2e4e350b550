// The requests of mixmatch.v1.Reaction turned into the model's terms, apart from gRPC: a
// Label into a label vector, a SessionConfig into a ReactionSession, a GenerateRequest into
// its follower (validated, normalised as streaming does, one GeneratorForward over the whole
// sequence). Errors are InvalidArgument naming the field (ResourceExhausted beyond a limit).
// Used by server.cc's reactors and work threads, and by the fuzz targets
// fuzz/generate_request_fuzz.cc and fuzz/session_fuzz.cc, which so feed the server's own code.
//
// Thread safety: free functions; models are immutable.
#ifndef MIXMATCH_SERVER_REQUESTS_H_
#define MIXMATCH_SERVER_REQUESTS_H_

#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "mixmatch/v1/reaction.pb.h"
#include "model/nn/tensor.h"
#include "server/model_registry.h"
#include "server/session.h"

namespace mixmatch::server {

// A Label message as the model's (1, N) label vector (coordinates.h ResolveLabel); errors name
// `field`.
absl::StatusOr<nn::Mat> LabelFromProto(const ::mixmatch::v1::Label& label, const LoadedModel& model,
                                       absl::string_view field);

// The server's settings a stream takes unless its config says otherwise.
struct SessionDefaults {
  int label_blend_frames = 4;  // ServerOptions::label_blend_frames (config 0 = this)
  double forecast_gain = 0.5;  // ServerOptions::forecast_gain
  float max_coordinate = 100;  // ServerOptions::max_coordinate, metres
  double tick_phase = 0;       // SessionOptions::tick_phase
};

// The session a stream's first message asks for on `model` (already resolved from
// config.model): label, convention, resample mode, rig, frame rate, blend.
absl::StatusOr<std::unique_ptr<ReactionSession>> SessionFromConfig(
    const ::mixmatch::v1::SessionConfig& c, std::shared_ptr<const LoadedModel> model,
    const SessionDefaults& defaults);

// SessionConfig.resume_every's largest value.
constexpr uint32_t kMaxResumeEvery = 100000;

// The session a config with `resume` continues (ReactionSession::Restore, its errors): the
// token parsed (InvalidArgument "config.resume" if it is not one), the settings the token
// holds checked unset in the config (InvalidArgument naming the field), the model version it
// names looked up in `registry` (FailedPrecondition when this server does not hold it).
absl::StatusOr<std::unique_ptr<ReactionSession>> ResumeSession(
    const ModelRegistry& registry, const ::mixmatch::v1::SessionConfig& c, int64_t now_ns);

struct GenerateLimits {
  int max_frames = 10000;      // ServerOptions::max_generate_frames
  float max_coordinate = 100;  // ServerOptions::max_coordinate, metres
};

// Fills resp (follower poses in the request's convention, model_version). `cancelled` is
// polled between the stages: a call cancelled meanwhile stops (Cancelled); the forward pass
// itself (at most limits.max_frames frames) is not interrupted. Internal when a validated
// request still fails in the model.
absl::Status RunGenerate(const LoadedModel& m, const ::mixmatch::v1::GenerateRequest& req,
                         const GenerateLimits& limits, ::mixmatch::v1::GenerateResponse* resp,
                         const std::function<bool()>& cancelled);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_REQUESTS_H_
