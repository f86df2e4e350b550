#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/attention_decoder.h"

#include <vector>

#include "gtest/gtest.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::Project;
using testing::RandomMat;

constexpr int kT = 5, kB = 3, kE = 3, kD = 2, kA = 3;
const std::vector<int> kLengths = {5, 3, 4};

AttentionDecoderParams<double> RandomDecoder(Rng* rng) {
  AttentionDecoderParams<double> p = AttentionDecoderParams<double>::Init(kE, kD, kA, rng);
  UniformInit(&p.ba, -0.5, 0.5, rng);
  UniformInit(&p.b, -0.5, 0.5, rng);
  // Larger score vector so that the attention weights are far from uniform.
  UniformInit(&p.va, -2, 2, rng);
  return p;
}

void CheckGradients(const AttentionOptions& o, const std::string& label) {
  Rng rng(20);
  AttentionDecoderParams<double> p = RandomDecoder(&rng);
  MatD enc = RandomMat(kT * kB, kE, &rng), s0 = RandomMat(kB, kD, &rng),
       c0 = RandomMat(kB, kD, &rng);
  const MatD r = RandomMat(kT * kB, kD, &rng);
  auto f = [&] {
    MatD y;
    AttentionDecoderCache<double> cache;
    EXPECT_TRUE(AttentionDecoderForward(p, o, enc, kLengths, &s0, &c0, &y, &cache).ok());
    return Project(y, r);
  };
  MatD y, denc, ds0, dc0;
  AttentionDecoderCache<double> cache;
  ASSERT_TRUE(AttentionDecoderForward(p, o, enc, kLengths, &s0, &c0, &y, &cache).ok());
  AttentionDecoderParams<double> g = AttentionDecoderParams<double>::Zeros(kE, kD, kA);
  AttentionDecoderBackward(p, enc, cache, r, &g, &denc, &ds0, &dc0);
  ExpectGradMatches(label + " d_enc", &enc, denc, f);
  ExpectGradMatches(label + " ds0", &s0, ds0, f);
  ExpectGradMatches(label + " dc0", &c0, dc0, f);
  ExpectGradMatches(label + " dwa", &p.wa, g.wa, f);
  ExpectGradMatches(label + " dua", &p.ua, g.ua, f);
  ExpectGradMatches(label + " dba", &p.ba, g.ba, f);
  ExpectGradMatches(label + " dva", &p.va, g.va, f);
  ExpectGradMatches(label + " dus", &p.us, g.us, f);
  ExpectGradMatches(label + " dcc", &p.cc, g.cc, f);
  ExpectGradMatches(label + " db", &p.b, g.b, f);
  // Padded encoder frames take no gradient (never attended), padded outputs are zero.
  for (int b = 0; b < kB; ++b) {
    for (int t = kLengths[b]; t < kT; ++t) {
      EXPECT_EQ(denc.row(t * kB + b).norm(), 0.0) << label;
      EXPECT_EQ(y.row(t * kB + b).norm(), 0.0) << label;
    }
  }
}

TEST(AttentionDecoderTest, GlobalAttentionGradients) { CheckGradients({0, 0}, "global"); }
TEST(AttentionDecoderTest, LocalCausalWindowGradients) { CheckGradients({2, 0}, "W=2"); }
TEST(AttentionDecoderTest, LocalWindowWithLookaheadGradients) { CheckGradients({2, 1}, "W=2,L=1"); }

TEST(AttentionDecoderTest, WeightsStayInsideTheWindowAndSumToOne) {
  Rng rng(21);
  const AttentionDecoderParams<double> p = RandomDecoder(&rng);
  const MatD enc = RandomMat(kT * kB, kE, &rng);
  for (AttentionOptions o :
       {AttentionOptions{0, 0}, AttentionOptions{2, 0}, AttentionOptions{3, 1}}) {
    MatD y;
    AttentionDecoderCache<double> cache;
    ASSERT_TRUE(
        AttentionDecoderForward<double>(p, o, enc, kLengths, nullptr, nullptr, &y, &cache).ok());
    for (int t = 0; t < kT; ++t) {
      for (int b = 0; b < kB; ++b) {
        int lo, hi;
        AttentionWindow(o, t, kLengths[b], &lo, &hi);
        double sum = 0;
        for (int j = 0; j < kT; ++j) {
          const double a = cache.alpha(t * kB + b, j);
          if (j < lo || j > hi) {
            EXPECT_EQ(a, 0.0);
          }
          sum += a;
        }
        // Softmax normalisation in double: 1e-12.
        EXPECT_NEAR(sum, t < kLengths[b] ? 1.0 : 0.0, 1e-12);
        if (t < kLengths[b] && o.window > 0) {
          EXPECT_EQ(lo, std::max(0, t - o.window + 1));
          EXPECT_EQ(hi, std::min(kLengths[b] - 1, t + o.lookahead));
        }
      }
    }
  }
}

