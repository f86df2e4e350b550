#include "model/eval/fid.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Eigenvalues"
#include "absl/strings/str_cat.h"

namespace mixmatch::eval {
namespace {

// Symmetric PSD square root via eigen-decomposition, eigenvalues clamped at 0.
Eigen::MatrixXd SqrtPsd(const Eigen::MatrixXd& a) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (a + a.transpose()));
  const Eigen::VectorXd s = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * s.asDiagonal() * es.eigenvectors().transpose();
}

}  // namespace

absl::StatusOr<GaussianStats> FitGaussian(const nn::MatD& features) {
  const int M = static_cast<int>(features.rows());
  if (M == 0) return absl::InvalidArgumentError("FitGaussian: no samples");
  GaussianStats g;
  g.samples = M;
  g.mean = features.colwise().mean().transpose();
  const Eigen::MatrixXd centred = features.rowwise() - g.mean.transpose();
  g.cov = M > 1 ? Eigen::MatrixXd(centred.transpose() * centred / (M - 1))
                : Eigen::MatrixXd::Zero(features.cols(), features.cols());
  return g;
}

double TraceSqrtProduct(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const Eigen::MatrixXd ra = SqrtPsd(a);
  const Eigen::MatrixXd s = ra * b * ra;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (s + s.transpose()),
                                                    Eigen::EigenvaluesOnly);
  return es.eigenvalues().cwiseMax(0.0).cwiseSqrt().sum();
}

absl::StatusOr<double> FrechetDistance(const GaussianStats& a, const GaussianStats& b) {
  if (a.mean.size() != b.mean.size() || a.cov.rows() != a.mean.size() ||
      b.cov.rows() != b.mean.size()) {
    return absl::InvalidArgumentError(absl::StrCat("FrechetDistance: dimensions ", a.mean.size(),
                                                   " and ", b.mean.size(), " differ"));
  }
  const double d2 = (a.mean - b.mean).squaredNorm() + a.cov.trace() + b.cov.trace() -
                    2.0 * TraceSqrtProduct(a.cov, b.cov);
  return std::max(d2, 0.0);
}

absl::StatusOr<double> Fid(const nn::MatD& features_a, const nn::MatD& features_b) {
  auto a = FitGaussian(features_a);
  if (!a.ok()) return a.status();
  auto b = FitGaussian(features_b);
  if (!b.ok()) return b.status();
  return FrechetDistance(*a, *b);
}

}  // namespace mixmatch::eval
