#include "model/eval/recognizer.h"

#include <vector>

#include "gtest/gtest.h"
#include "model/data/normalize.h"
#include "model/data/synthetic.h"
#include "model/eval/fid.h"

namespace mixmatch::eval {
namespace {

std::vector<MotionSequence> Synthetic(int per_class, uint64_t seed) {
  SyntheticOptions o;
  o.sequences_per_class = per_class;
  o.seed = seed;
  std::vector<MotionSequence> seqs;
  for (const MotionSequence& s : GenerateSyntheticInteractions(o)) {
    seqs.push_back(Normalize(s, NormalizationSpec{}).motion);
  }
  return seqs;
}

// Small enough to train in well under a second in Release.
RecognizerConfig TinyConfig() {
  RecognizerConfig c;
  c.class_ids = {1, 2};
  c.hidden = 8;
  c.feature_dim = 4;
  c.epochs = 30;
  c.batch_size = 8;
  c.learning_rate = 1e-2f;
  return c;
}

std::vector<int> All(const std::vector<MotionSequence>& s) {
  std::vector<int> idx(s.size());
  for (size_t i = 0; i < s.size(); ++i) idx[i] = static_cast<int>(i);
  return idx;
}

void Followers(const std::vector<MotionSequence>& seqs, std::vector<Frames>* motions,
               std::vector<int>* classes) {
  for (const MotionSequence& s : seqs) {
    motions->push_back(s.follower_frames());
    classes->push_back(s.class_id);
  }
}

// The small training set of the option tests, with its followers.
struct SmallSet {
  std::vector<MotionSequence> train = Synthetic(6, 2);
  std::vector<Frames> motions;
  std::vector<int> classes;
  SmallSet() { Followers(train, &motions, &classes); }
};

TEST(RecognizerTest, LearnsTheSyntheticClassesAndGeneralises) {
  const std::vector<MotionSequence> train = Synthetic(12, 1);
  RecognizerTrainStats stats;
  auto r = Recognizer::Train(TinyConfig(), train, All(train), &stats);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(stats.epoch_loss.size(), 30u);
  EXPECT_LT(stats.epoch_loss.back(), 0.5 * stats.epoch_loss.front());
  EXPECT_GE(stats.train_accuracy, 0.95);
  // Held-out sequences from another seed. The classes differ in the follower's gross motion
  // (stepping back vs raising an arm), so a trained recognizer separates them nearly always.
  const std::vector<MotionSequence> test = Synthetic(10, 99);
  std::vector<Frames> motions;
  std::vector<int> classes;
  Followers(test, &motions, &classes);
  auto acc = RecognitionAccuracy(*r, motions, classes);
  ASSERT_TRUE(acc.ok());
  EXPECT_GE(acc->mean_all, 0.9);
  // Its features separate the classes: FID between the classes far above FID between two
  // halves of one class.
  auto out = r->Run(motions);
  ASSERT_TRUE(out.ok());
  EXPECT_EQ(out->features.rows(), 20);
  EXPECT_EQ(out->features.cols(), 4);
  // Tolerance: a float32 softmax of 2 classes sums to 1 within a few ulps
  for (int i = 0; i < 20; ++i) EXPECT_NEAR(out->probs.row(i).sum(), 1.0, 1e-5);
  std::vector<int> c1, c2;
  for (int i = 0; i < 20; ++i) (classes[i] == 1 ? c1 : c2).push_back(i);
  nn::MatD f1(c1.size(), 4), f2(c2.size(), 4), h1(5, 4), h2(5, 4);
  for (size_t i = 0; i < c1.size(); ++i) f1.row(i) = out->features.row(c1[i]);
  for (size_t i = 0; i < c2.size(); ++i) f2.row(i) = out->features.row(c2[i]);
  h1 = f1.topRows(5);
  h2 = f1.bottomRows(5);
  auto between = Fid(f1, f2);
  auto within = Fid(h1, h2);
  ASSERT_TRUE(between.ok() && within.ok());
  EXPECT_GT(*between, 5 * *within);
}

TEST(RecognizerTest, DeterministicAndCheckpointRoundTrip) {
  const std::vector<MotionSequence> train = Synthetic(6, 2);
  RecognizerConfig c = TinyConfig();
  c.epochs = 3;
  auto a = Recognizer::Train(c, train, All(train));
  auto b = Recognizer::Train(c, train, All(train));
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<Frames> motions;
  std::vector<int> classes;
  Followers(train, &motions, &classes);
  auto fa = a->Run(motions);
  auto fb = b->Run(motions);
  ASSERT_TRUE(fa.ok() && fb.ok());
  EXPECT_EQ(fa->features, fb->features);  // bit-identical

  auto bytes = nn::EncodeSafetensors(a->ToCheckpoint(), nn::DType::kF32);
  ASSERT_TRUE(bytes.ok());
  auto ckpt = nn::DecodeSafetensors(*bytes);
  ASSERT_TRUE(ckpt.ok());
  EXPECT_EQ(ckpt->metadata.at("kind"), "recognizer");
  auto loaded = Recognizer::FromCheckpoint(*ckpt);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->config().ToJson().Dump(), c.ToJson().Dump());
  auto fl = loaded->Run(motions);
  ASSERT_TRUE(fl.ok());
  EXPECT_EQ(fl->features, fa->features);  // F32 storage is exact
  EXPECT_EQ(fl->predicted, fa->predicted);