TEST(AttentionDecoderTest, RejectsBadShapes) {
  const AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Zeros(kE, kD, kA);
  Mat y;
  AttentionDecoderCache<float> cache;
  const Mat enc = Mat::Zero(kT * kB, kE + 1);
  EXPECT_FALSE(
      AttentionDecoderForward<float>(p, {}, enc, kLengths, nullptr, nullptr, &y, &cache).ok());
  const Mat enc2 = Mat::Zero(kT * kB, kE), s0 = Mat::Zero(kB + 1, kD);
  EXPECT_FALSE(
      AttentionDecoderForward<float>(p, {}, enc2, kLengths, &s0, nullptr, &y, &cache).ok());
  EXPECT_FALSE(DecoderStepper::Create(p, {0, 0}).ok());  // global attention cannot stream
}

// Streams each sequence through the stepper (pushing encoder frames as they arrive, decoding
// L frames behind) and compares with the sequence forward.
void CheckStepping(const AttentionOptions& o) {
  Rng rng(22);
  const int T = 8, B = 3, E = 6, D = 5, A = 4;
  const std::vector<int> lengths = {8, 5, 7};
  AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Init(E, D, A, &rng);
  UniformInit(&p.va, -2, 2, &rng);
  Mat enc(T * B, E), s0(B, D), c0(B, D);
  UniformInit(&enc, -1, 1, &rng);
  UniformInit(&s0, -1, 1, &rng);
  UniformInit(&c0, -1, 1, &rng);
  Mat y;
  AttentionDecoderCache<float> cache;
  ASSERT_TRUE(AttentionDecoderForward<float>(p, o, enc, lengths, &s0, &c0, &y, &cache).ok());
  absl::StatusOr<DecoderStepper> stepper = DecoderStepper::Create(p, o);
  ASSERT_TRUE(stepper.ok());
  DecoderScratch scratch;
  for (int b = 0; b < B; ++b) {
    const Mat s0b = s0.row(b), c0b = c0.row(b);
    DecoderState st = stepper->InitialState(&s0b, &c0b);
    DecoderState* one[1] = {&st};
    int decoded = 0;
    auto decode = [&] {
      Mat out;
      ASSERT_TRUE(stepper->StepBatch(one, &scratch, &out).ok());
      // Same float math in another order (GEMV vs GEMM, fused [wa | us] product): ~1e-7.
      EXPECT_LT((out.row(0) - y.row(decoded * B + b)).cwiseAbs().maxCoeff(), 1e-5f)
          << "stream " << b << " frame " << decoded;
      ++decoded;
    };
    for (int j = 0; j < lengths[b]; ++j) {
      ASSERT_TRUE(stepper->PushBatch(Mat(enc.row(j * B + b)), one, &scratch).ok());
      if (j >= o.lookahead) decode();
    }
    while (decoded < lengths[b]) decode();  // end of stream: the last L frames
    // Stepping past the pushed frames is refused.
    Mat out;
    EXPECT_FALSE(stepper->StepBatch(one, &scratch, &out).ok());
  }
}

TEST(DecoderStepperTest, CausalStepsEqualSequenceForward) { CheckStepping({3, 0}); }
TEST(DecoderStepperTest, LookaheadStepsEqualSequenceForward) { CheckStepping({3, 2}); }

TEST(DecoderStepperTest, RefusesToPushBeyondTheLookahead) {
  Rng rng(23);
  const AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Init(3, 2, 2, &rng);
  absl::StatusOr<DecoderStepper> stepper = DecoderStepper::Create(p, {2, 1});
  ASSERT_TRUE(stepper.ok());
  DecoderState st = stepper->InitialState();
  DecoderState* one[1] = {&st};
  DecoderScratch scratch;
  const Mat h = Mat::Ones(1, 3);
  EXPECT_TRUE(stepper->PushBatch(h, one, &scratch).ok());
  EXPECT_TRUE(stepper->PushBatch(h, one, &scratch).ok());
  EXPECT_FALSE(stepper->PushBatch(h, one, &scratch).ok());  // would be 2 ahead, L = 1
}

TEST(DecoderStepperTest, BatchedStepEqualsSingleSteps) {
  Rng rng(24);
  const int N = 4, E = 6, D = 5, A = 4, frames = 6;
  const AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Init(E, D, A, &rng);
  absl::StatusOr<DecoderStepper> stepper = DecoderStepper::Create(p, {3, 0});
  ASSERT_TRUE(stepper.ok());
  std::vector<DecoderState> batched(N, stepper->InitialState()), single(N, stepper->InitialState());
  std::vector<DecoderState*> ptrs;
  for (auto& s : batched) ptrs.push_back(&s);
  DecoderScratch scratch;
  for (int k = 0; k < frames; ++k) {
    Mat h(N, E), yb;
    UniformInit(&h, -1, 1, &rng);
    ASSERT_TRUE(stepper->PushBatch(h, ptrs, &scratch).ok());
    ASSERT_TRUE(stepper->StepBatch(ptrs, &scratch, &yb).ok());
    for (int n = 0; n < N; ++n) {
      DecoderState* one[1] = {&single[n]};
      Mat ys;
      ASSERT_TRUE(stepper->PushBatch(Mat(h.row(n)), one, &scratch).ok());
      ASSERT_TRUE(stepper->StepBatch(one, &scratch, &ys).ok());
      // GEMM vs GEMV rounding only: 1e-6.
      EXPECT_LT((ys.row(0) - yb.row(n)).cwiseAbs().maxCoeff(), 1e-6f);
    }
  }
}

}  // namespace
}  // namespace mixmatch::nn
