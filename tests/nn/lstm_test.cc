#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/lstm.h"

#include <vector>

#include "gtest/gtest.h"
#include "model/nn/dense.h"
#include "model/nn/parallel.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::Project;
using testing::RandomMat;

constexpr int kT = 4, kB = 3, kC = 2, kH = 3;
const std::vector<int> kLengths = {4, 1, 3};  // padding in two of three sequences

LstmParams<double> RandomLstm(int in, int h, Rng* rng) {
  LstmParams<double> p = LstmParams<double>::Init(in, h, rng);
  UniformInit(&p.b, -0.5, 0.5, rng);  // non-trivial bias so its gradient is exercised
  return p;
}

TEST(LstmTest, GradientsMatchFiniteDifferencesWithPaddingAndStates) {
  Rng rng(10);
  LstmParams<double> p = RandomLstm(kC, kH, &rng);
  MatD x = RandomMat(kT * kB, kC, &rng), h0 = RandomMat(kB, kH, &rng), c0 = RandomMat(kB, kH, &rng);
  const MatD r = RandomMat(kT * kB, kH, &rng), rh = RandomMat(kB, kH, &rng),
             rc = RandomMat(kB, kH, &rng);
  // Objective on the outputs and on both final states.
  auto f = [&] {
    MatD y;
    LstmCache<double> cache;
    EXPECT_TRUE(LstmForward(p, x, kLengths, &h0, &c0, &y, &cache).ok());
    return Project(y, r) + Project(MatD(cache.final_h()), rh) + Project(MatD(cache.final_c()), rc);
  };
  MatD y, dx, dh0, dc0;
  LstmCache<double> cache;
  ASSERT_TRUE(LstmForward(p, x, kLengths, &h0, &c0, &y, &cache).ok());
  // Padded output rows are zero.
  for (int b = 0; b < kB; ++b) {
    for (int t = kLengths[b]; t < kT; ++t) EXPECT_EQ(y.row(t * kB + b).norm(), 0.0);
  }
  LstmParams<double> g = LstmParams<double>::Zeros(kC, kH);
  LstmBackward(p, x, cache, r, &rh, &rc, &g, &dx, &dh0, &dc0);
  ExpectGradMatches("dx", &x, dx, f);
  ExpectGradMatches("dh0", &h0, dh0, f);
  ExpectGradMatches("dc0", &c0, dc0, f);
  ExpectGradMatches("dwx", &p.wx, g.wx, f);
  ExpectGradMatches("dwh", &p.wh, g.wh, f);
  ExpectGradMatches("db", &p.b, g.b, f);
  // Padded input frames receive no gradient.
  for (int b = 0; b < kB; ++b) {
    for (int t = kLengths[b]; t < kT; ++t) EXPECT_EQ(dx.row(t * kB + b).norm(), 0.0);
  }
}

TEST(LstmTest, ZeroLengthSequenceKeepsInitialState) {
  Rng rng(11);
  LstmParams<double> p = RandomLstm(kC, kH, &rng);
  MatD x = RandomMat(2 * 2, kC, &rng), h0 = RandomMat(2, kH, &rng), c0 = RandomMat(2, kH, &rng);
  MatD y;
  LstmCache<double> cache;
  ASSERT_TRUE(LstmForward(p, x, std::vector<int>{2, 0}, &h0, &c0, &y, &cache).ok());
  EXPECT_EQ(MatD(cache.final_h().row(1)), MatD(h0.row(1)));
  EXPECT_EQ(MatD(cache.final_c().row(1)), MatD(c0.row(1)));
}

TEST(LstmTest, RejectsBadLengthsAndShapes) {
  LstmParams<float> p = LstmParams<float>::Zeros(2, 3);
  Mat y;
  LstmCache<float> cache;
  const Mat x = Mat::Zero(6, 2), wide = Mat::Zero(6, 3);
  EXPECT_FALSE(LstmForward(p, x, std::vector<int>{4, 1}, nullptr, nullptr, &y, &cache).ok());
  EXPECT_FALSE(LstmForward(p, x, std::vector<int>{-1, 1}, nullptr, nullptr, &y, &cache).ok());
  EXPECT_FALSE(LstmForward(p, x, std::vector<int>{1, 1, 1, 1}, nullptr, nullptr, &y, &cache).ok());
  EXPECT_FALSE(LstmForward(p, wide, std::vector<int>{3, 3}, nullptr, nullptr, &y, &cache).ok());
}

// ---------------------------------------------------------------------------------------------
// The fused LSTM against a plain composition of the same math: per sequence (no padding at
// all, each run for its own length), Dense layers for x wx + b and h wh, activation layers for
// the gates and tanh(c), with the chain rule written out step by step.
struct ComposedResult {
  MatD y;   // (len, H)
  MatD dx;  // (len, C)
  LstmParams<double> grads;
};

