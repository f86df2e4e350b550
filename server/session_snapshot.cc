// ReactionSession::Snapshot and ::Restore: a session's state to and from
// mixmatch.internal.SessionSnapshot (proto/mixmatch/internal/session_snapshot.proto).
//
// Restore trusts nothing in the snapshot: it comes back from a client. Every shape must be the
// model's, every counter must satisfy the relations a running session keeps (those the
// stepper and the resampler index with), every value must be finite; otherwise
// InvalidArgument names "config.resume" and what is wrong. A snapshot that passes can make a
// session answer oddly (a client may edit its own state) but not crash or read out of bounds.
#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "server/session.h"

namespace mixmatch::server {
namespace {

namespace ipb = ::mixmatch::internal;

constexpr uint32_t kFormat = 1;

void PutMat(const nn::Mat& m, ipb::SnapshotMat* out) {  // nn::Mat is row-major
  out->set_rows(static_cast<int32_t>(m.rows()));
  out->set_cols(static_cast<int32_t>(m.cols()));
  out->mutable_data()->Add(m.data(), m.data() + m.size());
}

template <typename Field>
void PutVec(const std::vector<float>& v, Field* out) {
  out->Add(v.begin(), v.end());
}

// A repeated field of two values, or none (older tokens, which mean 0): false for another count.
template <typename Field>
bool ReadPair(const Field& field, float out[2]) {
  if (field.empty()) return true;
  if (field.size() != 2) return false;
  out[0] = field.Get(0);
  out[1] = field.Get(1);
  return true;
}

absl::Status Bad(absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("config.resume: ", what, " (the token does not fit this model)"));
}

bool AllFinite(const float* p, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(p[i])) return false;
  }
  return true;
}

// `m` shaped like `like` from `in`; InvalidArgument naming `what` on a wrong shape or value.
absl::Status GetMat(const ipb::SnapshotMat& in, const nn::Mat& like, absl::string_view what,
                    nn::Mat* m) {
  if (in.rows() != like.rows() || in.cols() != like.cols() ||
      in.data_size() != static_cast<int64_t>(like.size())) {
    return Bad(absl::StrCat(what, " is ", in.rows(), "x", in.cols(), " with ", in.data_size(),
                            " values, the model's is ", like.rows(), "x", like.cols()));
  }
  if (!AllFinite(in.data().data(), in.data_size())) return Bad(absl::StrCat(what, " not finite"));
  m->resize(like.rows(), like.cols());
  std::copy(in.data().begin(), in.data().end(), m->data());
  return absl::OkStatus();
}

// A vector of 0 or `n` finite values.
template <typename Field>
absl::Status GetVec(const Field& in, int n, absl::string_view what, std::vector<float>* v) {
  if (in.size() != 0 && in.size() != n) {
    return Bad(absl::StrCat(what, " has ", in.size(), " values, want 0 or ", n));
  }
  if (!AllFinite(in.data(), in.size())) return Bad(absl::StrCat(what, " not finite"));
  v->assign(in.begin(), in.end());
  return absl::OkStatus();
}

}  // namespace

