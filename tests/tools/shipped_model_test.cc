// The shipped models (models/sbu-online/1, raw units; /2: metres, robust heading; /3: metres,
// heading axis (facing the follower); /4: /3's geometry trained with the mix term; /5: /4 with
// the origin at the follower's start; /6, the default: /5 with that origin lagging behind the
// leader; /2 on with exact bones and pre-roll): each
// loads as the server loads it, reproduces the validation AFD of its card, streams, and answers mix
// and negative labels differently from one-hot ones.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/eval/pose_metrics.h"
#include "model/gan/generator.h"
#include "model/gan/generator_stepper.h"
#include "model/gan/trainer.h"
#include "model/nn/checkpoint.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tools/train/geometry.h"

namespace mixmatch::gan {
namespace {

std::string Dir(const std::string& version) {
  return std::string(MIXMATCH_SOURCE_DIR) + "/models/sbu-online/" + version;
}

// The card's AFD was measured by `mixmatch-train export` with the same float16 weights and the
// same code path, so on the machine that wrote it the figures agree to float rounding. Another
// CPU (other SIMD width, other FMA contraction in Eigen's kernels) changes float sums at the
// 1e-6 relative level; 1e-3 relative leaves room for that and still catches any real change
// (another checkpoint, split or normalisation moves AFD by far more than 0.1%).
constexpr double kRelTol = 1e-3;

struct Shipped {
  TrainConfig config;
  GeneratorParams<float> g;
  Json card;
};

Shipped Load(const std::string& version) {
  Shipped s;
  auto loaded = serving::ReadGenerator(Dir(version) + "/model.safetensors");
  EXPECT_TRUE(loaded.ok()) << loaded.status();
  if (!loaded.ok()) return s;
  s.config = loaded->config;
  s.g = std::move(loaded->params);
  auto text = ReadFileToString(Dir(version) + "/card.json");
  EXPECT_TRUE(text.ok()) << text.status();
  auto j = Json::Parse(text.ok() ? *text : "{}");
  EXPECT_TRUE(j.ok());
  if (j.ok()) s.card = *j;
  return s;
}

// The sequences in the model's geometry (tools/train/geometry.h), as export measured them.
tools::ModelData SbuSequences(const TrainConfig& config) {
  auto geo = tools::LoadModelData(::mixmatch::testing::SbuDir(), config);
  EXPECT_TRUE(geo.ok()) << geo.status();
  return geo.ok() ? *std::move(geo) : tools::ModelData();
}

class ShippedModelTest : public ::testing::TestWithParam<std::string> {};

double Num(const Json& j, const std::string& key) {
  const Json* v = j.find(key);
  return v != nullptr && v->is_number() ? v->as_number() : std::nan("");
}

TEST_P(ShippedModelTest, IsSmallFloat16AndOnline) {
  const std::string path = Dir(GetParam()) + "/model.safetensors";
  ASSERT_TRUE(std::filesystem::exists(path));
  EXPECT_LT(std::filesystem::file_size(path), 8u << 20);  // float16: about 5 MB
  auto bytes = ReadFileToString(path);
  ASSERT_TRUE(bytes.ok());
  EXPECT_NE(bytes->substr(0, 4096).find("\"F16\""), std::string::npos);
  EXPECT_EQ(bytes->substr(0, 4096).find("\"F32\""), std::string::npos);
  Shipped s = Load(GetParam());
  EXPECT_TRUE(s.config.generator.causal);
  EXPECT_GT(s.config.generator.window, 0);
  EXPECT_EQ(s.config.class_ids, (std::vector<int>{3, 4, 5, 6, 7, 8}));
  // The server streams it through the stepper.
  EXPECT_TRUE(GeneratorStepper::Create(s.config.generator, s.g).ok());
}

TEST_P(ShippedModelTest, ReproducesTheCardsValidationAfd) {
  MIXMATCH_REQUIRE_SBU();
  Shipped s = Load(GetParam());
  const tools::ModelData geo = SbuSequences(s.config);
  const std::vector<MotionSequence>& seqs = geo.seqs;
  std::map<std::string, int> by_id;
  for (size_t i = 0; i < seqs.size(); ++i) by_id[seqs[i].id] = static_cast<int>(i);
  const Json* data = s.card.find("data");
  ASSERT_NE(data, nullptr);
  const Json* ids = data->find("validation_sequences");
  ASSERT_NE(ids, nullptr);
  std::vector<int> val;
  for (const Json& id : ids->items()) {
    ASSERT_TRUE(by_id.count(id.as_string())) << id.as_string();
    val.push_back(by_id[id.as_string()]);
  }
  ASSERT_FALSE(val.empty());
  // Validation is held out: no validation sequence shares its subject with training, so every
  // validation id names the held-out subject.
  const int subject = static_cast<int>(Num(*data, "validation_subject"));
  for (int i : val) {
    const std::string& id = seqs[i].id;
    const std::string sub = absl::StrFormat("s%02d", subject);
    EXPECT_TRUE(id.substr(0, 3) == sub || id.substr(3, 3) == sub) << id;
  }
  auto ev = tools::PaperAfd(s.config, s.g, geo, val);
  ASSERT_TRUE(ev.ok()) << ev.status();
  const Json* afd = s.card.find("validation_afd");
  ASSERT_NE(afd, nullptr);
  const Json* names = s.card.find("class_names");
  ASSERT_NE(names, nullptr);
  ASSERT_EQ(names->items().size(), ev->afd.size());
  for (size_t k = 0; k < ev->afd.size(); ++k) {
    const double want = Num(*afd, names->items()[k].as_string());
    EXPECT_NEAR(ev->afd[k], want, kRelTol * want) << names->items()[k].as_string();
  }
  // Tolerance: kRelTol: see its definition
  EXPECT_NEAR(ev->mean_afd, Num(*afd, "mean"), kRelTol * Num(*afd, "mean"));
}

TEST_P(ShippedModelTest, MixAndNegativeLabelsDifferFromOneHot) {
  MIXMATCH_REQUIRE_SBU();
  Shipped s = Load(GetParam());
  const tools::ModelData geo = SbuSequences(s.config);
  const std::vector<MotionSequence>& seqs = geo.seqs;
  const Json* ex = s.card.find("examples");
  ASSERT_NE(ex, nullptr);
  const Json* seq = ex->find("sequence");
  ASSERT_NE(seq, nullptr);
  const MotionSequence* m = nullptr;
  int mi = -1;
  for (size_t i = 0; i < seqs.size(); ++i) {
    if (seqs[i].id == seq->as_string()) {
      m = &seqs[i];
      mi = static_cast<int>(i);
    }
  }
  ASSERT_NE(m, nullptr);
  const int shake = s.config.LabelIndex(5), hug = s.config.LabelIndex(6);
  auto run = [&](float a, float b) {
    Mat l = Mat::Zero(1, static_cast<int>(s.config.class_ids.size()));
    l(0, shake) = a;
    l(0, hug) = b;
    Mat x = m->leader_frames(), y;
    GeneratorCache<float> cache;
    const std::vector<int> lengths = {static_cast<int>(x.rows())};
    EXPECT_TRUE(GeneratorForward(s.config.generator, s.g, x, l, lengths, &y, &cache).ok());
    if (geo.reference.empty()) return y;  // the paper's frame already
    return Mat(
        eval::MetricNormalizedToReferenceRaw(y, geo.transforms[mi], geo.reference_transforms[mi]));
  };
  auto dist = [](const Mat& a, const Mat& b) {
    return (a - b).cast<double>().squaredNorm() / static_cast<double>(a.rows());
  };
  const Mat shake1 = run(1, 0), hug1 = run(0, 1), mix = run(1, 1), neg = run(1, -1);
  // Differences in AFD units; the card shows them at 0.06..1.6, real label effects. A
  // label that were ignored would give exactly 0 here.
  EXPECT_GT(dist(mix, shake1), 0.01);
  EXPECT_GT(dist(mix, hug1), 0.01);
  EXPECT_GT(dist(neg, shake1), 0.01);
  // The negated hug moves the reaction further from the hug than the plain shake is.
  EXPECT_GT(dist(neg, hug1), dist(shake1, hug1));
  // And the card's summary is what this model produces.
  const Json* mj = ex->find("mix");
  const Json* nj = ex->find("negative");
  ASSERT_TRUE(mj != nullptr && nj != nullptr);
  const double want_mix = Num(*mj, "distance_to_one_hot_shake");
  const double want_neg = Num(*nj, "distance_to_one_hot_hug");
  // Tolerance: kRelTol as above; + 1e-6 for values near 0
  EXPECT_NEAR(dist(mix, shake1), want_mix, kRelTol * want_mix + 1e-6);
  // Tolerance: kRelTol as above; + 1e-6 for values near 0
  EXPECT_NEAR(dist(neg, hug1), want_neg, kRelTol * want_neg + 1e-6);
}

INSTANTIATE_TEST_SUITE_P(Versions, ShippedModelTest,
                         ::testing::Values("1", "2", "3", "4", "5", "6"));

// Version 5 has its origin at the follower's start: its followers begin where the recorded
// follower stood (the position a request sends), within 10 cm for 9 in 10 sequences and much
// closer than version 4's, which only knows the direction; the card's figures are what the
// model gives.
TEST(ShippedModel, OriginAtTheFollowersStartBeginsThere) {
  MIXMATCH_REQUIRE_SBU();
  double p90[2] = {0, 0};
  const char* versions[2] = {"4", "5"};
  for (int v = 0; v < 2; ++v) {
    Shipped s = Load(versions[v]);
    const tools::ModelData geo = SbuSequences(s.config);
    std::vector<int> all(geo.seqs.size());
    for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
    auto q = tools::MeasureMotion(s.config, s.g, geo, all);
    ASSERT_TRUE(q.ok()) << q.status();
    ASSERT_EQ(q->start_error.n, 197);
    p90[v] = q->start_error.p90;
    const Json* motion = s.card.find("motion_all");
    const Json* want = motion != nullptr ? motion->find("start_position_error") : nullptr;
    if (want != nullptr) {  // cards exported before the figure existed have none
      // Tolerance: kRelTol, see its definition
      EXPECT_NEAR(q->start_error.median, Num(*want, "median_m"), kRelTol * Num(*want, "median_m"));
    }
  }
  EXPECT_EQ(Load("5").config.origin, "follower_start");
  EXPECT_LT(p90[1], 0.10) << "version 5, metres";
  EXPECT_LT(p90[1], 0.5 * p90[0]) << "version 5 against version 4";
}

// Version 6's origin follows the leader with a lag (30 frames), so the leader's own steps are in
// its input: on the same validation subject it beats version 5, whose origin moves with the
// leader's root in every frame, and it still starts where the follower stands.
TEST(ShippedModel, LaggedOriginBeatsTheOriginAtEachFrame) {
  MIXMATCH_REQUIRE_SBU();
  double mean[2] = {0, 0};
  const char* versions[2] = {"5", "6"};
  for (int v = 0; v < 2; ++v) {
    Shipped s = Load(versions[v]);
    const tools::ModelData geo = SbuSequences(s.config);
    std::vector<int> val;
    for (size_t i = 0; i < geo.seqs.size(); ++i) {
      if (geo.seqs[i].subject_a == 1 || geo.seqs[i].subject_b == 1)
        val.push_back(static_cast<int>(i));
    }
    ASSERT_EQ(val.size(), 50u);
    auto ev = tools::PaperAfd(s.config, s.g, geo, val);
    ASSERT_TRUE(ev.ok()) << ev.status();
    mean[v] = ev->mean_afd;
    if (v == 1) {
      EXPECT_EQ(s.config.origin_lag_frames, 30);
      std::vector<int> all(geo.seqs.size());
      for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
      auto q = tools::MeasureMotion(s.config, s.g, geo, all);
      ASSERT_TRUE(q.ok()) << q.status();
      EXPECT_LT(q->start_error.p90, 0.10) << "version 6, metres";
    }
  }
  EXPECT_LT(mean[1], 0.95 * mean[0]) << "version 6 against version 5";
}

}  // namespace
}  // namespace mixmatch::gan
