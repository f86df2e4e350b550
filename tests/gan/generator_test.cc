#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/generator.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "model/data/skeleton.h"
#include "model/gan/generator_stepper.h"
#include "tests/nn/grad_check.h"

namespace mixmatch::gan {
namespace {

using nn::MatD;
using nn::Rng;
using nn::testing::ExpectGradMatches;
using nn::testing::Project;
using nn::testing::RandomMat;

constexpr int kT = 4, kB = 2;
const std::vector<int> kLengths = {4, 3};

// A tiny model: 4 joints in two parts, 2 classes, 2 hidden units per direction.
GeneratorConfig TinyConfig() {
  GeneratorConfig c;
  c.num_joints = 4;
  c.parts = {{0, 1}, {3, 2}};
  c.num_classes = 2;
  c.stream_dense_extra = 2;
  c.stream_hidden = 2;
  c.attention_units = 3;
  return c;
}

// Random parameters with non-trivial biases so that every term of the gradient is exercised.
GeneratorParams<double> RandomParams(const GeneratorConfig& c, Rng* rng) {
  GeneratorParams<double> p = GeneratorParams<double>::Init(c, rng);
  for (auto& t : p.Tensors(c)) {
    if (t.tensor->rows() == 1) UniformInit(t.tensor, -0.5, 0.5, rng);
  }
  UniformInit(&p.decoder.va, -2, 2, rng);
  return p;
}

// Exact bones on the tiny skeleton: 1 is the root, 0 <- 1, 2 <- 1, 3 <- 2.
void AddBones(GeneratorConfig* c) {
  c->bone_parents = {1, -1, 1, 2};
  c->rest_bones = {0.3f, 0.0f, 0.5f, 0.4f};
}

void CheckWholeModelGradients(const GeneratorConfig& c, const std::string& label,
                              const MatD* bones = nullptr) {
  ASSERT_TRUE(c.Validate().ok()) << c.Validate();
  Rng rng(7);
  GeneratorParams<double> p = RandomParams(c, &rng);
  const MatD leader = RandomMat(kT * kB, 3 * c.num_joints, &rng);
  const MatD labels = RandomMat(kB, c.num_classes, &rng);
  const MatD r = RandomMat(kT * kB, 3 * c.num_joints, &rng);
  auto f = [&] {
    MatD y;
    GeneratorCache<double> cache;
    EXPECT_TRUE(GeneratorForward(c, p, leader, labels, kLengths, &y, &cache, bones).ok());
    return Project(y, r);
  };
  MatD y;
  GeneratorCache<double> cache;
  ASSERT_TRUE(GeneratorForward(c, p, leader, labels, kLengths, &y, &cache, bones).ok());
  if (c.exact_bones()) {
    for (int row = 0; row < kT * kB; ++row) {
      if (row / kB >= kLengths[row % kB]) continue;  // padding
      for (int j = 0; j < c.num_joints; ++j) {
        const int par = c.bone_parents[j];
        if (par < 0) continue;
        const double want = bones != nullptr ? (*bones)(row % kB, j) : c.rest_bones[j];
        // Double rounding of a 3-vector norm: 1e-12 leaves orders of margin.
        EXPECT_NEAR((y.block(row, 3 * j, 1, 3) - y.block(row, 3 * par, 1, 3)).norm(), want, 1e-12)
            << label << " row " << row << " joint " << j;
      }
    }
  }
  ASSERT_EQ(y.rows(), kT * kB);
  ASSERT_EQ(y.cols(), 3 * c.num_joints);
  EXPECT_EQ(y.row(3 * kB + 1).norm(), 0.0) << label << ": padded frame must be zero";
  GeneratorParams<double> g = GeneratorParams<double>::Zeros(c);
  GeneratorBackward(c, p, cache, r, &g);
  auto ps = p.Tensors(c);
  auto gs = g.Tensors(c);
  ASSERT_EQ(ps.size(), gs.size());
  for (size_t i = 0; i < ps.size(); ++i) {
    ASSERT_EQ(ps[i].name, gs[i].name);
    ExpectGradMatches(label + " " + ps[i].name, ps[i].tensor, *gs[i].tensor, f);
  }
}

TEST(GeneratorTest, DefaultsAreTheReferenceSbuSizes) {
  const GeneratorConfig c = GeneratorConfig::Offline();
  ASSERT_TRUE(c.Validate().ok());
  EXPECT_EQ(c.num_streams(), 6);
  EXPECT_EQ(c.encoder_dim(), 480);
  EXPECT_EQ(c.decoder_dim(), 480);
  EXPECT_EQ(c.stream_input_dim(0), 9);
  EXPECT_EQ(c.stream_input_dim(5), 6);
  // The default slices are the SBU skeleton's parts.
  const auto& parts = Skeleton::Sbu15().parts();
  ASSERT_EQ(parts.size(), c.parts.size());
  for (size_t k = 0; k < parts.size(); ++k) EXPECT_EQ(parts[k].joints, c.parts[k]) << k;
  GeneratorConfig w = c;
  w.label = LabelPlacement::kWholeBody;
  EXPECT_EQ(w.stream_input_dim(5), 45 + 6);
  const GeneratorConfig o = GeneratorConfig::Online();
  ASSERT_TRUE(o.Validate().ok());
  EXPECT_EQ(o.encoder_dim(), 480);
}

TEST(GeneratorTest, ConfigJsonRoundTrip) {
  GeneratorConfig c = GeneratorConfig::Online(5, 2);
  c.label = LabelPlacement::kWholeBody;
  c.stream_dense = false;
  auto back = GeneratorConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson().Dump(), c.ToJson().Dump());
  Json bad = c.ToJson();
  bad.set("hiden", 3);
  EXPECT_FALSE(GeneratorConfig::FromJson(bad).ok());
  Json mismatch = GeneratorConfig::Offline().ToJson();
  mismatch.set("decoder_units", 100);  // cannot start from the 480-wide encoder state
  EXPECT_FALSE(GeneratorConfig::FromJson(mismatch).ok());
}

TEST(GeneratorTest, GradientsLabelAsSixthStream) {
  CheckWholeModelGradients(TinyConfig(), "sixth_stream");
}

TEST(GeneratorTest, GradientsWholeBodyWithLabel) {
  GeneratorConfig c = TinyConfig();
  c.label = LabelPlacement::kWholeBody;
  CheckWholeModelGradients(c, "whole_body");
}

TEST(GeneratorTest, GradientsWithoutDenseOrLabel) {
  GeneratorConfig c = TinyConfig();
  c.label = LabelPlacement::kNone;
  c.stream_dense = false;
  CheckWholeModelGradients(c, "ablation");
}

TEST(GeneratorTest, GradientsOnlineVariant) {
  GeneratorConfig c = TinyConfig();
  c.causal = true;
  c.stream_hidden = 3;
  c.window = 2;
  c.lookahead = 1;
  c.init_decoder_from_encoder = false;
  CheckWholeModelGradients(c, "online");
}

TEST(GeneratorTest, GradientsWithExactBones) {
  GeneratorConfig c = TinyConfig();
  c.causal = true;
  c.stream_hidden = 3;
  c.window = 2;
  c.init_decoder_from_encoder = false;
  AddBones(&c);
  CheckWholeModelGradients(c, "bones (rest)");
  MatD bones(kB, 4);
  bones << 0, 0, 0.2, 0.7, 0.35, 0, 0.6, 0.25;
  CheckWholeModelGradients(c, "bones (per sequence)", &bones);
}

TEST(GeneratorTest, GradientsWithPreroll) {
  GeneratorConfig c = TinyConfig();
  c.causal = true;
  c.stream_hidden = 3;
  c.window = 2;
  c.init_decoder_from_encoder = false;
  c.preroll = 2;
  AddBones(&c);
  CheckWholeModelGradients(c, "preroll");
}

TEST(GeneratorTest, PrerollEqualsTheFirstFramePrepended) {
  GeneratorConfig c = TinyConfig();
  c.causal = true;
  c.window = 3;
  c.init_decoder_from_encoder = false;
  Rng rng(13);
  const GeneratorParams<double> p = GeneratorParams<double>::Init(c, &rng);
  const MatD leader = RandomMat(kT * kB, 12, &rng), labels = RandomMat(kB, 2, &rng);
  // By hand: two copies of each sequence's first frame, then the sequence.
  MatD ext(static_cast<int64_t>(kT + 2) * kB, 12);
  ext << leader.topRows(kB), leader.topRows(kB), leader;
  const std::vector<int> ext_lengths = {kLengths[0] + 2, kLengths[1] + 2};
  MatD want, got;
  GeneratorCache<double> c1, c2;
  ASSERT_TRUE(GeneratorForward(c, p, ext, labels, ext_lengths, &want, &c1).ok());
  GeneratorConfig pc = c;
  pc.preroll = 2;
  ASSERT_TRUE(GeneratorForward(pc, p, leader, labels, kLengths, &got, &c2).ok());
  ASSERT_EQ(got.rows(), kT * kB);
  EXPECT_EQ(got, MatD(want.bottomRows(kT * kB)));  // the same arithmetic: exact
  EXPECT_NE(got, MatD(want.topRows(kT * kB)));
}

TEST(GeneratorTest, ExactBonesConfigIsValidatedAndRoundTrips) {
  GeneratorConfig c = TinyConfig();
  AddBones(&c);
  ASSERT_TRUE(c.Validate().ok());
  auto back = GeneratorConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->bone_parents, c.bone_parents);
  EXPECT_EQ(back->rest_bones, c.rest_bones);
  GeneratorConfig bad = c;
  bad.rest_bones[2] = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = c;
  bad.bone_parents = {1, 0, 1, 2};  // a cycle
  EXPECT_FALSE(bad.Validate().ok());
  bad = c;
  bad.rest_bones.pop_back();
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(GeneratorTest, GradientsCausalWithEncoderInitialState) {
  GeneratorConfig c = TinyConfig();
  c.causal = true;
  c.window = 2;
  CheckWholeModelGradients(c, "causal+init");
}

TEST(GeneratorTest, LabelChangesTheOutput) {
  GeneratorConfig c = TinyConfig();
  Rng rng(3);
  const GeneratorParams<float> p = GeneratorParams<float>::Init(c, &rng);
  const Mat leader = RandomMat(kT * kB, 12, &rng).cast<float>();
  Mat one_hot(kB, 2), mix(kB, 2), negative(kB, 2);
  one_hot << 1, 0, 1, 0;
  mix << 1, 1, 1, 1;
  negative << 1, -1, 1, -1;
  Mat y1, y2, y3;
  GeneratorCache<float> cache;
  ASSERT_TRUE(GeneratorForward(c, p, leader, one_hot, kLengths, &y1, &cache).ok());
  ASSERT_TRUE(GeneratorForward(c, p, leader, mix, kLengths, &y2, &cache).ok());
  ASSERT_TRUE(GeneratorForward(c, p, leader, negative, kLengths, &y3, &cache).ok());
  // Float outputs of O(0.1): differences below 1e-4 would mean the label is ignored.
  EXPECT_GT((y1 - y2).norm(), 1e-4);
  EXPECT_GT((y1 - y3).norm(), 1e-4);
}

TEST(GeneratorTest, RejectsBadShapes) {
  GeneratorConfig c = TinyConfig();
  Rng rng(4);
  const GeneratorParams<float> p = GeneratorParams<float>::Init(c, &rng);
  Mat y;
  GeneratorCache<float> cache;
  EXPECT_FALSE(
      GeneratorForward<float>(c, p, Mat::Zero(kT * kB, 11), Mat::Zero(kB, 2), kLengths, &y, &cache)
          .ok());
  EXPECT_FALSE(
      GeneratorForward<float>(c, p, Mat::Zero(kT * kB, 12), Mat::Zero(kB, 3), kLengths, &y, &cache)
          .ok());
  EXPECT_FALSE(
      GeneratorForward<float>(c, p, Mat::Zero(7, 12), Mat::Zero(kB, 2), kLengths, &y, &cache).ok());
}

// The stepper's frames equal the sequence forward of the same online model.
void CheckStepperMatchesSequence(int window, int lookahead, LabelPlacement label,
                                 bool bones = false, int preroll = 0) {
  GeneratorConfig c = TinyConfig();
  if (bones) AddBones(&c);
  c.preroll = preroll;
  c.causal = true;
  c.stream_hidden = 4;
  c.window = window;
  c.lookahead = lookahead;
  c.init_decoder_from_encoder = false;
  c.label = label;
  Rng rng(11);
  const GeneratorParams<float> p = GeneratorParams<float>::Init(c, &rng);
  const int T = 9;
  const std::vector<int> lengths = {9, 6};
  const Mat leader = RandomMat(T * 2, 12, &rng).cast<float>();
  Mat labels(2, 2);
  labels << 1, 0, 0.5, -1;
  Mat y;
  GeneratorCache<float> cache;
  ASSERT_TRUE(GeneratorForward(c, p, leader, labels, lengths, &y, &cache).ok());
  auto stepper = GeneratorStepper::Create(c, p);
  ASSERT_TRUE(stepper.ok()) << stepper.status();
  for (int b = 0; b < 2; ++b) {
    GeneratorState state = stepper->InitialState(labels.row(b));
    GeneratorScratch scratch;
    std::vector<Mat> frames;
    Mat f;
    for (int t = 0; t < lengths[b]; ++t) {
      const Mat row = leader.row(t * 2 + b);
      auto ready = stepper->Push(absl::MakeConstSpan(row.data(), row.size()), &state, &scratch, &f);
      ASSERT_TRUE(ready.ok()) << ready.status();
      EXPECT_EQ(*ready, t >= lookahead) << "t " << t;
      if (*ready) frames.push_back(f);
    }
    for (;;) {
      auto more = stepper->Flush(&state, &scratch, &f);
      ASSERT_TRUE(more.ok());
      if (!*more) break;
      frames.push_back(f);
    }
    ASSERT_EQ(static_cast<int>(frames.size()), lengths[b]);
    for (int t = 0; t < lengths[b]; ++t) {
      // Float rounding of two different GEMM orders over O(1) values stays well below 1e-5.
      for (int i = 0; i < 12; ++i) {
        EXPECT_NEAR(frames[t](0, i), y(t * 2 + b, i), 1e-5) << "b " << b << " t " << t;
      }
    }
  }
}

TEST(GeneratorStepperTest, MatchesSequenceCausal) {
  CheckStepperMatchesSequence(3, 0, LabelPlacement::kSixthStream);
}
TEST(GeneratorStepperTest, MatchesSequenceWithLookahead) {
  CheckStepperMatchesSequence(2, 2, LabelPlacement::kWholeBody);
}
TEST(GeneratorStepperTest, MatchesSequenceWithExactBones) {
  CheckStepperMatchesSequence(3, 1, LabelPlacement::kSixthStream, /*bones=*/true);
}
TEST(GeneratorStepperTest, MatchesSequenceWithPreroll) {
  CheckStepperMatchesSequence(3, 0, LabelPlacement::kSixthStream, /*bones=*/true, /*preroll=*/2);
  CheckStepperMatchesSequence(2, 2, LabelPlacement::kSixthStream, /*bones=*/false, /*preroll=*/3);
}
TEST(GeneratorStepperTest, MatchesSequenceWithoutLabel) {
  CheckStepperMatchesSequence(4, 1, LabelPlacement::kNone);
}

void CheckBatchOfStreams(int preroll) {
  GeneratorConfig c = TinyConfig();
  c.preroll = preroll;
  c.causal = true;
  c.stream_hidden = 4;
  c.window = 3;
  c.lookahead = 1;
  c.init_decoder_from_encoder = false;
  Rng rng(12);
  const GeneratorParams<float> p = GeneratorParams<float>::Init(c, &rng);
  const int T = 8;
  const std::vector<int> lengths = {8, 5};
  const Mat leader = RandomMat(T * 2, 12, &rng).cast<float>();
  Mat labels(2, 2);
  labels << 0, 1, 1, 1;
  Mat y;
  GeneratorCache<float> cache;
  ASSERT_TRUE(GeneratorForward(c, p, leader, labels, lengths, &y, &cache).ok());
  auto stepper = GeneratorStepper::Create(c, p);
  ASSERT_TRUE(stepper.ok());
  std::vector<GeneratorState> states = {stepper->InitialState(labels.row(0)),
                                        stepper->InitialState(labels.row(1))};
  GeneratorScratch scratch;
  std::vector<std::vector<Mat>> frames(2);
  Mat f;
  std::vector<uint8_t> ready;
  for (int t = 0; t < T; ++t) {
    // Both streams while both have frames, then stream 0 alone (stream 1 flushes).
    std::vector<GeneratorState*> active;
    Mat in(0, 12);
    for (int b = 0; b < 2; ++b) {
      if (t >= lengths[b]) continue;
      active.push_back(&states[b]);
      in.conservativeResize(in.rows() + 1, 12);
      in.bottomRows(1) = leader.row(t * 2 + b);
    }
    ASSERT_TRUE(stepper->PushBatch(in, active, &scratch, &f, &ready).ok());
    for (size_t i = 0; i < active.size(); ++i) {
      if (ready[i]) frames[active[i] == &states[0] ? 0 : 1].push_back(f.row(i));
    }
    if (t == lengths[1]) {
      Mat g;
      while (*stepper->Flush(&states[1], &scratch, &g)) frames[1].push_back(g);
    }
  }
  while (*stepper->Flush(&states[0], &scratch, &f)) frames[0].push_back(f);
  for (int b = 0; b < 2; ++b) {
    ASSERT_EQ(static_cast<int>(frames[b].size()), lengths[b]) << b;
    for (int t = 0; t < lengths[b]; ++t) {
      // As above: float rounding only.
      EXPECT_LT((frames[b][t] - y.row(t * 2 + b)).cwiseAbs().maxCoeff(), 1e-5) << b << " " << t;
    }
  }
}

TEST(GeneratorStepperTest, BatchOfStreamsMatchesSequence) {
  CheckBatchOfStreams(0);
  CheckBatchOfStreams(2);  // a fresh stream pre-rolls inside the batch
}

TEST(GeneratorStepperTest, RejectsOfflineConfig) {
  GeneratorConfig c = TinyConfig();
  Rng rng(1);
  EXPECT_FALSE(GeneratorStepper::Create(c, GeneratorParams<float>::Init(c, &rng)).ok());
}

}  // namespace
}  // namespace mixmatch::gan