void ReactionSession::Snapshot(internal::SessionSnapshot* out) const {
  out->Clear();
  out->set_format(kFormat);
  out->set_model_name(model_->name);
  out->set_model_version(model_->version);
  out->set_checkpoint_sha256(model_->checkpoint_sha256);

  out->set_client_fps(options_.client_fps);
  out->set_label_blend_frames(options_.label_blend_frames);
  out->set_resample(static_cast<int32_t>(options_.resample));
  out->set_forecast_gain(options_.forecast_gain);
  PutVec(options_.rig, out->mutable_rig());
  out->set_metres_per_unit(options_.convention.metres_per_unit);
  out->set_z_up(options_.convention.z_up);
  out->set_max_abs_coordinate(options_.max_abs_coordinate);
  out->set_tick_phase(options_.tick_phase);
  PutVec(options_.follower_start, out->mutable_follower_start());

  const StreamNormalizer::State ns = normalizer_->state();
  out->set_norm_frames(ns.frames);
  out->set_norm_cos_yaw(ns.cos_yaw);
  out->set_norm_sin_yaw(ns.sin_yaw);
  out->set_norm_mirrored(ns.mirrored);
  out->add_norm_right(ns.right[0]);
  out->add_norm_right(ns.right[1]);
  PutVec(ns.arms, out->mutable_norm_arms());
  out->add_norm_offset(ns.offset[0]);
  out->add_norm_offset(ns.offset[1]);
  out->add_norm_lagged(ns.lagged[0]);
  out->add_norm_lagged(ns.lagged[1]);

  for (const nn::LstmState& l : state_.lstm) {
    PutMat(l.h, out->add_lstm_h());
    PutMat(l.c, out->add_lstm_c());
  }
  PutMat(state_.decoder.s, out->mutable_decoder_s());
  PutMat(state_.decoder.c, out->mutable_decoder_c());
  PutMat(state_.decoder.ring_h, out->mutable_decoder_ring_h());
  PutMat(state_.decoder.ring_uh, out->mutable_decoder_ring_uh());
  out->set_decoder_pushed(state_.decoder.pushed);
  out->set_decoder_steps(state_.decoder.steps);
  PutMat(state_.label, out->mutable_generator_label());
  out->set_generator_pushed(state_.pushed);
  out->set_generator_produced(state_.produced);
  out->set_generator_skip(state_.skip);

  out->set_last_seq(last_seq_);
  out->set_last_timestamp(last_timestamp_);
  out->set_t0(t0_);
  out->set_last_t(last_t_);
  PutVec(last_model_frame_, out->mutable_last_model_frame());
  out->set_frames_in(frames_in_);
  out->set_ticks_made(ticks_made_);
  PutMat(label_from_, out->mutable_label_from());
  PutMat(label_to_, out->mutable_label_to());
  out->set_blend_step(blend_step_);

  for (const FrameTransform& tf : transforms_) {
    ipb::SnapshotTransform* t = out->add_transforms();
    t->set_origin_x(tf.origin[0]);
    t->set_origin_y(tf.origin[1]);
    t->set_origin_z(tf.origin[2]);
    t->set_cos_yaw(tf.cos_yaw);
    t->set_sin_yaw(tf.sin_yaw);
  }
  for (const Pending& p : pending_) {
    ipb::SnapshotPending* q = out->add_pending();
    q->set_seq(p.seq);
    q->set_timestamp(p.timestamp);
    q->set_t(p.t);
    q->set_ticks_made(p.ticks_made);
  }
  out->set_followers(followers_);
  PutVec(f_prev_, out->mutable_f_prev());
  PutVec(f_last_, out->mutable_f_last());
  PutVec(seg_from_, out->mutable_seg_from());
  PutVec(seg_to_, out->mutable_seg_to());
}

