// `mixmatch-train protocol` at a small budget on a real SBU fold (tiny networks, a few epochs):
// both protocols from the same runs, the budget from the inner runs only, the weight average
// and the trained weights read from the same runs, resumption, and usage errors; and the two
// statistics it rests on.
#include "tools/train/protocol_command.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "model/data/normalize.h"
#include "model/data/synthetic.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/data/test_paths.h"
#include "tools/train/protocol_studies.h"

namespace mixmatch {
namespace {

using testing::SbuDir;
using testing::TempDir;
using tools::ChooseBudget;
using tools::FollowerFromLeaderRoot;
using tools::MeanWithCi;
using tools::RunProtocolCommand;

const Json& Get(const Json& j, const std::string& key) {
  const Json* v = j.find(key);
  EXPECT_NE(v, nullptr) << key;
  static const Json kNull;
  return v == nullptr ? kNull : *v;
}

std::vector<std::string> SmallRun(const std::string& out) {
  return {"--sbu",   SbuDir(),      "--out",         out,          "--folds",
          "1",       "--seeds",     "1,2",           "--epochs",   "4",
          "--inner", "2",           "--inner-every", "1",          "--grid",
          "2",       "--ema-decay", "0.9",           "--variants", "full",
          "--sizes", "tiny",        "--commit",      "test",       "--studies"};
}

// The class mean of a log.jsonl record's key at `epoch`.
double LoggedMean(const std::string& log_path, const std::string& key, int epoch) {
  auto text = ReadFileToString(log_path);
  EXPECT_TRUE(text.ok());
  double mean = NAN;
  std::istringstream in(*text);
  for (std::string line; std::getline(in, line);) {
    auto j = Json::Parse(line);
    if (!j.ok() || j->find("epoch") == nullptr || j->find("epoch")->as_number() != epoch) continue;
    const Json* v = j->find(key);
    if (v == nullptr) continue;
    double sum = 0;
    int n = 0;
    for (const auto& [name, x] : v->members()) {
      if (name != "mean" && x.is_number()) sum += x.as_number(), ++n;
    }
    mean = sum / n;
  }
  return mean;
}

TEST(ProtocolCommand, BothProtocolsFromTheSameRunsAndResumes) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("protocol");
  std::ostringstream o, e;
  ASSERT_EQ(RunProtocolCommand(SmallRun(out), o, e), 0) << e.str() << o.str();
  for (const char* f :
       {"report.md", "results.json", "afd_per_class.svg", "budget.svg", "test_curves.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  auto text = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(text.ok());
  auto results = Json::Parse(*text);
  ASSERT_TRUE(results.ok()) << results.status();
  const Json& variants = Get(*results, "variants");
  for (const char* key : {"full", "full-trained"}) {
    SCOPED_TRACE(key);
    const bool trained = std::string(key) == "full-trained";
    const Json& folds = Get(Get(variants, key), "folds");
    ASSERT_EQ(folds.items().size(), 1u);
    const Json& fold = folds.items()[0];
    const int budget = static_cast<int>(Get(fold, "budget").as_number());
    EXPECT_TRUE(budget == 2 || budget == 4) << budget;  // on the grid, within the epochs
    ASSERT_EQ(Get(fold, "inner").items().size(), 2u);   // subjects 2 and 3
    EXPECT_EQ(Get(Get(fold, "inner").items()[0], "subject").as_number(), 2);
    for (int v : {2, 3}) {  // a finished inner run keeps its log and no checkpoint
      const std::string dir = absl::StrFormat("%s/runs/full/fold1/inner%d", out, v);
      EXPECT_TRUE(std::filesystem::exists(dir + "/log.jsonl")) << dir;
      for (const auto& f : std::filesystem::directory_iterator(dir)) {
        EXPECT_NE(f.path().extension(), ".safetensors") << f.path();
      }
    }
    const Json& runs = Get(fold, "runs");
    ASSERT_EQ(runs.items().size(), 2u);  // seeds 1 and 2
    for (const Json& r : runs.items()) {
      const int seed = static_cast<int>(Get(r, "seed").as_number());
      const Json& honest = Get(r, "honest");
      const double h = Get(honest, "mean").as_number();
      EXPECT_GT(h, 0);
      EXPECT_EQ(Get(honest, "epoch").as_number(), budget);
      ASSERT_EQ(Get(honest, "afd").items().size(), 6u);
      // The honest figure is the run's state at the budget: the checkpoint scored afterwards
      // equals the run's own test score at that epoch (same weights, same code).
      const std::string dir = absl::StrFormat("%s/runs/full/fold1/seed%d", out, seed);
      const double logged = LoggedMean(
          dir + "/log.jsonl", trained ? "validation_afd_trained" : "validation_afd", budget);
      EXPECT_NEAR(h, logged, 1e-8 * logged);  // JSON's 9 significant digits, twice
      // Test-selected is the best scored epoch of the same run: never worse than any epoch,
      // the budget's included.
      const Json& sel = Get(r, "test_selected");
      EXPECT_LE(Get(sel, "mean").as_number(), h * (1 + 1e-8));
      const double at =
          LoggedMean(dir + "/log.jsonl", trained ? "validation_afd_trained" : "validation_afd",
                     static_cast<int>(Get(sel, "epoch").as_number()));
      EXPECT_NEAR(Get(sel, "mean").as_number(), at, 1e-8 * at);
      if (!trained) {
        // Only the budget's checkpoint stays.
        for (const auto& f : std::filesystem::directory_iterator(dir)) {
          const std::string name = f.path().filename().string();
          if (name.rfind("ckpt-", 0) == 0) {
            EXPECT_EQ(name, absl::StrFormat("ckpt-%06d.safetensors", budget));
          }
        }
      }
    }
    // Two seeds: a confidence interval per class and for the mean.
    const Json& pooled = Get(Get(Get(variants, key), "pooled"), "honest");
    EXPECT_EQ(Get(Get(pooled, "mean"), "n").as_number(), 2);
    EXPECT_GE(Get(Get(pooled, "mean"), "ci95").as_number(), 0);
  }
  // The ensemble of the two seeds' honest checkpoints (the reported weights only): averaging
  // the poses cannot be worse than the seeds' mean per class (the squared distance is convex),
  // and it is neither seed.
  {
    const Json& full = Get(variants, "full");
    EXPECT_EQ(Get(variants, "full-trained").find("ensemble"), nullptr);
    EXPECT_GT(Get(Get(Get(full, "ensemble"), "pooled"), "mean").as_number(), 0);
    const Json& fold = Get(full, "folds").items()[0];
    const Json& en = Get(Get(fold, "ensemble"), "afd");
    ASSERT_EQ(en.items().size(), 6u);
    const auto& runs = Get(fold, "runs").items();
    for (int k = 0; k < 6; ++k) {
      double seeds_mean = 0;
      for (const Json& r : runs) {
        seeds_mean += Get(Get(r, "honest"), "afd").items()[k].as_number() / runs.size();
      }
      EXPECT_LE(en.items()[k].as_number(), seeds_mean * (1 + 1e-6)) << k;
    }
    for (const Json& r : runs) {
      EXPECT_NE(Get(Get(fold, "ensemble"), "mean").as_number(),
                Get(Get(r, "honest"), "mean").as_number());
    }
  }
  // The weight average and the trained weights differ (decay 0.9 over a few steps).
  auto pooled_mean = [&](const char* key) {
    return Get(Get(Get(Get(Get(variants, key), "pooled"), "honest"), "mean"), "mean").as_number();
  };
  const double avg = pooled_mean("full"), raw = pooled_mean("full-trained");
  EXPECT_NE(avg, raw);
  EXPECT_EQ(Get(*results, "flagged").items().size(), 2u);  // the two mirrored sequences
  // The studies on the first seed's honest model: a feature network with a test accuracy,
  // FID of the generated and of the real followers with CIs, and the 15 class pairs' mixes.
  const Json& studies = Get(*results, "studies");
  ASSERT_EQ(studies.items().size(), 1u);  // the reported model of "full"
  const Json& study = studies.items()[0];
  const double acc = Get(study, "recognizer_test_accuracy").as_number();
  EXPECT_TRUE(acc >= 0 && acc <= 1) << acc;
  EXPECT_GT(Get(study, "real_half_b").as_number(), 10);
  EXPECT_TRUE(Get(study, "cross_fitted").as_bool());
  EXPECT_EQ(Get(study, "follower_network_frame").as_string(), "leader_root");
  // Two feature networks (the follower alone at the top level, both people beside it), each
  // with its test accuracy and its FID and diversity.
  const Json& inter = Get(study, "interaction_network");
  const double inter_acc = Get(inter, "recognizer_test_accuracy").as_number();
  EXPECT_TRUE(inter_acc >= 0 && inter_acc <= 1) << inter_acc;
  for (const Json* net : {&study, &inter}) {
    for (const char* k : {"fid", "real_fid", "diversity", "real_diversity"}) {
      EXPECT_GE(Get(Get(*net, k), "mean").as_number(), 0) << k;
      EXPECT_EQ(Get(Get(*net, k), "n").as_number(), 3) << k;  // tiny: 3 repetitions
    }
  }
  // Cross-fitted: each network is trained on A and scored on B, and trained on B and scored on
  // A. Every tested sequence is scored by exactly one fit, so the accuracy over all of them is
  // the fits' accuracies weighted by their held-out sizes.
  const double tested = Get(study, "tested").as_number();
  for (const Json* net : {&study, &inter}) {
    const auto& fits = Get(*net, "fits").items();
    ASSERT_EQ(fits.size(), 2u);
    EXPECT_EQ(Get(fits[0], "trained_on").as_string(), "A");
    EXPECT_EQ(Get(fits[0], "scored_on").as_string(), "B");
    EXPECT_EQ(Get(fits[1], "trained_on").as_string(), "B");
    EXPECT_EQ(Get(fits[0], "train_size").as_number(), Get(study, "real_half_a").as_number());
    EXPECT_EQ(Get(fits[1], "train_size").as_number(), Get(study, "real_half_b").as_number());
    const double n0 = Get(fits[0], "test_size").as_number();
    const double n1 = Get(fits[1], "test_size").as_number();
    EXPECT_GT(n0, 3);
    EXPECT_GT(n1, 3);
    EXPECT_EQ(n0 + n1, tested);
    EXPECT_NEAR(Get(*net, "recognizer_test_accuracy").as_number(),
                (n0 * Get(fits[0], "test_accuracy").as_number() +
                 n1 * Get(fits[1], "test_accuracy").as_number()) /
                    tested,
                1e-9);
    // In metres every setting is tried with and without the training augmentation, inside
    // the fit's own half.
    for (const Json& fit : fits) {
      int augmented = 0, plain = 0, velocity = 0;
      for (const Json& g : Get(fit, "recognizer_selection").items()) {
        (Get(g, "augmented").as_bool() ? augmented : plain) += 1;
        velocity += Get(g, "velocity").as_bool() ? 1 : 0;
      }
      EXPECT_EQ(augmented, plain);
      EXPECT_GT(plain, 0);
      EXPECT_EQ(2 * velocity, augmented + plain);  // and with and without the velocity channels
      EXPECT_TRUE(Get(fit, "recognizer_velocity").is_bool());
    }
  }
  // The same halves for both networks, but other features: other FIDs.
  EXPECT_NE(Get(Get(study, "fid"), "mean").as_number(), Get(Get(inter, "fid"), "mean").as_number());
  ASSERT_EQ(Get(study, "mix_pairs").items().size(), 15u);
  for (const Json& p : Get(study, "mix_pairs").items()) {
    const double share = Get(p, "top_two_share").as_number();
    EXPECT_TRUE(share >= 0 && share <= 1);
    EXPECT_GT(Get(p, "mix_samples").as_number(), 0);
  }
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  for (const char* s :
       {"## Table 1", "paper OURS (its own selection)", "OURS (offline) [honest]",
        "OURS (offline) [test-selected]", "OURS (offline), no weight average [honest]",
        "OURS (offline) [honest], ensemble of the 2 seeds", "nearest neighbour (ours)",
        "## Per fold", "## Without the flagged sequences",
        "no early stopping, a constant learning rate", "s02s03/04/001",
        "## The nearest-neighbour baseline", "## Targets", "Commit: test",
        "## FID, diversity and recognition", "The **interaction network** reads both people",
        "**cross-fitted**", "| OURS (offline) | interaction |", "## Interaction Mix, per sample"}) {
    EXPECT_NE(report->find(s), std::string::npos) << s;
  }
  // A rerun trains nothing and writes the same numbers.
  std::ostringstream o2, e2;
  ASSERT_EQ(RunProtocolCommand(SmallRun(out), o2, e2), 0) << e2.str();
  EXPECT_EQ(o2.str().find("honest "), std::string::npos) << o2.str();  // no new evaluation
  auto again = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *text);
}

// --inner-epochs: the inner runs stop there (the budget is at most it), the final runs train
// --epochs, and the test-selected scan covers all of them.
TEST(ProtocolCommand, InnerRunsCanBeShorterThanTheFinalRuns) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("protocol-inner-epochs");
  std::ostringstream o, e;
  ASSERT_EQ(
      RunProtocolCommand(
          {"--sbu",    SbuDir(), "--out",          out,    "--folds", "1",   "--seeds",       "1",
           "--epochs", "6",      "--inner-epochs", "4",    "--inner", "2",   "--inner-every", "1",
           "--grid",   "2",      "--variants",     "full", "--sizes", "tiny"},
          o, e),
      0)
      << e.str() << o.str();
  auto last_epoch = [](const std::string& log_path) {
    auto text = ReadFileToString(log_path);
    EXPECT_TRUE(text.ok()) << log_path;
    int last = 0;
    std::istringstream in(text.ok() ? *text : "");
    for (std::string line; std::getline(in, line);) {
      auto j = Json::Parse(line);
      if (j.ok() && j->find("validation_afd") != nullptr) {
        last = std::max(last, static_cast<int>(j->find("epoch")->as_number()));
      }
    }
    return last;
  };
  for (int v : {2, 3}) {
    EXPECT_EQ(last_epoch(absl::StrFormat("%s/runs/full/fold1/inner%d/log.jsonl", out, v)), 4);
  }
  EXPECT_EQ(last_epoch(out + "/runs/full/fold1/seed1/log.jsonl"), 6);
  auto text = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(text.ok());
  auto results = Json::Parse(*text);
  ASSERT_TRUE(results.ok()) << results.status();
  EXPECT_EQ(Get(Get(*results, "setting"), "epochs").as_number(), 6);
  EXPECT_EQ(Get(Get(*results, "setting"), "inner_epochs").as_number(), 4);
  EXPECT_EQ(Get(Get(*results, "setting"), "heading").as_string(), "robust");
  const Json& fold = Get(Get(Get(*results, "variants"), "full"), "folds").items()[0];
  const int budget = static_cast<int>(Get(fold, "budget").as_number());
  EXPECT_TRUE(budget == 2 || budget == 4) << budget;
  // Test-selected is the best of all six scored epochs of the final run.
  const Json& run = Get(fold, "runs").items()[0];
  const std::string log = out + "/runs/full/fold1/seed1/log.jsonl";
  double best = INFINITY;
  for (int epoch = 1; epoch <= 6; ++epoch) {
    best = std::min(best, LoggedMean(log, "validation_afd", epoch));
  }
  EXPECT_NEAR(Get(Get(run, "test_selected"), "mean").as_number(), best, 1e-8 * best);
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  EXPECT_NE(report->find("6 epochs per final run"), std::string::npos);
  EXPECT_NE(report->find("4 epochs per inner run"), std::string::npos);
  EXPECT_NE(report->find("here over the 6 epochs of the run"), std::string::npos);
  // The picture of the scan: the final run's six epochs.
  auto svg = ReadFileToString(out + "/test_curves.svg");
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find(absl::StrFormat(
                "full fold 1: best %d",
                static_cast<int>(Get(Get(run, "test_selected"), "epoch").as_number()))),
            std::string::npos);
}