ComposedResult ComposedLstm(const LstmParams<double>& p, const MatD& x, const MatD& dy) {
  const int len = static_cast<int>(x.rows()), H = p.hidden(), C = p.in_dim();
  DenseParams<double> px{p.wx, p.b}, ph{p.wh, MatD::Zero(1, 4 * H)};
  struct Step {
    MatD x, h_prev, c_prev, i, f, g, o, c, tc, h;
  };
  std::vector<Step> steps(len);
  MatD h = MatD::Zero(1, H), c = MatD::Zero(1, H);
  ComposedResult out;
  out.y.resize(len, H);
  for (int t = 0; t < len; ++t) {
    Step& s = steps[t];
    s.x = x.row(t);
    s.h_prev = h;
    s.c_prev = c;
    MatD ax, ah;
    EXPECT_TRUE(DenseForward(px, s.x, &ax).ok());
    EXPECT_TRUE(DenseForward(ph, h, &ah).ok());
    MatD z = ax + ah;
    ActivationForward(Activation::kSigmoid, MatD(z.middleCols(0, H)), &s.i);
    ActivationForward(Activation::kSigmoid, MatD(z.middleCols(H, H)), &s.f);
    ActivationForward(Activation::kTanh, MatD(z.middleCols(2 * H, H)), &s.g);
    ActivationForward(Activation::kSigmoid, MatD(z.middleCols(3 * H, H)), &s.o);
    s.c = s.f.cwiseProduct(c) + s.i.cwiseProduct(s.g);
    ActivationForward(Activation::kTanh, s.c, &s.tc);
    s.h = s.o.cwiseProduct(s.tc);
    h = s.h;
    c = s.c;
    out.y.row(t) = h;
  }
  DenseParams<double> gx = DenseParams<double>::Zeros(C, 4 * H),
                      gh = DenseParams<double>::Zeros(H, 4 * H);
  out.dx.resize(len, C);
  MatD dh = MatD::Zero(1, H), dc = MatD::Zero(1, H);
  for (int t = len - 1; t >= 0; --t) {
    const Step& s = steps[t];
    dh += dy.row(t);
    MatD dtc = dh.cwiseProduct(s.o), dcell;
    ActivationBackward(Activation::kTanh, s.tc, dtc, &dcell);
    dc += dcell;
    MatD dz(1, 4 * H), part;
    ActivationBackward(Activation::kSigmoid, s.i, MatD(dc.cwiseProduct(s.g)), &part);
    dz.middleCols(0, H) = part;
    ActivationBackward(Activation::kSigmoid, s.f, MatD(dc.cwiseProduct(s.c_prev)), &part);
    dz.middleCols(H, H) = part;
    ActivationBackward(Activation::kTanh, s.g, MatD(dc.cwiseProduct(s.i)), &part);
    dz.middleCols(2 * H, H) = part;
    ActivationBackward(Activation::kSigmoid, s.o, MatD(dh.cwiseProduct(s.tc)), &part);
    dz.middleCols(3 * H, H) = part;
    MatD dxt, dhp;
    DenseBackward(px, s.x, dz, &gx, &dxt);
    DenseBackward(ph, s.h_prev, dz, &gh, &dhp);
    out.dx.row(t) = dxt;
    dh = dhp;
    dc = dc.cwiseProduct(s.f);
  }
  out.grads.wx = gx.w;
  out.grads.b = gx.b;
  out.grads.wh = gh.w;
  return out;
}

TEST(LstmTest, FusedMatchesComposedForwardAndGradients) {
  Rng rng(12);
  LstmParams<double> p = RandomLstm(kC, kH, &rng);
  const MatD x = RandomMat(kT * kB, kC, &rng), dy = RandomMat(kT * kB, kH, &rng);
  MatD y, dx;
  LstmCache<double> cache;
  ASSERT_TRUE(LstmForward<double>(p, x, kLengths, nullptr, nullptr, &y, &cache).ok());
  LstmParams<double> g = LstmParams<double>::Zeros(kC, kH), sum = g;
  LstmBackward<double>(p, x, cache, dy, nullptr, nullptr, &g, &dx, nullptr, nullptr);
  for (int b = 0; b < kB; ++b) {
    const int len = kLengths[b];
    MatD xb(len, kC), dyb(len, kH);
    for (int t = 0; t < len; ++t) {
      xb.row(t) = x.row(t * kB + b);
      dyb.row(t) = dy.row(t * kB + b);
    }
    ComposedResult ref = ComposedLstm(p, xb, dyb);
    for (int t = 0; t < len; ++t) {
      // Same operations in a different order: agreement to double rounding (~1e-15), 1e-12
      // leaves room for the summation order of the GEMMs.
      EXPECT_LT((y.row(t * kB + b) - ref.y.row(t)).norm(), 1e-12);
      EXPECT_LT((dx.row(t * kB + b) - ref.dx.row(t)).norm(), 1e-12);
    }
    sum.wx += ref.grads.wx;
    sum.wh += ref.grads.wh;
    sum.b += ref.grads.b;
  }
  EXPECT_LT((g.wx - sum.wx).norm(), 1e-12);
  EXPECT_LT((g.wh - sum.wh).norm(), 1e-12);
  EXPECT_LT((g.b - sum.b).norm(), 1e-12);
}

