#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/causal_core.h"

#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "model/nn/params.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::nn {
namespace {

using testing::ExpectGradMatches;
using testing::Project;
using testing::RandomMat;

CausalCoreConfig Tiny() {
  CausalCoreConfig c;
  c.stream_dims = {2, 3};
  c.dense_dim = 2;
  c.encoder_units = 2;
  c.decoder_units = 3;
  c.attn_dim = 2;
  c.out_dim = 3;
  c.window = 2;
  return c;
}

TEST(CausalCoreTest, GradientsMatchFiniteDifferences) {
  const CausalCoreConfig c = Tiny();
  const int T = 4, B = 2;
  const std::vector<int> lengths = {4, 2};
  Rng rng(70);
  CausalCoreParams<double> p = CausalCoreParams<double>::Init(c, &rng);
  std::vector<MatD> inputs = {RandomMat(T * B, 2, &rng), RandomMat(T * B, 3, &rng)};
  const MatD r = RandomMat(T * B, 3, &rng);
  auto f = [&] {
    MatD y;
    CausalCoreCache<double> cache;
    EXPECT_TRUE(CausalCoreForward(p, c, inputs, lengths, &y, &cache).ok());
    return Project(y, r);
  };
  MatD y;
  CausalCoreCache<double> cache;
  ASSERT_TRUE(CausalCoreForward(p, c, inputs, lengths, &y, &cache).ok());
  CausalCoreParams<double> g = CausalCoreParams<double>::Zeros(c);
  std::vector<MatD> d_inputs;
  CausalCoreBackward(p, c, inputs, cache, r, &g, &d_inputs);
  ExpectGradMatches("d_input0", &inputs[0], d_inputs[0], f);
  ExpectGradMatches("d_input1", &inputs[1], d_inputs[1], f);
  auto pt = p.Tensors();
  auto gt = g.Tensors();
  ASSERT_EQ(pt.size(), gt.size());
  for (size_t i = 0; i < pt.size(); ++i)
    ExpectGradMatches(pt[i].name, pt[i].tensor, *gt[i].tensor, f);
}

TEST(CausalCoreTest, RegistryNamesEveryTensor) {
  CausalCoreConfig c = Tiny();
  CausalCoreParams<float> p = CausalCoreParams<float>::Zeros(c), g = p;
  ParamRegistry reg;
  ASSERT_TRUE(reg.AddLayer("generator", &p, &g).ok());
  EXPECT_NE(reg.Find("generator/stream1/lstm/wh"), nullptr);
  EXPECT_NE(reg.Find("generator/decoder/va"), nullptr);
  EXPECT_NE(reg.Find("generator/out/b"), nullptr);
  EXPECT_EQ(reg.entries().size(), 2u * (2 + 3) + 7 + 2);
}

TEST(CausalCoreStepperTest, BatchedStepsEqualSequenceForward) {
  CausalCoreConfig c;  // reference stream layout, smaller widths to stay fast
  c.encoder_units = 16;
  c.decoder_units = 24;
  c.attn_dim = 20;
  c.dense_dim = 12;
  c.window = 4;
  const int T = 9, B = 3;
  const std::vector<int> lengths = {9, 5, 7};
  Rng rng(71);
  const CausalCoreParams<float> p = CausalCoreParams<float>::Init(c, &rng);
  std::vector<Mat> inputs;
  for (int d : c.stream_dims) {
    Mat x(T * B, d);
    UniformInit(&x, -1, 1, &rng);
    inputs.push_back(x);
  }
  Mat y;
  CausalCoreCache<float> cache;
  ASSERT_TRUE(CausalCoreForward(p, c, inputs, lengths, &y, &cache).ok());
  absl::StatusOr<CausalCoreStepper> stepper = CausalCoreStepper::Create(p, c);
  ASSERT_TRUE(stepper.ok()) << stepper.status();
  // All three sequences advance together in one batched call per frame while they are alive,
  // and one of them is also stepped alone: both must match the sequence forward.
  std::vector<CausalCoreState> states(B, stepper->InitialState());
  CausalCoreState alone = stepper->InitialState();
  CausalCoreScratch scratch;
  for (int t = 0; t < T; ++t) {
    std::vector<CausalCoreState*> live;
    std::vector<int> ids;
    for (int b = 0; b < B; ++b) {
      if (t < lengths[b]) {
        live.push_back(&states[b]);
        ids.push_back(b);
      }
    }
    std::vector<Mat> frames(c.num_streams());
    for (int s = 0; s < c.num_streams(); ++s) {
      frames[s].resize(static_cast<int64_t>(ids.size()), c.stream_dims[s]);
      for (size_t i = 0; i < ids.size(); ++i) frames[s].row(i) = inputs[s].row(t * B + ids[i]);
    }
    Mat out;
    ASSERT_TRUE(stepper->StepBatch(frames, live, &scratch, &out).ok());
    for (size_t i = 0; i < ids.size(); ++i) {
      // Float rounding through 3 layers in another summation order: ~1e-7 observed.
      EXPECT_LT((out.row(i) - y.row(t * B + ids[i])).cwiseAbs().maxCoeff(), 1e-5f)
          << "frame " << t << " sequence " << ids[i];
    }
    std::vector<Mat> one(c.num_streams());
    for (int s = 0; s < c.num_streams(); ++s) one[s] = inputs[s].row(t * B + 0);
    CausalCoreState* a[1] = {&alone};
    Mat out1;
    ASSERT_TRUE(stepper->StepBatch(one, a, &scratch, &out1).ok());
    EXPECT_LT((out1.row(0) - out.row(0)).cwiseAbs().maxCoeff(), 1e-6f);  // GEMV vs GEMM
  }
}

TEST(CausalCoreStepperTest, ConstStepperIsSharedByThreads) {
  CausalCoreConfig c = Tiny();
  Rng rng(72);
  const CausalCoreParams<float> p = CausalCoreParams<float>::Init(c, &rng);
  absl::StatusOr<CausalCoreStepper> made = CausalCoreStepper::Create(p, c);
  ASSERT_TRUE(made.ok());
  const CausalCoreStepper& stepper = *made;
  const int kThreads = 4, kFrames = 20;
  std::vector<Mat> frames = {Mat::Constant(1, 2, 0.3f), Mat::Constant(1, 3, -0.2f)};
  // Each thread owns its state and scratch; all must produce the same outputs as one thread.
  auto run = [&](Mat* last) {
    CausalCoreState st = stepper.InitialState();
    CausalCoreState* one[1] = {&st};
    CausalCoreScratch scratch;
    for (int t = 0; t < kFrames; ++t)
      EXPECT_TRUE(stepper.StepBatch(frames, one, &scratch, last).ok());
  };
  Mat expected;
  run(&expected);
  std::vector<Mat> got(kThreads);
  std::vector<std::thread> threads;
  for (int i = 0; i < kThreads; ++i) threads.emplace_back(run, &got[i]);
  for (auto& t : threads) t.join();
  for (const Mat& g : got) EXPECT_EQ(g, expected);  // deterministic: bit-identical
}

}  // namespace
}  // namespace mixmatch::nn