// A config with the axis heading trains and scores in that frame, and the report says the
// model is given the follower's start position.
TEST(ProtocolCommand, AxisHeadingIsLabelledAsGivenTheFollowersStart) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("protocol-axis");
  ASSERT_TRUE(WriteFileAtomic(out + "/axis.json",
                              R"({"units": "metres", "heading": "axis", "exact_bones": true,
                                  "origin": "follower_start", "origin_lag_frames": 30})")
                  .ok());
  std::ostringstream o, e;
  ASSERT_EQ(RunProtocolCommand({"--sbu",         SbuDir(),
                                "--out",         out,
                                "--folds",       "1",
                                "--seeds",       "1",
                                "--epochs",      "2",
                                "--inner",       "2",
                                "--inner-every", "1",
                                "--grid",        "1",
                                "--variants",    "full",
                                "--sizes",       "tiny",
                                "--config",      out + "/axis.json"},
                               o, e),
            0)
      << e.str() << o.str();
  auto config = ReadFileToString(out + "/runs/full/fold1/seed1/config.json");
  ASSERT_TRUE(config.ok());
  EXPECT_NE(config->find("\"axis\""), std::string::npos);
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  EXPECT_NE(report->find("Geometry: units metres, heading axis, origin at the follower's start"),
            std::string::npos);
  EXPECT_NE(report->find("lagging behind the leader (time constant 30 frames"), std::string::npos);
  EXPECT_NE(report->find(". **Given the follower's start"), std::string::npos);
  auto results = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(results.ok());
  EXPECT_NE(results->find("\"origin_lag_frames\": 30"), std::string::npos) << *results;
  EXPECT_NE(report->find("a met target here is not the paper's task met"), std::string::npos);
}