TEST(BiLstmTest, GradientsMatchFiniteDifferencesWithPadding) {
  Rng rng(13);
  BiLstmParams<double> p;
  p.fw = RandomLstm(kC, kH, &rng);
  p.bw = RandomLstm(kC, kH, &rng);
  MatD x = RandomMat(kT * kB, kC, &rng);
  const MatD r = RandomMat(kT * kB, 2 * kH, &rng);
  const MatD rhf = RandomMat(kB, kH, &rng), rcf = RandomMat(kB, kH, &rng),
             rhb = RandomMat(kB, kH, &rng), rcb = RandomMat(kB, kH, &rng);
  auto f = [&] {
    MatD y;
    BiLstmCache<double> cache;
    EXPECT_TRUE(BiLstmForward(p, x, kLengths, &y, &cache).ok());
    return Project(y, r) + Project(MatD(cache.fw.final_h()), rhf) +
           Project(MatD(cache.fw.final_c()), rcf) + Project(MatD(cache.bw.final_h()), rhb) +
           Project(MatD(cache.bw.final_c()), rcb);
  };
  MatD y, dx;
  BiLstmCache<double> cache;
  ASSERT_TRUE(BiLstmForward(p, x, kLengths, &y, &cache).ok());
  BiLstmParams<double> g = BiLstmParams<double>::Zeros(kC, kH);
  BiLstmBackward(p, x, cache, r, &rhf, &rcf, &rhb, &rcb, &g, &dx);
  ExpectGradMatches("dx", &x, dx, f);
  ExpectGradMatches("fw/dwx", &p.fw.wx, g.fw.wx, f);
  ExpectGradMatches("fw/dwh", &p.fw.wh, g.fw.wh, f);
  ExpectGradMatches("fw/db", &p.fw.b, g.fw.b, f);
  ExpectGradMatches("bw/dwx", &p.bw.wx, g.bw.wx, f);
  ExpectGradMatches("bw/dwh", &p.bw.wh, g.bw.wh, f);
  ExpectGradMatches("bw/db", &p.bw.b, g.bw.b, f);
}

// Two threads (ParallelScope) and input-only gradients (null grads) change nothing.
TEST(BiLstmTest, ParallelScopeAndInputOnlyBackwardAreBitIdentical) {
  Rng rng(15);
  BiLstmParams<double> p;
  p.fw = RandomLstm(kC, kH, &rng);
  p.bw = RandomLstm(kC, kH, &rng);
  const MatD x = RandomMat(kT * kB, kC, &rng), dy = RandomMat(kT * kB, 2 * kH, &rng);
  auto run = [&](bool parallel, bool with_grads, MatD* y, MatD* dx, BiLstmParams<double>* g) {
    const ParallelScope scope(parallel);
    EXPECT_EQ(ParallelEnabled(), parallel);
    BiLstmCache<double> cache;
    ASSERT_TRUE(BiLstmForward(p, x, kLengths, y, &cache).ok());
    *g = BiLstmParams<double>::Zeros(kC, kH);
    BiLstmBackward(p, x, cache, dy, nullptr, nullptr, nullptr, nullptr, with_grads ? g : nullptr,
                   dx);
  };
  MatD y1, dx1, y2, dx2, y3, dx3;
  BiLstmParams<double> g1, g2, g3;
  run(false, true, &y1, &dx1, &g1);
  run(true, true, &y2, &dx2, &g2);
  run(true, false, &y3, &dx3, &g3);
  EXPECT_FALSE(ParallelEnabled());
  EXPECT_TRUE(y1 == y2 && y1 == y3);
  EXPECT_TRUE(dx1 == dx2 && dx1 == dx3);
  EXPECT_TRUE(g1.fw.wx == g2.fw.wx && g1.fw.wh == g2.fw.wh && g1.bw.wx == g2.bw.wx &&
              g1.bw.b == g2.bw.b);
  EXPECT_TRUE(g3.fw.wx.isZero() && g3.bw.wh.isZero());  // untouched without grads
}

