// One streaming session's logic, free of gRPC and threads: leader frames in (client
// coordinates and clock), model ticks out (normalised frames at the model's native rate),
// follower ticks back in, answers out (client coordinates, one per leader frame, in order).
//
// Pipeline per leader frame:
//   client pose -> CoordinateMap::ToModel -> [resample to model ticks] -> StreamNormalizer ->
//   tick (normalised leader frame + blended label)        ... the stepper runs the tick ...
//   follower tick -> DenormalizeFrame (that tick's transform) -> [resample to client times]
//   -> CoordinateMap::ToClient -> answer tagged with the leader frame's seq.
//
// Rates. With the client's fps equal to the model's native fps ("direct"), leader frame i is
// model tick i and answer i is follower tick i: exactly offline inference on the same frames.
// Otherwise the model ticks at t0 + (phase + k) / native_fps (t0 = the first frame's time,
// phase = SessionOptions::tick_phase, default 0):
//   in:  tick k is the linear interpolation of the two leader frames around its time, made
//        as soon as the first leader frame at or after it arrives (no delay).
//   out: kForecast (the default) answers a leader frame as soon as the ticks its frame made are
//        stepped. Follower tick k (time tau_k) starts a segment from d_k, where the previous
//        segment had got to at tau_k (d_0 = f_0), towards the forecast
//        g_k = f_k + b (f_k - f_(k-1)) (g_0 = f_0; b = forecast_gain); an answer at time t is
//        d_k + (g_k - d_k) (t - tau_k) / period. The path is continuous by construction
//        (d_(k+1) = g_k) and never waits: a forecast error is absorbed over the next period
//        instead of showing as a jump. b = 0 plays the model's path one period late (as
//        smooth as the model); b = 1 forecasts at constant velocity (least lag, but the
//        forecast amplifies the model's frame-to-frame jitter); per 90 fps answer the pose
//        moves at most (1 + 2b) / 6 of a model step.
//        kInterpolate answers a leader frame at time t from the follower ticks around t, so
//        it waits for the first tick at or after t: up to one model frame of extra delay.
//        kExtrapolate answers it as soon as the ticks its frame made are stepped, linearly
//        extrapolating the last two follower ticks to t: no extra delay, but every new tick
//        can jump the pose by the forecast error.
// In all, a model with lookahead L answers L model frames late; the last ones come after the
// stream ends (Flush). Leader frames before the first tick (a phase > 0) are answered with the
// first follower tick, when it is stepped.
//
// Bones. Every answer is put on the session's bones (SessionOptions::rig, client units) with
// LoadedModel::ApplyRig, so resampled answers keep exact bone lengths too; without a rig an
// exact-bones model uses its rest bones, other models answer their raw positions.
//
// Labels: a new label takes effect from the next tick and is blended linearly over
// `label_blend_frames` ticks (label_t = old + (new - old) * min(1, (i + 1) / blend)).
//
// Thread safety: none. The owner serialises calls; state() is touched only by the stepper
// between TakeTick and OnFollower of that tick.
#ifndef MIXMATCH_SERVER_SESSION_H_
#define MIXMATCH_SERVER_SESSION_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/data/normalize.h"
#include "model/gan/generator_stepper.h"
#include "server/coordinates.h"
#include "server/model_registry.h"

namespace mixmatch::internal {
class SessionSnapshot;  // proto/mixmatch/internal/session_snapshot.proto
}  // namespace mixmatch::internal

namespace mixmatch::server {

enum class Resample { kForecast, kInterpolate, kExtrapolate };

struct SessionOptions {
  double client_fps = 0;                    // 0: every frame carries its timestamp
  int label_blend_frames = 4;               // default 4 model frames; <= 1 switches at once
  Resample resample = Resample::kForecast;  // default forecast blending (see above)
  double forecast_gain = 0.5;               // kForecast's b in [0, 1]; default 0.5 by measurement
  // The follower's bone lengths in client units (J; RigFromProto). Default empty: the model's.
  std::vector<float> rig;
  ClientConvention convention;     // default metres, Y up
  float max_abs_coordinate = 100;  // default 100: |coordinate| limit in metres
  // Default 0: the model's grid starts at the first leader frame, so a stream is stepped
  // exactly as offline inference resamples it. In [0, 1): the grid starts this fraction of a
  // model period later. The server spreads it over its sessions (--tick-phase spread) so that
  // clients sending in lockstep do not all fall due for a model step in the same frame. Not
  // used when the client's rate is the model's ("direct").
  double tick_phase = 0;
  // The follower's root at the first leader frame, client units (x, y, z; FollowerStartFromProto):
  // required by models that face it (LoadedModel::needs_follower_start; Create checks it with
  // ValidateFollowerStart), ignored by the others. Default empty.
  std::vector<float> follower_start;
};

// The tick phase of the k-th session under --tick-phase spread: frac(k * (sqrt(5) - 1) / 2),
// the golden-ratio sequence. Any n consecutive sessions get phases that split [0, 1) into
// gaps of at most three lengths (the three-gap theorem), the largest under 2 / n.
double SpreadTickPhase(uint64_t k);

struct Tick {
  std::vector<float> frame;  // (3J) normalised leader frame
  nn::Mat label;             // (1, N) the label for this tick
};

struct Answer {
  uint64_t seq = 0;
  double timestamp = 0;
  std::vector<float> pose;  // (3J) client coordinates
  bool extrapolated = false;
  int64_t arrival_ns = 0;  // when the leader frame that completed this answer arrived
};

class ReactionSession {
 public:
  // InvalidArgument for a label of the wrong width, fps outside (0, 1000] or a model that needs
  // the follower's start without it ("config.follower_start"); FailedPrecondition for a model
  // that cannot stream.
  static absl::StatusOr<std::unique_ptr<ReactionSession>> Create(
      std::shared_ptr<const LoadedModel> model, const nn::Mat& label,
      const SessionOptions& options);

