#include "model/eval/tsne.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mixmatch::eval {
namespace {

// Squared Euclidean distances (M, M).
nn::MatD SquaredDistances(const nn::MatD& x) {
  const Eigen::VectorXd n = x.rowwise().squaredNorm();
  nn::MatD d = (-2.0 * x * x.transpose()).colwise() + n;
  d.rowwise() += n.transpose();
  return d.cwiseMax(0.0);
}

// Row i of P(j|i) with the bandwidth that gives the target entropy log(perplexity).
void ConditionalRow(const nn::MatD& d2, int i, double perplexity, nn::MatD* p) {
  const int m = static_cast<int>(d2.rows());
  const double target = std::log(perplexity);
  double beta = 1, lo = 0, hi = std::numeric_limits<double>::infinity();
  for (int iter = 0; iter < 100; ++iter) {
    double sum = 0, sum_dp = 0;
    for (int j = 0; j < m; ++j) {
      const double v = j == i ? 0 : std::exp(-beta * d2(i, j));
      (*p)(i, j) = v;
      sum += v;
      sum_dp += v * d2(i, j);
    }
    if (sum <= 0) {  // every neighbour is far away: widen
      hi = beta;
      beta = (lo + hi) / 2;
      continue;
    }
    const double entropy = std::log(sum) + beta * sum_dp / sum;
    for (int j = 0; j < m; ++j) (*p)(i, j) /= sum;
    if (std::abs(entropy - target) < 1e-5) return;
    if (entropy > target) {
      lo = beta;
      beta = std::isinf(hi) ? beta * 2 : (lo + hi) / 2;
    } else {
      hi = beta;
      beta = (lo + hi) / 2;
    }
  }
}

}  // namespace

absl::StatusOr<nn::MatD> Tsne(const nn::MatD& points, const TsneOptions& o) {
  const int m = static_cast<int>(points.rows());
  if (m < 4) return absl::InvalidArgumentError("t-SNE: needs at least 4 points");
  if (!points.allFinite()) return absl::InvalidArgumentError("t-SNE: non-finite input");
  // Scale-free affinities: distances of the centred input over its largest absolute value.
  nn::MatD x = points.rowwise() - points.colwise().mean();
  const double scale = x.cwiseAbs().maxCoeff();
  if (scale > 0) x /= scale;
  const nn::MatD d2 = SquaredDistances(x);
  const double perplexity = std::min(o.perplexity, (m - 1) / 3.0);
  nn::MatD p(m, m);
  for (int i = 0; i < m; ++i) ConditionalRow(d2, i, perplexity, &p);
  p = (p + p.transpose()) / (2.0 * m);
  p = p.cwiseMax(1e-12);

  nn::Rng rng(o.seed);
  nn::MatD y(m, 2);
  for (int i = 0; i < m; ++i) {
    for (int c = 0; c < 2; ++c) y(i, c) = 1e-2 * rng.Normal();
  }
  nn::MatD velocity = nn::MatD::Zero(m, 2), gains = nn::MatD::Ones(m, 2), grad(m, 2);
  for (int iter = 0; iter < o.iterations; ++iter) {
    const bool early = iter < 250;
    const double exaggeration = early ? 12 : 1, momentum = early ? 0.5 : 0.8;
    // q_ij proportional to 1 / (1 + |y_i - y_j|^2).
    nn::MatD num = (1.0 + SquaredDistances(y).array()).inverse().matrix();
    num.diagonal().setZero();
    const double z = std::max(num.sum(), 1e-12);
    // dC/dy_i = 4 sum_j (e p_ij - q_ij) num_ij (y_i - y_j).
    const nn::MatD w =
        ((exaggeration * p).array() - (num / z).array().max(1e-12)).matrix().cwiseProduct(num);
    grad = 4.0 * (w.rowwise().sum().asDiagonal() * y - w * y);
    for (int i = 0; i < m; ++i) {
      for (int c = 0; c < 2; ++c) {
        const bool same_sign = (grad(i, c) > 0) == (velocity(i, c) > 0);
        gains(i, c) = std::max(0.01, same_sign ? gains(i, c) * 0.8 : gains(i, c) + 0.2);
        velocity(i, c) = momentum * velocity(i, c) - o.learning_rate * gains(i, c) * grad(i, c);
        y(i, c) += velocity(i, c);
      }
    }
    y = y.rowwise() - y.colwise().mean();
  }
  return y;
}

double KnnClassPurity(const nn::MatD& points, const std::vector<int>& class_of, int k) {
  const int m = static_cast<int>(points.rows());
  if (m < 2 || k < 1) return std::numeric_limits<double>::quiet_NaN();
  k = std::min(k, m - 1);
  const nn::MatD d2 = SquaredDistances(points);
  double total = 0;
  std::vector<int> order(m);
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < m; ++j) order[j] = j;
    // Ties broken by index, so the result is deterministic.
    std::partial_sort(order.begin(), order.begin() + k + 1, order.end(), [&](int a, int b) {
      const double da = a == i ? -1 : d2(i, a), db = b == i ? -1 : d2(i, b);
      return da != db ? da < db : a < b;
    });
    int same = 0;
    for (int n = 1; n <= k; ++n) same += class_of[order[n]] == class_of[i];
    total += static_cast<double>(same) / k;
  }
  return total / m;
}

}  // namespace mixmatch::eval