  // Not a recognizer, or a tensor missing.
  nn::Checkpoint other = *ckpt;
  other.metadata["kind"] = "generator";
  EXPECT_FALSE(Recognizer::FromCheckpoint(other).ok());
  nn::Checkpoint missing = *ckpt;
  missing.tensors.pop_back();
  EXPECT_FALSE(Recognizer::FromCheckpoint(missing).ok());
}

TEST(RecognizerTest, AugmentationIsSeededAndStored) {
  const SmallSet d;
  const std::vector<MotionSequence>& train = d.train;
  const std::vector<Frames>& motions = d.motions;
  RecognizerConfig c = TinyConfig();
  c.epochs = 3;
  auto plain = Recognizer::Train(c, train, All(train));
  c.augment_yaw_degrees = 30;
  c.augment_scale = 0.1;
  auto a = Recognizer::Train(c, train, All(train));
  auto b = Recognizer::Train(c, train, All(train));
  ASSERT_TRUE(plain.ok() && a.ok() && b.ok());
  auto fp = plain->Run(motions), fa = a->Run(motions), fb = b->Run(motions);
  ASSERT_TRUE(fp.ok() && fa.ok() && fb.ok());
  EXPECT_EQ(fa->features, fb->features);  // the draws come from the seed
  EXPECT_NE(fa->features, fp->features);  // and change what is learnt
  // The scale alone changes it too (the yaw is not the only draw).
  c.augment_yaw_degrees = 0;
  auto s = Recognizer::Train(c, train, All(train));
  ASSERT_TRUE(s.ok());
  auto fs = s->Run(motions);
  ASSERT_TRUE(fs.ok());
  EXPECT_NE(fs->features, fp->features);
  EXPECT_NE(fs->features, fa->features);
  // Stored in the config (and so in the checkpoint); refused out of range.
  c.augment_yaw_degrees = 30;
  auto back = RecognizerConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->augment_yaw_degrees, 30);
  EXPECT_FLOAT_EQ(back->augment_scale, 0.1);
  EXPECT_EQ(a->config().ToJson().Dump(), c.ToJson().Dump());
  for (auto [yaw, scale] : {std::pair{181.0, 0.0}, {-1.0, 0.0}, {0.0, 1.0}, {0.0, -0.1}}) {
    RecognizerConfig bad = TinyConfig();
    bad.augment_yaw_degrees = yaw;
    bad.augment_scale = scale;
    EXPECT_FALSE(bad.Validate().ok()) << yaw << " " << scale;
  }
}

// Velocity channels: each frame's step from the one before follows its pose (zero at frame 0).
// The stored standardisation shows it: its second half is the mean of those steps, computed
// here independently; the checkpoint round trip keeps the option and the outputs.
TEST(RecognizerTest, VelocityChannelsFollowThePoses) {
  const SmallSet d;
  const std::vector<MotionSequence>& train = d.train;
  const std::vector<Frames>& motions = d.motions;
  RecognizerConfig c = TinyConfig();
  c.epochs = 3;
  auto plain = Recognizer::Train(c, train, All(train));
  c.velocity = true;
  auto v = Recognizer::Train(c, train, All(train));
  ASSERT_TRUE(plain.ok() && v.ok()) << v.status();
  const int C = static_cast<int>(motions[0].cols());
  EXPECT_EQ(c.input_channels(), 2 * C);
  const nn::Checkpoint ckpt = v->ToCheckpoint();
  const nn::Mat* mean = ckpt.Find("input/mean");
  ASSERT_NE(mean, nullptr);
  ASSERT_EQ(mean->cols(), 2 * C);
  Eigen::RowVectorXd pose_sum = Eigen::RowVectorXd::Zero(C), step_sum = pose_sum;
  int64_t frames = 0;
  for (const Frames& m : motions) {
    for (int t = 0; t < m.rows(); ++t) {
      pose_sum += m.row(t).cast<double>();
      if (t > 0) step_sum += (m.row(t) - m.row(t - 1)).cast<double>();
    }
    frames += m.rows();
  }
  for (int k = 0; k < C; ++k) {
    EXPECT_NEAR((*mean)(0, k), pose_sum(k) / frames, 1e-4) << k;
    EXPECT_NEAR((*mean)(0, C + k), step_sum(k) / frames, 1e-5) << k;
  }
  auto fp = plain->Run(motions), fv = v->Run(motions);
  ASSERT_TRUE(fp.ok() && fv.ok());
  EXPECT_NE(fv->features, fp->features);
  auto loaded = Recognizer::FromCheckpoint(ckpt);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_TRUE(loaded->config().velocity);
  auto fl = loaded->Run(motions);
  ASSERT_TRUE(fl.ok());
  EXPECT_EQ(fl->features, fv->features);
  // The same tensors under a config without velocity do not fit.
  nn::Checkpoint wrong = ckpt;
  RecognizerConfig off = c;
  off.velocity = false;
  wrong.metadata["config"] = off.ToJson().Dump();
  EXPECT_FALSE(Recognizer::FromCheckpoint(wrong).ok());
  // Poses of the pose width are what Run takes, with or without velocity.
  EXPECT_FALSE(v->Run({Frames::Zero(3, 2 * C)}).ok());
}

TEST(RecognizerTest, Errors) {
  const std::vector<MotionSequence> train = Synthetic(2, 3);
  RecognizerConfig c = TinyConfig();
  c.epochs = 1;
  c.class_ids = {7, 8};  // no such sequences
  EXPECT_FALSE(Recognizer::Train(c, train, All(train)).ok());
  c.class_ids = {1};
  EXPECT_FALSE(Recognizer::Train(c, train, All(train)).ok());
  c = TinyConfig();
  c.epochs = 1;
  auto r = Recognizer::Train(c, train, All(train));
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->Run({Frames::Zero(3, 6)}).ok());
  EXPECT_FALSE(r->Run({Frames::Zero(0, 45)}).ok());
  auto j = RecognizerConfig::FromJson(*Json::Parse(R"({"hidden": 3, "bogus": 1})"));
  EXPECT_FALSE(j.ok());
}

}  // namespace
}  // namespace mixmatch::eval