// --window: the online variant's attention window reaches its runs and is named in the report.
TEST(ProtocolCommand, OnlineWindowReachesTheRunsAndTheReport) {
  MIXMATCH_REQUIRE_SBU();
  const std::string out = TempDir("protocol-window");
  std::ostringstream o, e;
  ASSERT_EQ(RunProtocolCommand(
                {"--sbu",      SbuDir(), "--out",   out,    "--folds",       "1", "--seeds", "1",
                 "--epochs",   "2",      "--inner", "2",    "--inner-every", "1", "--grid",  "1",
                 "--variants", "online", "--sizes", "tiny", "--window",      "4"},
                o, e),
            0)
      << e.str() << o.str();
  auto config = ReadFileToString(out + "/runs/online/fold1/seed1/config.json");
  ASSERT_TRUE(config.ok());
  auto parsed = Json::Parse(*config);
  ASSERT_TRUE(parsed.ok()) << *config;
  EXPECT_EQ(Get(Get(*parsed, "generator"), "window").as_number(), 4) << *config;
  auto report = ReadFileToString(out + "/report.md");
  ASSERT_TRUE(report.ok());
  EXPECT_NE(report->find("attends over the last 4 encoder steps"), std::string::npos);
  auto results = ReadFileToString(out + "/results.json");
  ASSERT_TRUE(results.ok());
  EXPECT_NE(results->find("\"online_window\": 4"), std::string::npos) << *results;
}

