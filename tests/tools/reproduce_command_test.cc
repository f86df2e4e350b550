// `mixmatch-train reproduce` at a small budget on real SBU folds (tiny networks, a few epochs):
// the report's structure and sanity, resumption, and usage errors.
#include "tools/train/reproduce_command.h"

#include <filesystem>
#include <sstream>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tools/train/evaluate_command.h"

namespace mixmatch {
namespace {

using testing::SbuDir;
using testing::TempDir;
using tools::RunReproduceCommand;

std::vector<std::string> SmallRun(const std::string& out) {
  return {"--sbu", SbuDir(),           "--out", out,       "--folds", "1,2",      "--epochs",
          "3",     "--validate-every", "1",     "--sizes", "tiny",    "--commit", "test"};
}

const Json& Get(const Json& j, const std::string& key) {
  const Json* v = j.find(key);
  EXPECT_NE(v, nullptr) << key;
  static const Json kNull;
  return v == nullptr ? kNull : *v;
}

TEST(ReproduceCommand, SmallBudgetRunWritesASaneReportAndResumes) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("reproduce");
  std::ostringstream o, e;
  ASSERT_EQ(RunReproduceCommand(SmallRun(out), o, e), 0) << e.str() << o.str();
  for (const char* f :
       {"report.md", "results.json", "afd_per_class.svg", "ablations.svg", "curves.svg",
        "mix_scale.svg", "recognizer.safetensors", "tsne_full.svg", "tsne_men2022.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  auto text = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(text.ok());
  auto results = Json::Parse(*text);
  ASSERT_TRUE(results.ok()) << results.status();
  const Json& variants = Get(*results, "variants");
  for (const std::string& v : tools::ReproduceVariants()) {
    const Json& var = Get(variants, v);
    const Json& mean = Get(var, "honest_mean");
    ASSERT_TRUE(mean.is_number()) << v;
    EXPECT_GT(mean.as_number(), 0) << v;
    EXPECT_EQ(Get(var, "runs").items().size(), 2u) << v;  // both folds
    EXPECT_EQ(Get(var, "honest_afd").items().size(), 6u) << v;
  }
  // Trained beats untrained; in every run the test-selected checkpoint (the lowest mean test
  // AFD over the run's checkpoints, the honest one among them) is never worse on that mean.
  const double full = Get(Get(variants, "full"), "honest_mean").as_number();
  const double untrained = Get(Get(variants, "untrained"), "honest_mean").as_number();
  EXPECT_LT(full, untrained);
  for (const Json& run : Get(Get(variants, "full"), "runs").items()) {
    const Json& afd = Get(Get(run, "paper"), "afd");
    ASSERT_EQ(afd.items().size(), 6u);
    double mean = 0;
    for (const Json& a : afd.items()) mean += a.as_number() / 6;
    EXPECT_LE(mean, Get(Get(run, "honest"), "mean").as_number() * (1 + 1e-8));  // JSON digits
  }
  // The report: both tables with the paper's rows beside ours, both protocols labelled.
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  for (const char* s : {"## Table 1",
                        "## Table 4",
                        "paper OURS",
                        "paper [MSHL22]",
                        "paper NN",
                        "OURS (offline) [honest]",
                        "[test-selected]",
                        "NN baseline",
                        "[MSHL22] baseline [honest]",
                        "online (server) [honest]",
                        "OURS w/o L_b [honest]",
                        "Commit: test",
                        "## Targets",
                        "## Table 2",
                        "OURS (offline) FID [honest]",
                        "[MSHL22] baseline FID [honest]",
                        "## Interaction Mix",
                        "| shaking_hands + hugging |",
                        "| kicking - pushing |",
                        "| 1.50 |",
                        "## Embedding space",
                        "## Table 6",
                        "## Beyond the paper: motion quality",
                        "| real followers | - | - |",
                        "ours Augmented (paper's protocol) |",
                        "## Motion: best, median and worst test sequence per class",
                        "](strips/kicking-best.png)",
                        "](strips/punching-worst.png)"}) {
    EXPECT_NE(report->find(s), std::string::npos) << s;
  }
  // The strips the report shows exist, one per class and rank (each class has >= 3 test
  // sequences over the two folds).
  for (const char* c :
       {"kicking", "pushing", "shaking_hands", "hugging", "exchanging", "punching"}) {
    for (const char* r : {"best", "median", "worst"}) {
      EXPECT_TRUE(std::filesystem::exists(out + "/strips/" + c + "-" + r + ".png")) << c << r;
    }
  }
  // The studies' numbers: FID of both models, 15 pairs x (mix, avoid), 5 scales; probabilities
  // sum to one.
  const Json& fid = Get(*results, "fid");
  for (const char* v : {"full", "online", "men2022"}) {
    const Json& f = Get(Get(fid, v), "fid");
    ASSERT_EQ(f.items().size(), 6u) << v;
    for (const Json& x : f.items()) EXPECT_TRUE(x.is_null() || x.as_number() >= 0) << v;
    EXPECT_TRUE(Get(Get(fid, v), "fid_all").as_number() >= 0) << v;
    EXPECT_GT(Get(Get(fid, v), "mpjpe_mm").as_number(), 0) << v;
    EXPECT_GT(Get(Get(fid, v), "diversity").as_number(), 0) << v;
    const Json& phys = Get(Get(fid, v), "physical");
    EXPECT_GT(Get(phys, "bone_length_error_mm").as_number(), 0) << v;
    const double share = Get(phys, "interpenetration_frame_share").as_number();
    EXPECT_TRUE(share >= 0 && share <= 1) << v;
    // The real followers against their own mean bone lengths: Kinect's noise, millimetres.
    const double real_bone =
        Get(Get(Get(fid, v), "real_physical"), "bone_length_error_mm").as_number();
    EXPECT_GT(real_bone, 0.5) << v;
    EXPECT_LT(real_bone, 30) << v;
  }
  const Json& mix = Get(*results, "interaction_mix");
  ASSERT_EQ(Get(mix, "mixes").items().size(), 30u);
  double sum = 0;
  for (const Json& p : Get(Get(mix, "mixes").items()[0], "probabilities").items()) {
    sum += p.as_number();
  }
  // Tolerance: float32 softmax probabilities (JSON keeps nine digits): they sum to 1 within a
  // few float32 ulps of six terms, ~1e-6
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_EQ(Get(mix, "scales").items().size(), 5u);
  const Json& aug = Get(*results, "augmentation");
  EXPECT_EQ(Get(aug, "train_augmented").as_number(), Get(aug, "train_original").as_number() + 150);
  EXPECT_EQ(Get(aug, "test_augmented").as_number(), Get(aug, "test_original").as_number() + 150);
  EXPECT_EQ(Get(aug, "train_original").as_number() + Get(aug, "test_original").as_number(), 197);
  for (const char* k : {"original_all", "augmented_all", "augmented_train_real_test_all"}) {
    const double v = Get(aug, k).as_number();
    EXPECT_TRUE(v >= 0 && v <= 1) << k;
  }
  const Json& emb = Get(Get(*results, "embedding"), "full");
  EXPECT_GT(Get(emb, "points").as_number(), 100);
  EXPECT_GT(Get(emb, "purity_embedding").as_number(), 0);
  auto svg = ReadFileToString(out + "/afd_per_class.svg");
  ASSERT_TRUE(svg.ok());
  EXPECT_EQ(svg->rfind("<svg", 0), 0u);
  EXPECT_NE(svg->find("<rect x="), std::string::npos);

  // Rerunning skips every finished run and writes the same numbers; a run whose result is
  // removed is trained again (deterministically) to the same result.
  const std::string run = out + "/runs/no_bone/fold2/result.json";
  auto before = ReadFileToString(run);
  ASSERT_TRUE(before.ok());
  std::filesystem::remove(run);
  std::ostringstream o2, e2;
  ASSERT_EQ(RunReproduceCommand(SmallRun(out), o2, e2), 0) << e2.str();
  EXPECT_NE(o2.str().find("done before"), std::string::npos);
  auto after = ReadFileToString(run);
  ASSERT_TRUE(after.ok());
  auto jb = Json::Parse(*before), ja = Json::Parse(*after);
  ASSERT_TRUE(jb.ok() && ja.ok());
  EXPECT_EQ(Get(Get(*jb, "honest"), "afd").Dump(), Get(Get(*ja, "honest"), "afd").Dump());

  // A run of fewer variants reports the other runs found in the directory too; ablations on
  // fewer folds than the full model get the full model's row over their folds beside them.
  for (const std::string& v : tools::ReproduceVariants()) {
    if (v.rfind("no_", 0) == 0) std::filesystem::remove_all(out + "/runs/" + v + "/fold2");
  }
  std::ostringstream o3, e3;
  ASSERT_EQ(RunReproduceCommand(
                {"--sbu", SbuDir(), "--out", out, "--folds", "1,2", "--variants", "full,nn",
                 "--epochs", "3", "--validate-every", "1", "--sizes", "tiny", "--no-studies"},
                o3, e3),
            0)
      << e3.str();
  EXPECT_NE(o3.str().find(absl::StrFormat("%-22s from an earlier run", "no_bone fold 1")),
            std::string::npos)
      << o3.str();
  auto report3 = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report3.ok());
  EXPECT_NE(report3->find("| OURS (offline) [honest], the ablations' folds |"), std::string::npos);
  EXPECT_NE(report3->find("online (server) [honest]"), std::string::npos);
  auto results3 = Json::Parse(*ReadFileToString(out + "/results.json"));
  ASSERT_TRUE(results3.ok());
  const Json& variants3 = Get(*results3, "variants");
  EXPECT_EQ(Get(Get(variants3, "no_bone"), "runs").items().size(), 1u);
  EXPECT_EQ(Get(Get(variants3, "online"), "runs").items().size(), 2u);
  EXPECT_EQ(Get(Get(variants3, "full"), "runs").items().size(), 2u);
  std::filesystem::remove_all(out);
}

// GenerateFollowers with an explicit label: the one-hot of a sequence's class reproduces the
// default; a mix differs; a label of the wrong shape is an error.
TEST(ReproduceCommand, GenerateFollowersWithAnExplicitLabel) {
  MIXMATCH_REQUIRE_SBU();
  auto data = tools::LoadEvalData(SbuDir(), false, 1, {3, 4, 5, 6, 7, 8});
  ASSERT_TRUE(data.ok()) << data.status();
  gan::TrainConfig c;
  c.generator.stream_hidden = 4;
  c.generator.stream_dense_extra = 4;
  c.discriminator.hidden = 4;
  c.discriminator.layers = 1;
  auto t = gan::Trainer::Create(c);
  ASSERT_TRUE(t.ok());
  std::vector<int> idx;  // two test sequences of one class
  int cls = -1;
  for (int i : data->split.test) {
    if (cls < 0) cls = data->seqs[i].class_id;
    if (data->seqs[i].class_id == cls && idx.size() < 2) idx.push_back(i);
  }
  ASSERT_EQ(idx.size(), 2u);
  auto def = gan::GenerateFollowers(c, (*t)->generator(), data->seqs, idx);
  nn::Mat onehot = nn::Mat::Zero(1, 6);
  onehot(0, c.LabelIndex(cls)) = 1;
  auto same = gan::GenerateFollowers(c, (*t)->generator(), data->seqs, idx, &onehot);
  nn::Mat mixed = onehot;
  mixed(0, (c.LabelIndex(cls) + 1) % 6) = 1;
  auto mix = gan::GenerateFollowers(c, (*t)->generator(), data->seqs, idx, &mixed);
  ASSERT_TRUE(def.ok() && same.ok() && mix.ok());
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ((*def)[i], (*same)[i]);
    EXPECT_GT(((*def)[i] - (*mix)[i]).cwiseAbs().maxCoeff(), 1e-6);
  }
  nn::Mat wrong = nn::Mat::Zero(1, 5);
  EXPECT_FALSE(gan::GenerateFollowers(c, (*t)->generator(), data->seqs, idx, &wrong).ok());
}

TEST(ReproduceCommand, UsageErrors) {
  std::ostringstream o, e;
  EXPECT_EQ(RunReproduceCommand({"--out", "/tmp/x"}, o, e), 2);
  EXPECT_EQ(RunReproduceCommand({"--sbu", "x", "--out", "y", "--folds", "9"}, o, e), 2);
  EXPECT_EQ(RunReproduceCommand({"--sbu", "x", "--out", "y", "--variants", "full,nope"}, o, e), 2);
  EXPECT_NE(e.str().find("unknown variant 'nope'"), std::string::npos);
  EXPECT_EQ(RunReproduceCommand({"--sbu", "x", "--out", "y", "--sizes", "huge"}, o, e), 2);
  EXPECT_EQ(RunReproduceCommand({"--help"}, o, e), 0);
}

TEST(ReproduceCommand, VariantsChangeWhatTheyShould) {
  gan::TrainConfig base;
  auto online = tools::VariantConfig(base, "online", 8, 2);
  ASSERT_TRUE(online.ok()) << online.status();
  EXPECT_TRUE(online->generator.causal);
  EXPECT_EQ(online->generator.window, 8);
  EXPECT_EQ(online->generator.lookahead, 2);
  EXPECT_EQ(online->generator.encoder_dim(), base.generator.encoder_dim());
  auto men = tools::VariantConfig(base, "men2022", 8, 0);
  ASSERT_TRUE(men.ok());
  EXPECT_EQ(men->generator.label, gan::LabelPlacement::kNone);
  EXPECT_TRUE(men->discriminator.binary_head);
  auto nod = tools::VariantConfig(base, "no_d", 8, 0);
  ASSERT_TRUE(nod.ok());
  EXPECT_FALSE(nod->loss.use_discriminator);
  EXPECT_FALSE(tools::VariantConfig(base, "nn", 8, 0).ok());
  EXPECT_FALSE(tools::VariantConfig(base, "bogus", 8, 0).ok());
}

}  // namespace
}  // namespace mixmatch