absl::StatusOr<std::unique_ptr<ReactionSession>> ReactionSession::Restore(
    std::shared_ptr<const LoadedModel> model, const internal::SessionSnapshot& snap,
    int64_t now_ns) {
  if (snap.format() != kFormat) {
    return absl::InvalidArgumentError(absl::StrCat("config.resume: token format ", snap.format(),
                                                   ", this server reads format ", kFormat));
  }
  if (model == nullptr || snap.model_name() != model->name ||
      snap.model_version() != model->version ||
      snap.checkpoint_sha256() != model->checkpoint_sha256) {
    return absl::FailedPreconditionError(absl::StrCat(
        "config.resume: the token is of model ", snap.model_name(), "/", snap.model_version(),
        " (checkpoint sha256 ", snap.checkpoint_sha256().substr(0, 12),
        "...), which this server does not hold; resume on a server with that version"));
  }
  SessionOptions o;
  o.client_fps = snap.client_fps();
  o.label_blend_frames = snap.label_blend_frames();
  if (snap.resample() < 0 || snap.resample() > static_cast<int32_t>(Resample::kExtrapolate)) {
    return Bad(absl::StrCat("resample mode ", snap.resample()));
  }
  o.resample = static_cast<Resample>(snap.resample());
  o.forecast_gain = snap.forecast_gain();
  o.rig.assign(snap.rig().begin(), snap.rig().end());
  if (!AllFinite(o.rig.data(), static_cast<int64_t>(o.rig.size()))) return Bad("rig not finite");
  o.convention.metres_per_unit = snap.metres_per_unit();
  o.convention.z_up = snap.z_up();
  if (!(o.convention.metres_per_unit > 0) || !std::isfinite(o.convention.metres_per_unit)) {
    return Bad("metres per unit");
  }
  o.max_abs_coordinate = snap.max_abs_coordinate();
  if (!(o.max_abs_coordinate > 0) || !std::isfinite(o.max_abs_coordinate)) {
    return Bad("coordinate limit");
  }
  o.tick_phase = snap.tick_phase();
  o.follower_start.assign(snap.follower_start().begin(), snap.follower_start().end());
  const int N = model->num_classes();
  nn::Mat label_to;
  if (auto s = GetMat(snap.label_to(), nn::Mat::Zero(1, N), "label_to", &label_to); !s.ok()) {
    return s;
  }
  // Create checks the settings (fps, gain, phase, rig, follower start) and builds the fixed parts.
  auto created = Create(model, label_to, o);
  if (!created.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("config.resume: ", created.status().message()));
  }
  std::unique_ptr<ReactionSession> s = *std::move(created);
  const int J = s->J_, D = 3 * J;
  const gan::GeneratorConfig& g = model->config.generator;

  StreamNormalizer::State ns;
  ns.frames = snap.norm_frames();
  ns.cos_yaw = snap.norm_cos_yaw();
  ns.sin_yaw = snap.norm_sin_yaw();
  ns.mirrored = snap.norm_mirrored();
  if (snap.norm_right_size() != 2 || !std::isfinite(snap.norm_right(0)) ||
      !std::isfinite(snap.norm_right(1))) {
    return Bad("normaliser heading sum");
  }
  ns.right[0] = snap.norm_right(0);
  ns.right[1] = snap.norm_right(1);
  ns.arms.assign(snap.norm_arms().begin(), snap.norm_arms().end());
  if (!ReadPair(snap.norm_offset(), ns.offset)) return Bad("normaliser start offset");
  if (!ReadPair(snap.norm_lagged(), ns.lagged)) return Bad("normaliser lagged origin");
  const int64_t arm_values = 2 * static_cast<int64_t>(model->spec.arm_joints.size());
  if (ns.frames < 0 || !std::isfinite(ns.cos_yaw) || !std::isfinite(ns.sin_yaw) ||
      static_cast<int64_t>(ns.arms.size()) % 2 != 0 ||
      static_cast<int64_t>(ns.arms.size()) > arm_values * std::max(1, ns.frames) ||
      !AllFinite(ns.arms.data(), static_cast<int64_t>(ns.arms.size())) ||
      !AllFinite(ns.offset, 2) || !AllFinite(ns.lagged, 2)) {
    return Bad("normaliser state");
  }
  s->normalizer_->set_state(ns);

  // The generator: the shapes of a fresh state, the counters a running stream keeps.
  const gan::GeneratorState like = model->stepper->InitialState(label_to);
  gan::GeneratorState& st = s->state_;
  if (snap.lstm_h_size() != static_cast<int>(like.lstm.size()) ||
      snap.lstm_c_size() != static_cast<int>(like.lstm.size())) {
    return Bad(
        absl::StrCat("encoder states: ", snap.lstm_h_size(), ", the model has ", like.lstm.size()));
  }
  for (size_t k = 0; k < like.lstm.size(); ++k) {
    if (auto e = GetMat(snap.lstm_h(static_cast<int>(k)), like.lstm[k].h, "lstm_h", &st.lstm[k].h);
        !e.ok()) {
      return e;
    }
    if (auto e = GetMat(snap.lstm_c(static_cast<int>(k)), like.lstm[k].c, "lstm_c", &st.lstm[k].c);
        !e.ok()) {
      return e;
    }
  }
  for (auto [in, ref, name, dst] :
       {std::make_tuple(&snap.decoder_s(), &like.decoder.s, "decoder_s", &st.decoder.s),
        std::make_tuple(&snap.decoder_c(), &like.decoder.c, "decoder_c", &st.decoder.c),
        std::make_tuple(&snap.decoder_ring_h(), &like.decoder.ring_h, "decoder_ring_h",
                        &st.decoder.ring_h),
        std::make_tuple(&snap.decoder_ring_uh(), &like.decoder.ring_uh, "decoder_ring_uh",
                        &st.decoder.ring_uh),
        std::make_tuple(&snap.generator_label(), &like.label, "generator_label", &st.label)}) {
    if (auto e = GetMat(*in, *ref, name, dst); !e.ok()) return e;
  }
  st.pushed = snap.generator_pushed();
  st.produced = snap.generator_produced();
  st.skip = snap.generator_skip();
  st.decoder.pushed = snap.decoder_pushed();
  st.decoder.steps = snap.decoder_steps();
  if (st.produced < 0 || st.pushed < st.produced || st.pushed - st.produced > g.lookahead ||
      st.decoder.pushed != st.pushed || st.decoder.steps != st.produced || st.skip < 0 ||
      st.skip > g.preroll) {
    return Bad(absl::StrCat("generator counters pushed=", st.pushed, " produced=", st.produced,
                            " skip=", st.skip));
  }

  // The input side.
  s->last_seq_ = snap.last_seq();
  s->last_timestamp_ = snap.last_timestamp();
  s->t0_ = snap.t0();
  s->last_t_ = snap.last_t();
  s->frames_in_ = snap.frames_in();
  s->ticks_made_ = snap.ticks_made();
  if (!std::isfinite(s->t0_) || !std::isfinite(s->last_t_) || !std::isfinite(s->last_timestamp_) ||
      s->frames_in_ < 0 || s->ticks_made_ < 0 || (s->frames_in_ == 0 && s->ticks_made_ != 0)) {
    return Bad("input clock or counters");
  }
  if (auto e = GetVec(snap.last_model_frame(), D, "last_model_frame", &s->last_model_frame_);
      !e.ok()) {
    return e;
  }
  if (s->frames_in_ > 0 && s->last_model_frame_.empty()) return Bad("last_model_frame missing");
  // When resampling, every tick up to the last frame's time has been made and the next one is
  // due within a period after it; AddFrame's tick loop relies on that (a far earlier next tick
  // would make it step through an unbounded backlog).
  if (!s->direct_ && s->frames_in_ > 0) {
    const double next_tick = s->t0_ + static_cast<double>(s->ticks_made_) * s->period_;
    if (!(next_tick > s->last_t_ - 1e-6 && next_tick <= s->last_t_ + s->period_ + 1e-6)) {
      return Bad("resampling clock (the next tick is not within a period of the last frame)");
    }
  }
  if (auto e = GetMat(snap.label_from(), label_to, "label_from", &s->label_from_); !e.ok()) {
    return e;
  }
  s->blend_step_ = snap.blend_step();  // blend_len_ comes from the settings (Create)
  if (s->blend_step_ < 0 || s->blend_step_ > s->blend_len_) {
    return Bad("label blend counters");
  }

  // The output side.
  s->followers_ = snap.followers();
  if (s->followers_ < 0 || s->followers_ > s->ticks_made_ ||
      snap.transforms_size() != s->ticks_made_ - s->followers_) {
    return Bad(absl::StrCat("follower counters: ", s->followers_, " of ", s->ticks_made_,
                            " ticks, ", snap.transforms_size(), " transforms"));
  }
  for (const ipb::SnapshotTransform& t : snap.transforms()) {
    FrameTransform tf;
    tf.origin[0] = t.origin_x();
    tf.origin[1] = t.origin_y();
    tf.origin[2] = t.origin_z();
    tf.cos_yaw = t.cos_yaw();
    tf.sin_yaw = t.sin_yaw();
    if (!AllFinite(tf.origin, 3) || !std::isfinite(tf.cos_yaw) || !std::isfinite(tf.sin_yaw)) {
      return Bad("transform not finite");
    }
    s->transforms_.push_back(tf);
  }
  if (snap.pending_size() > s->frames_in_) return Bad("more waiting frames than frames");
  for (const ipb::SnapshotPending& p : snap.pending()) {
    if (!std::isfinite(p.t()) || p.ticks_made() < 0 || p.ticks_made() > s->ticks_made_ ||
        p.seq() > s->last_seq_) {
      return Bad("waiting frame");
    }
    s->pending_.push_back({p.seq(), p.timestamp(), p.t(), p.ticks_made(), now_ns});
  }
  for (auto [in, name, dst] : {std::make_tuple(&snap.f_prev(), "f_prev", &s->f_prev_),
                               std::make_tuple(&snap.f_last(), "f_last", &s->f_last_),
                               std::make_tuple(&snap.seg_from(), "seg_from", &s->seg_from_),
                               std::make_tuple(&snap.seg_to(), "seg_to", &s->seg_to_)}) {
    if (auto e = GetVec(*in, D, name, dst); !e.ok()) return e;
  }
  // What the resampler reads once there is a follower.
  if (s->followers_ > 0 && (s->f_last_.empty() || (s->followers_ > 1 && s->f_prev_.empty()) ||
                            (!s->direct_ && o.resample == Resample::kForecast &&
                             (s->seg_from_.empty() || s->seg_to_.empty())))) {
    return Bad("follower history missing");
  }
  return s;
}

}  // namespace mixmatch::server
