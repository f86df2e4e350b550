#include "tools/train/geometry.h"

#include <sstream>

#include "absl/strings/numbers.h"
#include "gtest/gtest.h"
#include "model/data/sbu_reader.h"
#include "tests/data/test_paths.h"
#include "tools/train/motion_command.h"

namespace mixmatch::tools {
namespace {

std::vector<MotionSequence> PaperSequences(Units units) {
  SbuOptions o;
  o.units = units;
  o.classes = SbuPaperClasses();
  auto ds = ReadSbuDataset(testing::SbuDir(), o);
  EXPECT_TRUE(ds.ok()) << ds.status();
  return ds.ok() ? ds->sequences : std::vector<MotionSequence>();
}

// The true follower of a metric model's frame, mapped to the paper's frame, is the reference
// follower: the paper-comparable AFD of the truth is 0 for either geometry.
TEST(Geometry, PaperAfdOfTheTruthIsZeroInEitherGeometry) {
  MIXMATCH_REQUIRE_SBU();
  for (const char* units : {"sbu_raw", "metres"}) {
    gan::TrainConfig c;
    c.units = units;
    c.heading = c.units == "metres" ? "robust" : "reference";
    auto d = NormalizeForModel(PaperSequences(Units::kMetres), c);
    ASSERT_TRUE(d.ok()) << d.status();
    std::vector<int> idx;
    std::vector<Frames> truth;
    for (int i = 0; i < static_cast<int>(d->seqs.size()); ++i) {
      idx.push_back(i);
      truth.push_back(d->seqs[i].follower_frames());
    }
    const gan::Evaluation e = PaperAfdOfFollowers(c, *d, idx, truth);
    // Float round trip of raw coordinates (< 8) through metres and two rotations: ~1e-6 per
    // coordinate, squared and summed over 45 values: 1e-8 is generous.
    EXPECT_LT(e.mean_afd, 1e-8) << units;
    EXPECT_EQ(d->units, units);
    EXPECT_EQ(d->reference.empty(), c.units == "sbu_raw");
  }
}

// motion --headings on SBU: placing the neighbour's follower in the axis frame or the camera's
// frame beats the leader's body heading, and the leader-follower line is nearly fixed in the
// camera (the recording set), which is why.
TEST(Geometry, HeadingsShowWhereTheFollowerStands) {
  MIXMATCH_REQUIRE_SBU();
  std::ostringstream out, err;
  ASSERT_EQ(RunMotionCommand({"--headings", "--sbu", testing::SbuDir()}, out, err), 0) << err.str();
  auto nn = [&](const std::string& row) {
    const std::string text = out.str();
    const size_t at = text.find(row);
    EXPECT_NE(at, std::string::npos) << row << "\n" << text;
    if (at == std::string::npos) return 0.0;
    std::istringstream line(text.substr(at + row.size()));
    double v = 0;
    line >> v;
    return v;
  };
  const double robust = nn("robust, 1 frame (model version 2)");
  const double axis = nn("axis (given the follower's start)");
  const double camera = nn("camera frame (no rotation; not served)");
  EXPECT_GT(axis, 0);
  EXPECT_LT(axis, 0.7 * robust);
  EXPECT_LT(camera, 0.7 * robust);
  const size_t at = out.str().find(" +- ");
  ASSERT_NE(at, std::string::npos) << out.str();
  double sd = 0;
  ASSERT_TRUE(absl::SimpleAtod(out.str().substr(at + 4, 4), &sd)) << out.str();
  EXPECT_LT(sd, 10);
}

// loss_frame "paper": a metric model on SBU has one map per frame of every sequence, and the
// mirrored training copies carry the reflected maps; data without raw units is refused.
TEST(Geometry, PaperLossMapsAndMirroredCopies) {
  MIXMATCH_REQUIRE_SBU();
  gan::TrainConfig c;
  c.units = "metres";
  c.heading = "robust";
  c.loss_frame = "paper";
  auto d = NormalizeForModel(PaperSequences(Units::kMetres), c);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->paper_maps.size(), d->seqs.size());
  for (size_t i = 0; i < d->seqs.size(); ++i) {
    ASSERT_EQ(d->paper_maps[i].rows(), d->seqs[i].num_frames());
  }
  auto maps = L1MapsFor(c, *d);
  ASSERT_TRUE(maps.ok());
  EXPECT_EQ(*maps, &d->paper_maps);
  gan::TrainConfig model = c;
  model.loss_frame = "model";
  EXPECT_EQ(*L1MapsFor(model, *d), nullptr);
  auto synthetic = NormalizeForModel(PaperSequences(Units::kMetres), c, /*sbu=*/false);
  ASSERT_TRUE(synthetic.ok());
  EXPECT_FALSE(L1MapsFor(c, *synthetic).ok());

