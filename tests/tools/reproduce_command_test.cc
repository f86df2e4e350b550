// `mixmatch-train reproduce` at a small budget on real SBU folds (tiny networks, a few epochs):
// the report's structure and sanity, resumption, and usage errors.
#include "tools/train/reproduce_command.h"

#include <filesystem>
#include <sstream>

#include "gtest/gtest.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

using testing::SbuDir;
using testing::TempDir;
using tools::RunReproduceCommand;

std::vector<std::string> SmallRun(const std::string& out) {
  return {"--sbu", SbuDir(),           "--out", out,       "--folds", "1,2",      "--epochs",
          "4",     "--validate-every", "2",     "--sizes", "tiny",    "--commit", "test"};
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
       {"report.md", "results.json", "afd_per_class.svg", "ablations.svg", "curves.svg"}) {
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
  // Trained beats untrained; the paper protocol (min over checkpoints on the test fold) is
  // never worse than the honest choice.
  const double full = Get(Get(variants, "full"), "honest_mean").as_number();
  const double untrained = Get(Get(variants, "untrained"), "honest_mean").as_number();
  EXPECT_LT(full, untrained);
  const Json& paper_afd = Get(Get(variants, "full"), "paper_protocol_afd");
  const Json& honest_afd = Get(Get(variants, "full"), "honest_afd");
  for (int k = 0; k < 6; ++k) {
    EXPECT_LE(paper_afd.items()[k].as_number(), honest_afd.items()[k].as_number() + 1e-12) << k;
  }
  // The report: both tables with the paper's rows beside ours, both protocols labelled.
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  for (const char* s :
       {"## Table 1", "## Table 4", "paper OURS", "paper [MSHL22]", "paper NN",
        "OURS (offline) [honest]", "[paper protocol]", "NN baseline", "[MSHL22] baseline [honest]",
        "online (server) [honest]", "OURS w/o L_b [honest]", "Commit: test", "## Targets"}) {
    EXPECT_NE(report->find(s), std::string::npos) << s;
  }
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
  std::filesystem::remove_all(out);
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
