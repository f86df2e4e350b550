#include "server/session.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"

namespace mixmatch::server {
namespace {

// Times closer than this (seconds) are the same instant: client clocks in float seconds.
constexpr double kTimeEps = 1e-7;
// The longest gap (seconds, client clock) between two resampled frames. A frame makes every tick
// of the gap before it returns, so without a bound one frame could ask for ~1e307 ticks (a
// timestamp jump, or a config.fps of 1e-300).
constexpr double kMaxFrameGap = 60;

void Lerp(const std::vector<float>& a, const std::vector<float>& b, double alpha,
          std::vector<float>* out) {
  out->resize(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    (*out)[i] = static_cast<float>(a[i] + (static_cast<double>(b[i]) - a[i]) * alpha);
  }
}

}  // namespace

double SpreadTickPhase(uint64_t k) {
  constexpr double kGolden = 0.6180339887498949;  // (sqrt(5) - 1) / 2
  const double x = static_cast<double>(k % (uint64_t{1} << 40)) * kGolden;
  return x - std::floor(x);
}

absl::StatusOr<std::unique_ptr<ReactionSession>> ReactionSession::Create(
    std::shared_ptr<const LoadedModel> model, const nn::Mat& label, const SessionOptions& options) {
  if (model == nullptr || !model->streamable()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "config.model: \"", model == nullptr ? "" : model->name,
        "\" is an offline model and cannot stream (use Generate, or an online model)"));
  }
  if (label.rows() != 1 || label.cols() != model->num_classes()) {
    return absl::InvalidArgumentError(
        absl::StrCat("config.label: needs ", model->num_classes(), " values"));
  }
  if (!(options.client_fps >= 0) || options.client_fps > 1000) {
    return absl::InvalidArgumentError("config.fps: must be 0 (timestamps) or in (0, 1000]");
  }
  if (!(options.forecast_gain >= 0 && options.forecast_gain <= 1)) {
    return absl::InvalidArgumentError("forecast gain: must be in [0, 1]");
  }
  if (!(options.tick_phase >= 0 && options.tick_phase < 1)) {
    return absl::InvalidArgumentError("tick phase: must be in [0, 1)");
  }
  std::unique_ptr<ReactionSession> s(new ReactionSession());
  s->model_ = std::move(model);
  s->options_ = options;
  s->J_ = s->model_->num_joints();
  s->map_ = std::make_unique<CoordinateMap>(options.convention, s->model_->units, s->J_);
  s->normalizer_ = std::make_unique<StreamNormalizer>(s->model_->spec);
  if (auto st = ValidateFollowerStart(
          options.follower_start, s->model_->needs_follower_start(),
          static_cast<float>(options.max_abs_coordinate / options.convention.metres_per_unit),
          absl::StrCat(s->model_->name, "/", s->model_->version), "config.follower_start");
      !st.ok()) {
    return st;
  }
  if (s->model_->needs_follower_start()) {
    CoordinateMap(options.convention, s->model_->units, 1)
        .ToModel(options.follower_start.data(), s->follower_start_);
    s->normalizer_->SetFollowerStart(s->follower_start_);
  }
  s->state_ = s->model_->stepper->InitialState(label);
  s->period_ = 1.0 / s->model_->native_fps;
  s->direct_ = options.client_fps > 0 && std::fabs(options.client_fps - s->model_->native_fps) <=
                                             1e-6 * s->model_->native_fps;
  const int J = s->J_;
  if (!options.rig.empty() && static_cast<int>(options.rig.size()) != J) {
    return absl::InvalidArgumentError(absl::StrCat("config.rig: needs ", J, " bone lengths"));
  }
  s->rig_ = options.rig;
  const gan::GeneratorConfig& g = s->model_->config.generator;
  if (s->rig_.empty() && g.exact_bones() && s->model_->units == Units::kMetres) {
    for (float v : g.rest_bones) {
      s->rig_.push_back(static_cast<float>(v / options.convention.metres_per_unit));
    }
  }
  s->label_from_ = label;
  s->label_to_ = label;
  s->blend_len_ = std::max(1, options.label_blend_frames);
  s->blend_step_ = s->blend_len_;
  return s;
}