  const LoadedModel& model() const { return *model_; }
  const std::shared_ptr<const LoadedModel>& model_ptr() const { return model_; }
  bool direct() const { return direct_; }
  double client_fps() const { return options_.client_fps; }
  gan::GeneratorState* state() { return &state_; }

  // Validates one leader frame (fields named "frame.seq", "frame.timestamp",
  // "frame.pose.positions", "frame.label"; "config.follower_start" for a first frame whose root
  // is within kMinFollowerDistance of it; when resampling, a frame more than 60 s after the
  // previous one is refused too, naming "frame.timestamp", or "config.fps" at a fixed rate) and
  // appends the ticks it makes due, and the answers it completes at once (kExtrapolate only).
  // On error nothing changes. `new_label` may be null.
  absl::Status AddFrame(uint64_t seq, double timestamp, absl::Span<const float> pose,
                        const nn::Mat* new_label, int64_t arrival_ns, std::vector<Tick>* ticks,
                        std::vector<Answer>* answers);
  // The stepper's follower (3J, normalised) for the oldest stepped tick; appends the answers
  // it completes.
  void OnFollower(const float* follower, std::vector<Answer>* answers);
  // Call after the stream's end, once every tick's follower has been passed to OnFollower
  // (Flush included): answers every leader frame still waiting (holding the last follower).
  void Finish(int64_t now_ns, std::vector<Answer>* answers);

  int64_t frames_in() const { return frames_in_; }
  int64_t ticks_out() const { return ticks_made_; }
  uint64_t last_seq() const { return last_seq_; }

  // Resuming (session_snapshot.cc). Snapshot writes the session's whole state: the settings,
  // the normaliser, the generator's state, both resampling sides and the leader frames not
  // answered yet. REQUIRES: no tick in flight (every tick AddFrame made has been stepped and
  // its follower, if the stepper gave one, passed to OnFollower), or the restored session
  // loses those ticks.
  void Snapshot(internal::SessionSnapshot* out) const;
  // The session continuing from `snapshot` on `model`, which must be the version it names
  // (name, version and checkpoint hash; FailedPrecondition otherwise). It answers every later
  // frame as the snapshotted session would have, and first the frames that were still waiting
  // (their answers may already have reached the client once: same seq, same pose). Their
  // latency counts from `now_ns`. InvalidArgument naming "config.resume" for a snapshot of
  // another format or one whose shapes or values do not fit the model.
  static absl::StatusOr<std::unique_ptr<ReactionSession>> Restore(
      std::shared_ptr<const LoadedModel> model, const internal::SessionSnapshot& snapshot,
      int64_t now_ns);

 private:
  ReactionSession() = default;
  struct Pending {
    uint64_t seq;
    double timestamp;
    double t;            // time on the resampling clock
    int64_t ticks_made;  // ticks made up to and including this frame
    int64_t arrival_ns;
  };
  void DrainPending(std::vector<Answer>* answers);
  void MakeTick(const float* model_frame, std::vector<Tick>* ticks);
  void Emit(const Pending& p, const float* model_pose, bool extrapolated,
            std::vector<Answer>* answers);

  std::shared_ptr<const LoadedModel> model_;
  SessionOptions options_;
  std::unique_ptr<CoordinateMap> map_;
  std::unique_ptr<StreamNormalizer> normalizer_;
  float follower_start_[3] = {0, 0, 0};  // options_.follower_start in model units, if set
  gan::GeneratorState state_;
  bool direct_ = true;
  double period_ = 0;  // 1 / native fps
  int J_ = 0;

  // Input side.
  uint64_t last_seq_ = 0;
  double last_timestamp_ = 0;
  double t0_ = 0, last_t_ = 0;
  std::vector<float> last_model_frame_;  // (3J) model units
  int64_t frames_in_ = 0;
  int64_t ticks_made_ = 0;
  nn::Mat label_from_, label_to_;  // (1, N) blending
  int blend_step_ = 0, blend_len_ = 1;

  // Output side.
  std::deque<FrameTransform> transforms_;  // of ticks made, not yet answered by the stepper
  std::deque<Pending> pending_;            // leader frames not yet answered
  int64_t followers_ = 0;                  // follower ticks received
  std::vector<float> f_prev_, f_last_;     // the last two follower ticks (model units)
  std::vector<float> seg_from_, seg_to_;   // kForecast: d_k and g_k (model units)
  std::vector<float> rig_;                 // bones of every answer (client units); may be empty
  std::vector<float> scratch_, out_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_SESSION_H_
