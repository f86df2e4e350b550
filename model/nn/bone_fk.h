// Bone forward kinematics: poses whose bone lengths are exact by construction.
//
// Dimensions: N = rows (T*B frames), J = joints (3J channels per row).
//
// A raw pose x (the network's output) is read as a root position and one direction per bone;
// the output pose y puts every joint at its bone's given length from its parent:
//   y_root = x_root
//   y_j    = y_parent(j) + len_j * (x_j - x_parent(j)) / |x_j - x_parent(j)|
// so |y_j - y_parent(j)| = len_j exactly (to float rounding) whatever x is. A bone whose raw
// vector is shorter than kBoneFkMinLength keeps that vector's direction undefined; it is then
// taken as the raw vector scaled by len_j / kBoneFkMinLength (continuous, no division by zero).
// The map commutes with rotations and translations: rigid motions of x move y the same way.
//
// Conventions as model/nn/dense.h: Backward OVERWRITES dx; there are no parameters.
#ifndef MIXMATCH_MODEL_NN_BONE_FK_H_
#define MIXMATCH_MODEL_NN_BONE_FK_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

inline constexpr double kBoneFkMinLength = 1e-6;

// The joints in an order where every parent precedes its children; InvalidArgument unless
// `parents` (J, -1 for roots) is acyclic with valid indices.
absl::Status BoneFkOrder(absl::Span<const int> parents, std::vector<int>* order);

template <typename S>
struct BoneFkCache {
  MatT<S> unit;  // (N, 3J) unit direction per bone (zero at roots)
  MatT<S> norm;  // (N, J) |x_j - x_parent| clamped below at kBoneFkMinLength (1 at roots)
  MatT<S> len;   // (N, J) the lengths used
};

// x (N, 3J), lengths (N, J) (entry j: the length of the bone parent(j) -> j; roots ignored)
// -> y (N, 3J). `order` from BoneFkOrder. InvalidArgument on shape mismatch. y may not alias x.
template <typename S>
absl::Status BoneFkForward(absl::Span<const int> parents, absl::Span<const int> order,
                           const MatT<S>& x, const MatT<S>& lengths, MatT<S>* y,
                           BoneFkCache<S>* cache);

// dy (N, 3J) -> *dx (N, 3J) = dy/dx^T dy. REQUIRES: cache from the matching forward.
template <typename S>
void BoneFkBackward(absl::Span<const int> parents, absl::Span<const int> order,
                    const BoneFkCache<S>& cache, const MatT<S>& dy, MatT<S>* dx);

// One pose in place (3J floats), the serving path: lengths (J).
void BoneFkPose(absl::Span<const int> parents, absl::Span<const int> order,
                absl::Span<const float> lengths, float* pose);

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_BONE_FK_H_