absl::Status ReactionSession::AddFrame(uint64_t seq, double timestamp, absl::Span<const float> pose,
                                       const nn::Mat* new_label, int64_t arrival_ns,
                                       std::vector<Tick>* ticks, std::vector<Answer>* answers) {
  const float limit =
      static_cast<float>(options_.max_abs_coordinate / options_.convention.metres_per_unit);
  if (auto s = ValidatePose(pose, J_, limit, "frame.pose.positions"); !s.ok()) {
    return s;
  }
  if (frames_in_ > 0 && seq <= last_seq_) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame.seq: ", seq, " after ", last_seq_, " (must increase)"));
  }
  double t;
  if (options_.client_fps > 0) {
    t = static_cast<double>(frames_in_) / options_.client_fps;
  } else {
    if (!std::isfinite(timestamp)) {
      return absl::InvalidArgumentError("frame.timestamp: must be finite");
    }
    if (frames_in_ > 0 && timestamp <= last_timestamp_ + kTimeEps) {
      return absl::InvalidArgumentError(absl::StrCat("frame.timestamp: ", timestamp, " after ",
                                                     last_timestamp_,
                                                     " (must increase when config.fps is 0)"));
    }
    t = timestamp;
  }
  if (!direct_ && frames_in_ > 0 && !(t - last_t_ <= kMaxFrameGap)) {
    return absl::InvalidArgumentError(
        options_.client_fps > 0 ? absl::StrCat("config.fps: ", options_.client_fps,
                                               " puts frames more than ", kMaxFrameGap, " s apart")
                                : absl::StrCat("frame.timestamp: ", timestamp, " is more than ",
                                               kMaxFrameGap, " s after ", last_timestamp_));
  }
  if (new_label != nullptr && (new_label->rows() != 1 || new_label->cols() != label_to_.cols())) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame.label: needs ", label_to_.cols(), " values"));
  }
  std::vector<float> cur(3 * J_);
  map_->ToModel(pose.data(), cur.data());
  if (frames_in_ == 0 && model_->needs_follower_start()) {
    if (auto s = CheckFollowerStart(follower_start_, cur.data(), model_->spec.root_joint,
                                    "config.follower_start");
        !s.ok()) {
      return s;
    }
  }
  // Accepted: from here on nothing fails.
  if (new_label != nullptr) {
    const double a = static_cast<double>(blend_step_) / blend_len_;
    label_from_ = label_from_ + (label_to_ - label_from_) * static_cast<float>(a);
    label_to_ = *new_label;
    blend_step_ = 0;
  }
  if (direct_) {
    MakeTick(cur.data(), ticks);
  } else {
    if (frames_in_ == 0) t0_ = t + options_.tick_phase * period_;
    while (t0_ + ticks_made_ * period_ <= t + kTimeEps) {
      const double tau = t0_ + ticks_made_ * period_;
      if (frames_in_ == 0 || t - last_t_ <= kTimeEps) {
        MakeTick(cur.data(), ticks);
      } else {
        Lerp(last_model_frame_, cur, (tau - last_t_) / (t - last_t_), &scratch_);
        MakeTick(scratch_.data(), ticks);
      }
    }
  }
  pending_.push_back({seq, timestamp, t, ticks_made_, arrival_ns});
  last_seq_ = seq;
  last_timestamp_ = timestamp;
  last_t_ = t;
  last_model_frame_ = std::move(cur);
  ++frames_in_;
  if (!direct_) DrainPending(answers);
  return absl::OkStatus();
}

void ReactionSession::MakeTick(const float* model_frame, std::vector<Tick>* ticks) {
  Tick tick;
  tick.frame.resize(3 * J_);
  const FrameTransform tf = normalizer_->Next(model_frame);
  NormalizeFrame(tf, model_frame, tick.frame.data(), J_);
  transforms_.push_back(tf);
  if (blend_step_ < blend_len_) {
    ++blend_step_;
    const float a = static_cast<float>(blend_step_) / blend_len_;
    tick.label = label_from_ + (label_to_ - label_from_) * a;
  } else {
    tick.label = label_to_;
  }
  ticks->push_back(std::move(tick));
  ++ticks_made_;
}

