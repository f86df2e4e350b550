// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read (as model/nn).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/generator_stepper.h"

#include <utility>

#include "model/nn/bone_fk.h"

namespace mixmatch::gan {

absl::StatusOr<GeneratorStepper> GeneratorStepper::Create(const GeneratorConfig& config,
                                                          const GeneratorParams<float>& params) {
  if (auto s = config.Validate(); !s.ok()) return s;
  if (!config.causal || config.window <= 0 || config.init_decoder_from_encoder) {
    return absl::InvalidArgumentError(
        "GeneratorStepper: needs causal encoders, a local window (window > 0) and "
        "init_decoder_from_encoder = false");
  }
  if (static_cast<int>(params.streams.size()) != config.num_streams()) {
    return absl::InvalidArgumentError("GeneratorStepper: parameters do not match the config");
  }
  GeneratorStepper st;
  st.config_ = config;
  for (const auto& sp : params.streams) {
    st.dense_.push_back(sp.dense);
    st.lstm_.emplace_back(sp.uni);
  }
  auto dec = nn::DecoderStepper::Create(params.decoder, config.attention());
  if (!dec.ok()) return dec.status();
  st.decoder_.push_back(*std::move(dec));
  st.out_ = params.out;
  if (config.exact_bones()) {
    if (auto s = nn::BoneFkOrder(config.bone_parents, &st.fk_order_); !s.ok()) return s;
  }
  return st;
}

void GeneratorStepper::ApplyBones(Mat* frames) const {
  if (fk_order_.empty()) return;
  for (Eigen::Index r = 0; r < frames->rows(); ++r) {
    nn::BoneFkPose(config_.bone_parents, fk_order_, config_.rest_bones, frames->row(r).data());
  }
}

GeneratorState GeneratorStepper::InitialState(const Mat& label) const {
  GeneratorState s;
  s.skip = config_.preroll;
  for (const auto& l : lstm_) s.lstm.push_back(l.InitialState());
  s.decoder = decoder_[0].InitialState();
  s.label = label;
  return s;
}

absl::Status GeneratorStepper::StepDecoder(GeneratorState* state, GeneratorScratch* scratch,
                                           Mat* follower) const {
  nn::DecoderState* ds[1] = {&state->decoder};
  if (auto s = decoder_[0].StepBatch(absl::MakeConstSpan(ds, 1), &scratch->decoder, &scratch->dec);
      !s.ok()) {
    return s;
  }
  ++state->produced;
  if (auto s = nn::DenseForward(out_, scratch->dec, follower); !s.ok()) return s;
  ApplyBones(follower);
  return absl::OkStatus();
}

absl::Status GeneratorStepper::PushBatch(const Mat& leader_frames,
                                         absl::Span<GeneratorState* const> states,
                                         GeneratorScratch* scratch, Mat* followers,
                                         std::vector<uint8_t>* ready) const {
  return PushBatchImpl(leader_frames, states, scratch, followers, ready, /*preroll=*/true);
}

absl::Status GeneratorStepper::PushBatchImpl(const Mat& leader_frames,
                                             absl::Span<GeneratorState* const> states,
                                             GeneratorScratch* scratch, Mat* followers,
                                             std::vector<uint8_t>* ready, bool preroll) const {
  const GeneratorConfig& c = config_;
  const int N = static_cast<int>(states.size());
  if (auto s = nn::CheckShape("GeneratorStepper::PushBatch frames", leader_frames.rows(),
                              leader_frames.cols(), N, 3 * c.num_joints);
      !s.ok()) {
    return s;
  }
  const bool with_label = c.label != LabelPlacement::kNone;
  for (const GeneratorState* st : states) {
    if (with_label && (st->label.rows() != 1 || st->label.cols() != c.num_classes)) {
      return absl::InvalidArgumentError("GeneratorStepper: a state's label is not (1, N)");
    }
    if (st->pushed - st->produced > c.lookahead) {
      return absl::FailedPreconditionError("GeneratorStepper: stream is ahead of its decoder");
    }
  }
  // Pre-roll: a stream's first frame is pushed preroll extra times first (outputs dropped).
  if (preroll && c.preroll > 0) {
    std::vector<GeneratorState*> fresh;
    Mat first;
    for (int n = 0; n < N; ++n) {
      if (states[n]->pushed == 0) fresh.push_back(states[n]);
    }
    if (!fresh.empty()) {
      first.resize(static_cast<int64_t>(fresh.size()), leader_frames.cols());
      for (int n = 0, i = 0; n < N; ++n) {
        if (states[n]->pushed == 0) first.row(i++) = leader_frames.row(n);
      }
      Mat drop;
      std::vector<uint8_t> drop_ready;
      for (int k = 0; k < c.preroll; ++k) {
        if (auto s = PushBatchImpl(first, fresh, scratch, &drop, &drop_ready, false); !s.ok()) {
          return s;
        }
      }
    }
  }
  const int H = c.stream_hidden;
  scratch->enc.resize(N, c.encoder_dim());
  scratch->lstm_ptrs.resize(N);
  for (int k = 0; k < c.num_streams(); ++k) {
    scratch->x.resize(N, c.stream_input_dim(k));
    for (int n = 0; n < N; ++n) {
      StreamFrame<float>(c, k, leader_frames.row(n).data(),
                         with_label ? states[n]->label.data() : nullptr, scratch->x.row(n).data());
      scratch->lstm_ptrs[n] = &states[n]->lstm[k];
    }
    const Mat* in = &scratch->x;
    if (c.stream_dense) {
      if (auto s = nn::DenseForward(dense_[k], scratch->x, &scratch->u); !s.ok()) return s;
      in = &scratch->u;
    }
    if (auto s = lstm_[k].StepBatch(*in, scratch->lstm_ptrs, &scratch->lstm, &scratch->e);
        !s.ok()) {
      return s;
    }
    scratch->enc.middleCols(k * H, H) = scratch->e;
  }
  scratch->dec_ptrs.resize(N);
  for (int n = 0; n < N; ++n) scratch->dec_ptrs[n] = &states[n]->decoder;
  if (auto s = decoder_[0].PushBatch(scratch->enc, scratch->dec_ptrs, &scratch->decoder); !s.ok()) {
    return s;
  }
  // Decode the streams whose lookahead is filled, as one batch.
  scratch->rows.clear();
  scratch->dec_ptrs.clear();
  ready->assign(N, 0);
  for (int n = 0; n < N; ++n) {
    ++states[n]->pushed;
    if (states[n]->pushed - states[n]->produced > c.lookahead) {
      scratch->rows.push_back(n);
      scratch->dec_ptrs.push_back(&states[n]->decoder);
      (*ready)[n] = 1;
    }
  }
  followers->setZero(N, 3 * c.num_joints);
  if (scratch->rows.empty()) return absl::OkStatus();
  if (auto s = decoder_[0].StepBatch(scratch->dec_ptrs, &scratch->decoder, &scratch->dec);
      !s.ok()) {
    return s;
  }
  if (auto s = nn::DenseForward(out_, scratch->dec, &scratch->out); !s.ok()) return s;
  ApplyBones(&scratch->out);
  for (size_t i = 0; i < scratch->rows.size(); ++i) {
    const int n = scratch->rows[i];
    ++states[n]->produced;
    if (states[n]->skip > 0) {  // a pre-roll frame's output
      --states[n]->skip;
      (*ready)[n] = 0;
      continue;
    }
    followers->row(n) = scratch->out.row(i);
  }
  return absl::OkStatus();
}

absl::StatusOr<bool> GeneratorStepper::Push(absl::Span<const float> leader_frame,
                                            GeneratorState* state, GeneratorScratch* scratch,
                                            Mat* follower) const {
  if (static_cast<int>(leader_frame.size()) != 3 * config_.num_joints) {
    return absl::InvalidArgumentError(absl::StrCat("GeneratorStepper::Push: frame has ",
                                                   leader_frame.size(), " values, want ",
                                                   3 * config_.num_joints));
  }
  const Mat frame = Eigen::Map<const Mat>(leader_frame.data(), 1, leader_frame.size());
  GeneratorState* states[1] = {state};
  std::vector<uint8_t> ready;
  if (auto s = PushBatch(frame, absl::MakeConstSpan(states, 1), scratch, follower, &ready);
      !s.ok()) {
    return s;
  }
  return ready[0] != 0;
}

absl::StatusOr<bool> GeneratorStepper::Flush(GeneratorState* state, GeneratorScratch* scratch,
                                             Mat* follower) const {
  while (state->produced < state->pushed) {
    if (auto s = StepDecoder(state, scratch, follower); !s.ok()) return s;
    if (state->skip == 0) return true;
    --state->skip;  // a pre-roll frame's output
  }
  return false;
}

}  // namespace mixmatch::gan
