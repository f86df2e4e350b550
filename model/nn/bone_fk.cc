#include "model/nn/bone_fk.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace mixmatch::nn {

absl::Status BoneFkOrder(absl::Span<const int> parents, std::vector<int>* order) {
  const int J = static_cast<int>(parents.size());
  order->clear();
  std::vector<int> state(J, 0);  // 0 unvisited, 1 on the path, 2 placed
  for (int start = 0; start < J; ++start) {
    std::vector<int> path;
    int j = start;
    while (j >= 0 && state[j] == 0) {
      if (parents[j] < -1 || parents[j] >= J) {
        return absl::InvalidArgumentError(
            absl::StrCat("bone parents: joint ", j, " has parent ", parents[j], " (J = ", J, ")"));
      }
      state[j] = 1;
      path.push_back(j);
      j = parents[j];
    }
    if (j >= 0 && state[j] == 1) {
      return absl::InvalidArgumentError(absl::StrCat("bone parents: a cycle through joint ", j));
    }
    for (auto it = path.rbegin(); it != path.rend(); ++it) {
      state[*it] = 2;
      order->push_back(*it);
    }
  }
  return absl::OkStatus();
}

template <typename S>
absl::Status BoneFkForward(absl::Span<const int> parents, absl::Span<const int> order,
                           const MatT<S>& x, const MatT<S>& lengths, MatT<S>* y,
                           BoneFkCache<S>* cache) {
  const int J = static_cast<int>(parents.size());
  if (x.cols() != 3 * J || lengths.cols() != J || lengths.rows() != x.rows() ||
      static_cast<int>(order.size()) != J) {
    return absl::InvalidArgumentError(
        absl::StrCat("bone fk: x (", x.rows(), ", ", x.cols(), "), lengths (", lengths.rows(), ", ",
                     lengths.cols(), "), ", order.size(), " ordered joints for J = ", J));
  }
  const Eigen::Index N = x.rows();
  y->resize(N, 3 * J);
  cache->unit.setZero(N, 3 * J);
  cache->norm.setOnes(N, J);
  cache->len = lengths;
  const S min_len = static_cast<S>(kBoneFkMinLength);
  for (Eigen::Index r = 0; r < N; ++r) {
    for (int j : order) {
      const int p = parents[j];
      if (p < 0) {
        for (int a = 0; a < 3; ++a) (*y)(r, 3 * j + a) = x(r, 3 * j + a);
        continue;
      }
      S v[3];
      for (int a = 0; a < 3; ++a) v[a] = x(r, 3 * j + a) - x(r, 3 * p + a);
      const S n = std::max(min_len, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
      cache->norm(r, j) = n;
      for (int a = 0; a < 3; ++a) {
        cache->unit(r, 3 * j + a) = v[a] / n;
        (*y)(r, 3 * j + a) = (*y)(r, 3 * p + a) + lengths(r, j) * v[a] / n;
      }
    }
  }
  return absl::OkStatus();
}

template <typename S>
void BoneFkBackward(absl::Span<const int> parents, absl::Span<const int> order,
                    const BoneFkCache<S>& cache, const MatT<S>& dy, MatT<S>* dx) {
  const int J = static_cast<int>(parents.size());
  const Eigen::Index N = dy.rows();
  const S min_len = static_cast<S>(kBoneFkMinLength);
  // g = dL/dy accumulated from the leaves: y_parent receives its children's gradients.
  MatT<S> g = dy;
  dx->setZero(N, 3 * J);
  for (Eigen::Index r = 0; r < N; ++r) {
    for (auto it = order.rbegin(); it != order.rend(); ++it) {
      const int j = *it;
      const int p = parents[j];
      if (p < 0) {
        for (int a = 0; a < 3; ++a) (*dx)(r, 3 * j + a) += g(r, 3 * j + a);
        continue;
      }
      for (int a = 0; a < 3; ++a) g(r, 3 * p + a) += g(r, 3 * j + a);
      // y_j = y_p + len * v / n(v): d/dv = len / n (I - u u^T) when n > min, len / min I below.
      const S n = cache.norm(r, j), len = cache.len(r, j);
      S dv[3];
      const S* u = &cache.unit(r, 3 * j);
      const S* gj = &g(r, 3 * j);
      if (n > min_len) {
        const S ug = u[0] * gj[0] + u[1] * gj[1] + u[2] * gj[2];
        for (int a = 0; a < 3; ++a) dv[a] = len / n * (gj[a] - u[a] * ug);
      } else {
        for (int a = 0; a < 3; ++a) dv[a] = len / n * gj[a];
      }
      for (int a = 0; a < 3; ++a) {
        (*dx)(r, 3 * j + a) += dv[a];
        (*dx)(r, 3 * p + a) -= dv[a];
      }
    }
  }
}

void BoneFkPose(absl::Span<const int> parents, absl::Span<const int> order,
                absl::Span<const float> lengths, float* pose) {
  // In place is safe in parent-first order if each raw bone vector is read before its parent
  // moves: keep a copy of the raw pose.
  const int J = static_cast<int>(parents.size());
  float raw[3 * 64];
  std::vector<float> big;
  float* x = raw;
  if (J > 64) {
    big.assign(pose, pose + 3 * J);
    x = big.data();
  } else {
    for (int i = 0; i < 3 * J; ++i) raw[i] = pose[i];
  }
  for (int j : order) {
    const int p = parents[j];
    if (p < 0) continue;
    double v[3], n2 = 0;
    for (int a = 0; a < 3; ++a) {
      v[a] = static_cast<double>(x[3 * j + a]) - x[3 * p + a];
      n2 += v[a] * v[a];
    }
    const double n = std::max(kBoneFkMinLength, std::sqrt(n2));
    for (int a = 0; a < 3; ++a) {
      pose[3 * j + a] = static_cast<float>(pose[3 * p + a] + lengths[j] * v[a] / n);
    }
  }
}

#define MIXMATCH_INSTANTIATE(S)                                                        \
  template absl::Status BoneFkForward<S>(absl::Span<const int>, absl::Span<const int>, \
                                         const MatT<S>&, const MatT<S>&, MatT<S>*,     \
                                         BoneFkCache<S>*);                             \
  template void BoneFkBackward<S>(absl::Span<const int>, absl::Span<const int>,        \
                                  const BoneFkCache<S>&, const MatT<S>&, MatT<S>*);
MIXMATCH_INSTANTIATE(float)
MIXMATCH_INSTANTIATE(double)
#undef MIXMATCH_INSTANTIATE

}  // namespace mixmatch::nn