  const size_t n = d->seqs.size();
  std::vector<int> train = {0, 5, 7};
  ASSERT_TRUE(AddMirroredCopies(&*d, &train).ok());
  EXPECT_EQ(train, (std::vector<int>{0, 5, 7, int(n), int(n) + 1, int(n) + 2}));
  ASSERT_EQ(d->seqs.size(), n + 3);
  ASSERT_EQ(d->transforms.size(), n + 3);
  ASSERT_EQ(d->paper_maps.size(), n + 3);
  EXPECT_EQ(d->seqs[n + 1].id, d->seqs[5].id + "~mirror");
  // The copy's error e' is P e of the original's (x negated): its map is M P.
  const Frames& m = d->paper_maps[5];
  const Frames& mp = d->paper_maps[n + 1];
  for (int k = 0; k < 9; ++k) {
    EXPECT_EQ(mp(2, k), k % 3 == 0 ? -m(2, k) : m(2, k)) << k;
  }
}

TEST(Geometry, RawModelDataEqualsTheRawReader) {
  MIXMATCH_REQUIRE_SBU();
  gan::TrainConfig c;  // the reference geometry (model version 1)
  auto from_raw = NormalizeForModel(PaperSequences(Units::kSbuRaw), c);
  ASSERT_TRUE(from_raw.ok());
  auto from_metres = NormalizeForModel(PaperSequences(Units::kMetres), c);
  ASSERT_TRUE(from_metres.ok());
  ASSERT_EQ(from_raw->seqs.size(), from_metres->seqs.size());
  for (size_t i = 0; i < from_raw->seqs.size(); ++i) {
    for (int p = 0; p < 2; ++p) {
      // The metres round trip of raw values: float rounding only.
      EXPECT_LT(
          (from_raw->seqs[i].persons[p] - from_metres->seqs[i].persons[p]).cwiseAbs().maxCoeff(),
          1e-5)
          << from_raw->seqs[i].id;
    }
  }
}

TEST(Geometry, RobustHeadingLeavesFewerSequencesItCannotNormalise) {
  MIXMATCH_REQUIRE_SBU();
  gan::TrainConfig ref, robust;
  robust.units = "metres";
  robust.heading = "robust";
  auto a = NormalizeForModel(PaperSequences(Units::kMetres), ref);
  auto b = NormalizeForModel(PaperSequences(Units::kMetres), robust);
  ASSERT_TRUE(a.ok() && b.ok());
  bool named = false;
  for (const std::string& u : a->unnormalised) named |= u.rfind("s06s03/05/001", 0) == 0;
  EXPECT_TRUE(named) << "the reference heading puts s06s03/05/001's follower behind";
  EXPECT_LT(b->unnormalised.size(), a->unnormalised.size());
  for (const std::string& u : b->unnormalised) {
    EXPECT_NE(u.rfind("s06s03/05/001", 0), 0u) << u;
    EXPECT_NE(u.rfind("s02s03/04/001", 0), 0u) << u;
  }
}

}  // namespace
}  // namespace mixmatch::tools