TEST(ProtocolCommand, UsageErrors) {
  std::ostringstream o, e;
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x"}, o, e), 2);
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--variants", "no_d"}, o, e), 2);
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--ema-decay", "1"}, o, e), 2);
  EXPECT_EQ(
      RunProtocolCommand({"--sbu", "x", "--out", "y", "--grid", "20", "--epochs", "10"}, o, e), 2);
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--seeds", "1,1"}, o, e), 2);
  EXPECT_EQ(RunProtocolCommand(
                {"--sbu", "x", "--out", "y", "--epochs", "10", "--inner-epochs", "11"}, o, e),
            2);
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--epochs", "10", "--inner-epochs", "4",
                                "--grid", "5"},
                               o, e),
            2);
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--window", "0"}, o, e), 2);
  EXPECT_NE(e.str().find("--window must be a positive integer"), std::string::npos) << e.str();
  EXPECT_EQ(RunProtocolCommand({"--sbu", "x", "--out", "y", "--inner", "7"}, o, e), 2);
  EXPECT_NE(e.str().find("--inner"), std::string::npos);
}

TEST(ProtocolStats, MeanWithCiIsStudentT) {
  const tools::MeanCi m = MeanWithCi({1, 2, 3, NAN});
  EXPECT_EQ(m.n, 3);
  EXPECT_DOUBLE_EQ(m.mean, 2);
  // s = 1, t(0.975, 2) = 4.303 (table, 3 decimals).
  EXPECT_NEAR(m.half_width, 4.303 / std::sqrt(3.0), 1e-12);
  EXPECT_TRUE(std::isnan(MeanWithCi({5}).half_width));
  EXPECT_EQ(MeanWithCi({5}).mean, 5);
  EXPECT_TRUE(std::isnan(MeanWithCi({}).mean));
}

