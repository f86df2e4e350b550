// Finite-difference helpers for the nn tests (double precision).
#ifndef MIXMATCH_TESTS_NN_GRAD_CHECK_H_
#define MIXMATCH_TESTS_NN_GRAD_CHECK_H_

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "gtest/gtest.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn::testing {

// Central differences with step 1e-6 on a double objective: truncation error O(h^2 f''') is
// ~1e-12 and rounding error ~1e-16 |f| / h ~ 1e-10 for |f| ~ 1, so 1e-6 relative (to
// max(1, |grad|)) leaves four orders of margin while still catching any wrong term (those are
// O(1) or at least O(1e-3) off for these tiny, well-scaled layers).
constexpr double kFdStep = 1e-6;
constexpr double kFdTol = 1e-6;

inline void ExpectGradMatches(const std::string& what, MatD* x, const MatD& analytic,
                              const std::function<double()>& f, double tol = kFdTol) {
  ASSERT_EQ(x->rows(), analytic.rows()) << what;
  ASSERT_EQ(x->cols(), analytic.cols()) << what;
  for (int64_t i = 0; i < x->size(); ++i) {
    const double keep = x->data()[i];
    x->data()[i] = keep + kFdStep;
    const double fp = f();
    x->data()[i] = keep - kFdStep;
    const double fm = f();
    x->data()[i] = keep;
    const double numeric = (fp - fm) / (2 * kFdStep);
    const double a = analytic.data()[i];
    EXPECT_NEAR(a, numeric, tol * std::max({1.0, std::abs(a), std::abs(numeric)}))
        << what << " element " << i << " (row " << i / x->cols() << ", col " << i % x->cols()
        << ")";
  }
}

inline MatD RandomMat(int rows, int cols, Rng* rng, double scale = 1.0) {
  MatD m(rows, cols);
  UniformInit(&m, -scale, scale, rng);
  return m;
}

// sum(y .* r): the scalar objective used to test a layer; its gradient w.r.t. y is r.
inline double Project(const MatD& y, const MatD& r) { return (y.array() * r.array()).sum(); }

}  // namespace mixmatch::nn::testing

#endif  // MIXMATCH_TESTS_NN_GRAD_CHECK_H_
