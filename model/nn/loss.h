// Losses of the GAN (docs/reference.md, Losses) with their gradients.
//
// Dimensions: T = frames, B = batch, C = channels (3J for poses: joint j is columns 3j..3j+2),
// K = classes. Sequences are (T*B, C) time-major (tensor.h) with a (T, B) 0/1 mask whose valid
// frames are a prefix.
//
// Every loss returns its scalar value and, when grad is non-null, OVERWRITES *grad with
// d loss / d pred (the same shape as pred). Sums are accumulated in double.
#ifndef MIXMATCH_MODEL_NN_LOSS_H_
#define MIXMATCH_MODEL_NN_LOSS_H_

#include <utility>

#include "absl/types/span.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

// Categorical cross-entropy of softmax(logits) (B, K) against soft targets (B, K), Keras
// semantics: loss = (1/B) sum_b w_b * sum_k -t_bk log p_bk, with the sample weight w_b =
// class_weights[argmax_k t_bk] (Keras class_weight) or 1 when class_weights is empty (K
// otherwise). Gradient w.r.t. the logits: w_b (p_b sum_k t_bk - t_b) / B.
template <typename S>
S SoftmaxCrossEntropy(const MatT<S>& logits, const MatT<S>& targets,
                      absl::Span<const S> class_weights, NoDeduce<MatT<S>>* grad);

enum class Reduction {
  kSumPerSequence,  // sum over valid frames and channels, divided by B (docs/reference.md, Losses:
                    // L1)
  kMean,            // divided by (valid frames * C), 0 when nothing is valid
};

// sum over valid frames of |pred - target|, reduced as given. Gradient sign(pred - target)
// (0 at equality).
template <typename S>
S L1Loss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, Reduction reduction,
         NoDeduce<MatT<S>>* grad);
// L1 of each joint's error mapped by a 3x3 matrix per row (a loss frame other than the model's):
// sum over valid frames and joints j of |M_r (pred_j - target_j)|_1, M_r = maps row r read
// row-major (maps is (T*B, 9)), reduced as given (kMean divides by valid frames * C). Gradient
// M_r^T sign(M_r e_j). Identity maps give L1Loss.
template <typename S>
S MappedL1Loss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, const MatT<S>& maps,
               Reduction reduction, NoDeduce<MatT<S>>* grad);
// sum over valid frames of (pred - target)^2, reduced as given.
template <typename S>
S MseLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask, Reduction reduction,
          NoDeduce<MatT<S>>* grad);

// Bone-length loss: bones are (child, parent) joint-index pairs; per valid frame and bone,
// |L_true - L_pred| / L_true with L = Euclidean joint distance; summed over bones and valid
// frames, divided by the valid frames of the sequence, averaged over the batch (B). Bones of
// (near) zero true length (< 1e-8) are skipped; sequences without valid frames contribute 0.
template <typename S>
S BoneLengthLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask,
                 absl::Span<const std::pair<int, int>> bones, NoDeduce<MatT<S>>* grad);

enum class ContinuityMode {
  // The reference's computation: sum over joints of sqrt(|y(t) - y(t-1)|^2 + 1e-7) of the
  // prediction (a velocity-magnitude penalty). target is unused.
  kVelocityMagnitude,
  // The paper's text: the same with the difference of predicted and true velocities,
  // (y(t) - y(t-1)) - (y*(t) - y*(t-1)).
  kVelocityDifference,
};
// Summed over frame pairs (t-1, t) that are both valid, averaged over the batch (B).
template <typename S>
S ContinuityLoss(const MatT<S>& pred, const MatT<S>& target, const MatT<S>& mask,
                 ContinuityMode mode, NoDeduce<MatT<S>>* grad);

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_LOSS_H_