void ReactionSession::Emit(const Pending& p, const float* model_pose, bool extrapolated,
                           std::vector<Answer>* answers) {
  Answer a;
  a.seq = p.seq;
  a.timestamp = p.timestamp;
  a.pose.resize(3 * J_);
  map_->ToClient(model_pose, a.pose.data());
  model_->ApplyRig(rig_, a.pose.data());
  a.extrapolated = extrapolated;
  a.arrival_ns = p.arrival_ns;
  answers->push_back(std::move(a));
}

void ReactionSession::OnFollower(const float* follower, std::vector<Answer>* answers) {
  if (transforms_.empty()) return;  // REQUIRES violated; ignore rather than crash
  const FrameTransform tf = transforms_.front();
  transforms_.pop_front();
  f_prev_.swap(f_last_);
  f_last_.resize(3 * J_);
  DenormalizeFrame(tf, follower, f_last_.data(), J_);
  ++followers_;
  if (!direct_ && options_.resample == Resample::kForecast) {
    if (followers_ == 1) {
      seg_from_ = f_last_;
      seg_to_ = f_last_;
    } else {
      seg_from_.swap(seg_to_);  // the previous segment ends (alpha = 1) at its target
      seg_to_.resize(3 * J_);
      const float b = static_cast<float>(options_.forecast_gain);
      for (int i = 0; i < 3 * J_; ++i) seg_to_[i] = f_last_[i] + b * (f_last_[i] - f_prev_[i]);
    }
  }
  if (direct_) {
    if (!pending_.empty()) {
      Emit(pending_.front(), f_last_.data(), false, answers);
      pending_.pop_front();
    }
    return;
  }
  DrainPending(answers);
}

void ReactionSession::DrainPending(std::vector<Answer>* answers) {
  if (followers_ == 0) return;
  const double tau = t0_ + (followers_ - 1) * period_;  // time of f_last_
  const int L = model_->config.generator.lookahead;
  while (!pending_.empty()) {
    const Pending& p = pending_.front();
    if (options_.resample == Resample::kForecast) {
      if (followers_ < std::max<int64_t>(1, p.ticks_made - L)) break;
      const double alpha = std::clamp((p.t - tau) / period_, 0.0, 1.0 + L);
      Lerp(seg_from_, seg_to_, alpha, &out_);
      Emit(p, out_.data(), p.t > tau + kTimeEps, answers);
    } else if (options_.resample == Resample::kInterpolate) {
      if (p.t > tau + kTimeEps) break;
      if (followers_ == 1 || p.t >= tau - kTimeEps) {
        Emit(p, f_last_.data(), false, answers);
      } else {
        Lerp(f_prev_, f_last_, (p.t - (tau - period_)) / period_, &out_);
        Emit(p, out_.data(), false, answers);
      }
    } else {
      if (followers_ < std::max<int64_t>(1, p.ticks_made - L)) break;
      if (followers_ == 1) {
        Emit(p, f_last_.data(), p.t > tau + kTimeEps, answers);
      } else {
        Lerp(f_prev_, f_last_, 1.0 + (p.t - tau) / period_, &out_);
        Emit(p, out_.data(), p.t > tau + kTimeEps, answers);
      }
    }
    pending_.pop_front();
  }
}

void ReactionSession::Finish(int64_t now_ns, std::vector<Answer>* answers) {
  while (!pending_.empty()) {
    if (f_last_.empty()) break;  // no follower at all (cannot happen after a flush)
    Pending p = pending_.front();
    p.arrival_ns = now_ns;
    Emit(p, f_last_.data(), false, answers);
    pending_.pop_front();
  }
  pending_.clear();
}

}  // namespace mixmatch::server
