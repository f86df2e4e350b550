// The generator of the conditional hierarchical GAN (docs/reference.md "Generator"): the leader's
// motion and a multi-hot label in, the follower's motion out.
//
// Dimensions: T = frames, B = batch, J = joints (3J pose channels), N = label classes,
// K = encoder streams, C_k = input channels of stream k, H = hidden units per direction,
// E = encoder channels (sum over streams of 2H, or H when causal), D = decoder units.
//
// Architecture, per frame and stream k (layout (T*B, C) time-major, as model/nn):
//   x_k (T*B, C_k)    the stream's input: the leader's joints of one body part, the label
//                     repeated per frame, or the whole body with the label (see LabelPlacement)
//   u_k (T*B, C_k+X)  Dense(C_k + X, linear), X = stream_dense_extra (50); skipped by the
//                     "no per-stream Dense" ablation (u_k = x_k)
//   e_k (T*B, 2H)     BiLSTM(H per direction), or LSTM(H) when causal
//   enc (T*B, E)      concatenation [e_0 | e_1 | ...]
//   dec (T*B, D)      attention decoder (global attention, or local window W with lookahead L)
//                     with initial state = the encoder's final states (offline) or zeros
//   raw (T*B, 3J)     Dense(3J) per frame
//   out (T*B, 3J)     with exact bones (bone_parents set): BoneFk(raw, bone lengths), the root
//                     joint of raw and each bone's direction, every bone at its given length
//                     (model/nn/bone_fk.h); else raw. Times the frame mask.
// The decoder's initial state (offline) is [fw_h_0 | bw_h_0 | fw_h_1 | ...] (B, E), the same
// for the cell state: the concatenated final states of the encoder, so D must equal E.
//
// Variants: offline (the paper's, bidirectional encoders, global attention) and online (causal
// encoders, local attention over the last W encoder steps plus L frames of lookahead, zero
// initial decoder state) which can stream through GeneratorStepper (generator_stepper.h).
//
// This header: the parameters and the whole-sequence forward and backward passes (training and
// offline inference). The config is in generator_config.h, streaming in generator_stepper.h.
#ifndef MIXMATCH_MODEL_GAN_GENERATOR_H_
#define MIXMATCH_MODEL_GAN_GENERATOR_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/gan/generator_config.h"
#include "model/nn/attention_decoder.h"
#include "model/nn/bone_fk.h"
#include "model/nn/dense.h"
#include "model/nn/lstm.h"
#include "model/nn/tensor.h"

namespace mixmatch::gan {

using nn::Mat;
using nn::MatT;

// One encoder stream. Unused members are empty (0 x 0).
template <typename S>
struct StreamParams {
  nn::DenseParams<S> dense;  // (C_k, C_k + X), empty when !stream_dense
  nn::BiLstmParams<S> bi;    // offline
  nn::LstmParams<S> uni;     // causal
};

template <typename S>
struct GeneratorParams {
  std::vector<StreamParams<S>> streams;  // (K)
  nn::AttentionDecoderParams<S> decoder;
  nn::DenseParams<S> out;  // (D, 3J)

  // REQUIRES: config.Validate().ok().
  static GeneratorParams Zeros(const GeneratorConfig& config);
  static GeneratorParams Init(const GeneratorConfig& config, nn::Rng* rng);
  // Every used tensor as "g/<stream name>/dense/w", "g/<stream>/bilstm/fw/wx", "g/decoder/wa",
  // "g/out/w", ... (empty members are skipped).
  std::vector<nn::NamedTensor<S>> Tensors(const GeneratorConfig& config);
};

template <typename S>
struct GeneratorCache {
  int T = 0, B = 0;  // T includes the pre-roll frames
  int preroll = 0;
  std::vector<int> lengths;            // (B) pre-roll included
  MatT<S> row_mask;                    // (T*B, 1)
  std::vector<MatT<S>> x;              // (K) stream inputs (T*B, C_k)
  std::vector<MatT<S>> u;              // (K) Dense outputs (T*B, C_k + X); empty without Dense
  std::vector<nn::BiLstmCache<S>> bi;  // (K) offline
  std::vector<nn::LstmCache<S>> uni;   // (K) causal
  MatT<S> enc;                         // (T*B, E)
  MatT<S> s0, c0;                      // (B, D) decoder initial state (empty when zero)
  nn::AttentionDecoderCache<S> dec;
  MatT<S> dec_y;  // (T*B, D)
  MatT<S> raw;    // (T*B, 3J) Dense output before BoneFk (exact bones only)
  nn::BoneFkCache<S> fk;
};

// leader (T*B, 3J), labels (B, N) (ignored with LabelPlacement::kNone; may then be empty),
// lengths (B) -> out (T*B, 3J), zero on padded frames. With exact bones, `bones` (B, J) gives
// each sequence's bone lengths (training: the true follower's); nullptr uses rest_bones.
// InvalidArgument on shape mismatch.
template <typename S>
absl::Status GeneratorForward(const GeneratorConfig& config, const GeneratorParams<S>& p,
                              const MatT<S>& leader, const MatT<S>& labels,
                              absl::Span<const int> lengths, MatT<S>* out, GeneratorCache<S>* cache,
                              const MatT<S>* bones = nullptr);

// d_out (T*B, 3J) -> grads += parameter gradients.
// REQUIRES: cache from the matching GeneratorForward; grads = GeneratorParams::Zeros layout.
template <typename S>
void GeneratorBackward(const GeneratorConfig& config, const GeneratorParams<S>& p,
                       const GeneratorCache<S>& cache, const MatT<S>& d_out,
                       GeneratorParams<S>* grads);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_GENERATOR_H_
