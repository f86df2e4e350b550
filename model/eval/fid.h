// Frechet distance between two Gaussians fitted to feature vectors (FID), and the statistics it
// needs.
//
// M = samples, F = feature dimensions. Features are (M, F) row-major double matrices, one row per
// sample (the recognition network's feature layer, recognizer.h).
//
//   d^2 = |mu1 - mu2|^2 + Tr(C1 + C2 - 2 (C1 C2)^{1/2})
//
// Tr (C1 C2)^{1/2} is computed without a general (non-symmetric) matrix square root:
// C1 C2 is similar to the symmetric PSD matrix S = C1^{1/2} C2 C1^{1/2} (C1^{1/2} from the
// eigen-decomposition of C1, eigenvalues clamped at 0), so its eigenvalues are those of S and
// Tr (C1 C2)^{1/2} = sum_i sqrt(max(lambda_i(S), 0)). Rounding can make tiny eigenvalues of a
// PSD matrix negative; clamping them is what keeps singular covariances (fewer samples than
// dimensions, dead features) finite. The result is clamped at 0 as well.
#ifndef MIXMATCH_MODEL_EVAL_FID_H_
#define MIXMATCH_MODEL_EVAL_FID_H_

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "model/nn/tensor.h"

namespace mixmatch::eval {

struct GaussianStats {
  Eigen::VectorXd mean;  // (F)
  Eigen::MatrixXd cov;   // (F, F) unbiased sample covariance (divides by M - 1; zero when M = 1)
  int samples = 0;       // M
};

// InvalidArgument without samples.
absl::StatusOr<GaussianStats> FitGaussian(const nn::MatD& features);

// Tr((a b)^{1/2}) for symmetric PSD a, b (see above). REQUIRES: same square shape.
double TraceSqrtProduct(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b);

// The Frechet distance d^2 (not its square root, as FID is reported). InvalidArgument when the
// dimensions differ.
absl::StatusOr<double> FrechetDistance(const GaussianStats& a, const GaussianStats& b);
// FitGaussian of both sets, then FrechetDistance.
absl::StatusOr<double> Fid(const nn::MatD& features_a, const nn::MatD& features_b);

}  // namespace mixmatch::eval

#endif  // MIXMATCH_MODEL_EVAL_FID_H_