TEST(BiLstmTest, BackwardDirectionReadsValidFramesReversed) {
  // The backward half at frame t of item b equals a forward LSTM (with the bw weights) run on
  // the reversed valid frames, read at position len_b - 1 - t.
  Rng rng(14);
  BiLstmParams<double> p;
  p.fw = RandomLstm(kC, kH, &rng);
  p.bw = RandomLstm(kC, kH, &rng);
  const MatD x = RandomMat(kT * kB, kC, &rng);
  MatD y;
  BiLstmCache<double> cache;
  ASSERT_TRUE(BiLstmForward(p, x, kLengths, &y, &cache).ok());
  for (int b = 0; b < kB; ++b) {
    const int len = kLengths[b];
    MatD xr(len, kC), yr;
    for (int t = 0; t < len; ++t) xr.row(t) = x.row((len - 1 - t) * kB + b);
    LstmCache<double> c1;
    ASSERT_TRUE(
        LstmForward<double>(p.bw, xr, std::vector<int>{len}, nullptr, nullptr, &yr, &c1).ok());
    for (int t = 0; t < len; ++t) {
      // Identical operations on identical data: exact up to GEMM blocking, 1e-12.
      EXPECT_LT((y.row(t * kB + b).tail(kH) - yr.row(len - 1 - t)).norm(), 1e-12);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Streaming.

TEST(LstmStepperTest, StepsEqualSequenceForward) {
  Rng rng(15);
  const int T = 7, B = 3, C = 5, H = 8;
  const std::vector<int> lengths = {7, 4, 6};
  LstmParams<float> p = LstmParams<float>::Init(C, H, &rng);
  Mat x(T * B, C);
  UniformInit(&x, -1, 1, &rng);
  Mat y;
  LstmCache<float> cache;
  ASSERT_TRUE(LstmForward<float>(p, x, lengths, nullptr, nullptr, &y, &cache).ok());
  const LstmStepper stepper(p);
  LstmScratch scratch;
  for (int b = 0; b < B; ++b) {
    LstmState st = stepper.InitialState();
    for (int t = 0; t < lengths[b]; ++t) {
      Mat out;
      ASSERT_TRUE(stepper.Step(Mat(x.row(t * B + b)), &st, &scratch, &out).ok());
      // Same float math, different GEMM kernels (GEMV vs blocked GEMM) and summation order:
      // differences ~1e-7, far below the 1e-5 the step API promises.
      EXPECT_LT((out.row(0) - y.row(t * B + b)).cwiseAbs().maxCoeff(), 1e-5f);
    }
  }
}

TEST(LstmStepperTest, BatchedStepEqualsSingleSteps) {
  Rng rng(16);
  const int N = 5, C = 4, H = 6, steps = 3;
  LstmParams<float> p = LstmParams<float>::Init(C, H, &rng);
  const LstmStepper stepper(p);
  std::vector<LstmState> batched(N, stepper.InitialState()), single(N, stepper.InitialState());
  std::vector<LstmState*> ptrs;
  for (auto& s : batched) ptrs.push_back(&s);
  LstmScratch scratch;
  for (int k = 0; k < steps; ++k) {
    Mat x(N, C), yb;
    UniformInit(&x, -1, 1, &rng);
    ASSERT_TRUE(stepper.StepBatch(x, ptrs, &scratch, &yb).ok());
    for (int n = 0; n < N; ++n) {
      Mat ys;
      ASSERT_TRUE(stepper.Step(Mat(x.row(n)), &single[n], &scratch, &ys).ok());
      // Batched GEMM vs GEMV: float rounding of a 10-term dot product, ~1e-7.
      EXPECT_LT((ys.row(0) - yb.row(n)).cwiseAbs().maxCoeff(), 1e-6f);
      EXPECT_LT((single[n].c - batched[n].c).cwiseAbs().maxCoeff(), 1e-6f);
    }
  }
  Mat bad(N + 1, C), y;
  EXPECT_FALSE(stepper.StepBatch(bad, ptrs, &scratch, &y).ok());
}

TEST(LstmTest, SeededInitIsDeterministic) {
  Rng a(42), b(42);
  LstmParams<float> pa = LstmParams<float>::Init(5, 7, &a), pb = LstmParams<float>::Init(5, 7, &b);
  EXPECT_EQ(pa.wx, pb.wx);
  EXPECT_EQ(pa.wh, pb.wh);
  EXPECT_EQ(pa.b, pb.b);
  // Orthogonal recurrent kernel (7, 28): rows orthonormal, to float rounding.
  const Mat gram = pa.wh * pa.wh.transpose();
  EXPECT_LT((gram - Mat::Identity(7, 7)).cwiseAbs().maxCoeff(), 1e-5f);
  // Forget-gate bias 1, others 0.
  EXPECT_EQ(pa.b.middleCols(7, 7), Mat::Ones(1, 7));
  EXPECT_EQ(pa.b.leftCols(7), Mat::Zero(1, 7));
}

}  // namespace
}  // namespace mixmatch::nn