TEST(ProtocolStats, BudgetIsTheBestGridEpochOfTheMeanCurve) {
  // Epoch 25 is best in the first curve but off the grid; 30 is missing from the second.
  const std::vector<std::map<int, double>> curves = {
      {{10, 1.0}, {20, 0.5}, {25, 0.1}, {30, 0.2}, {40, 0.6}},
      {{10, 1.0}, {20, 0.7}, {25, 0.1}, {40, 0.5}}};
  EXPECT_EQ(ChooseBudget(curves, 10), 40);  // means: 10 -> 1.0, 20 -> 0.6, 40 -> 0.55
  EXPECT_EQ(ChooseBudget({{{10, 0.5}, {20, 0.5}}}, 10), 10);  // ties: the smaller
  EXPECT_EQ(ChooseBudget({{{5, 0.5}}}, 10), 0);               // nothing on the grid
  EXPECT_EQ(ChooseBudget({}, 10), 0);
}

// The follower network's input does not depend on the model's origin: with the origin at the
// follower's start the model's follower is the leader-origin one moved by the start distance,
// and in the leader's root frame both are the same (and the leader-origin one is unchanged).
TEST(ProtocolStudies, FollowerNetworkReadsTheSameFollowerWhateverTheOrigin) {
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  NormalizationSpec at_start;
  at_start.heading = Heading::kAxis;
  at_start.origin_at_follower_start = true;
  NormalizationSpec at_leader = at_start;
  at_leader.origin_at_follower_start = false;
  const int r = at_start.root_joint;
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const MotionSequence s = Normalize(seq, at_start).motion;
    const MotionSequence l = Normalize(seq, at_leader).motion;
    ASSERT_GT((s.follower_frames() - l.follower_frames()).cwiseAbs().maxCoeff(), 0.1f) << seq.id;
    const Frames from_s = FollowerFromLeaderRoot(s.leader_frames(), s.follower_frames(), r);
    const Frames from_l = FollowerFromLeaderRoot(l.leader_frames(), l.follower_frames(), r);
    EXPECT_LT((from_l - l.follower_frames()).cwiseAbs().maxCoeff(), 1e-6f) << seq.id;
    EXPECT_LT((from_s - from_l).cwiseAbs().maxCoeff(), 1e-5f) << seq.id;
  }
}

}  // namespace
}  // namespace mixmatch
