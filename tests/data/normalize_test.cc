#include "model/data/normalize.h"

#include <cmath>

#include "gtest/gtest.h"
#include "model/data/sbu_reader.h"
#include "model/data/synthetic.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

// Round trip tolerance: one rotation and one translation each way in float32 on coordinates up
// to a few metres (or raw units up to ~8) loses a few ulps; 1e-5 is the bound.
constexpr float kRoundTrip = 1e-5f;

void CheckSequence(const MotionSequence& seq) {
  const NormalizedSequence n = Normalize(seq, NormalizationSpec{});
  const NormalizationSpec spec;
  for (int p = 0; p < 2; ++p) {
    const Frames back = Denormalize(n.motion.persons[p], n.transforms);
    ASSERT_LT((back - seq.persons[p]).cwiseAbs().maxCoeff(), kRoundTrip)
        << seq.id << " person " << p;
  }
  const Frames& lead = n.motion.leader_frames();
  for (int t = 0; t < seq.num_frames(); ++t) {
    for (int k = 0; k < 3; ++k) ASSERT_NEAR(lead(t, 3 * spec.root_joint + k), 0.0f, 1e-6f);
  }
  // Frame 0: hip line along +x (no z component, positive x).
  const float dx = lead(0, 3 * spec.right_hip) - lead(0, 3 * spec.left_hip);
  const float dz = lead(0, 3 * spec.right_hip + 2) - lead(0, 3 * spec.left_hip + 2);
  EXPECT_GE(dx, 0.0f) << seq.id;
  EXPECT_NEAR(dz, 0.0f, 1e-5f) << seq.id;
}

TEST(Normalize, SyntheticRoundTripAndInvariants) {
  SyntheticOptions opt;
  opt.sequences_per_class = 4;
  for (const MotionSequence& s : GenerateSyntheticInteractions(opt)) CheckSequence(s);
}

TEST(Normalize, RealDataRoundTripInMetresAndRawUnits) {
  MIXMATCH_REQUIRE_SBU();
  for (Units units : {Units::kMetres, Units::kSbuRaw}) {
    SbuOptions opt;
    opt.units = units;
    absl::StatusOr<SbuDataset> data = ReadSbuDataset(testing::SbuDir(), opt);
    ASSERT_TRUE(data.ok()) << data.status();
    for (const MotionSequence& s : data->sequences) CheckSequence(s);
  }
}

TEST(Normalize, IsStreamingSafe) {
  // Changing frames after t must not change the normalisation of frames <= t.
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  const MotionSequence seq = GenerateSyntheticInteractions(opt)[0];
  const NormalizedSequence full = Normalize(seq, NormalizationSpec{});
  MotionSequence changed = seq;
  const int t = seq.num_frames() / 2;
  for (int p = 0; p < 2; ++p) {
    changed.persons[p].bottomRows(seq.num_frames() - t - 1).array() += 0.5f;
  }
  const NormalizedSequence part = Normalize(changed, NormalizationSpec{});
  for (int p = 0; p < 2; ++p) {
    EXPECT_EQ(full.motion.persons[p].topRows(t + 1), part.motion.persons[p].topRows(t + 1));
  }
  // And the stream API produces the same transforms frame by frame.
  StreamNormalizer stream(NormalizationSpec{});
  for (int k = 0; k < seq.num_frames(); ++k) {
    const FrameTransform tf = stream.Next(seq.leader_frames().row(k).data());
    EXPECT_EQ(tf.cos_yaw, full.transforms[k].cos_yaw);
    EXPECT_EQ(tf.origin[2], full.transforms[k].origin[2]);
  }
}

TEST(Normalize, RotationIsProper) {
  // A known yaw: hips along +z become +x; a point ahead (+x) moves to -z (right-handed, about y).
  FrameTransform tf;
  float lead[45] = {};
  lead[3 * 9 + 2] = 0.0f;   // L_HIP at z = 0
  lead[3 * 12 + 2] = 1.0f;  // R_HIP at z = 1
  StreamNormalizer stream(NormalizationSpec{});
  tf = stream.Next(lead);
  EXPECT_NEAR(tf.cos_yaw, 0.0f, 1e-7f);
  EXPECT_NEAR(tf.sin_yaw, 1.0f, 1e-7f);
  const float p[3] = {1.0f, 2.0f, 0.0f};
  float n[3];
  NormalizeFrame(tf, p, n, 1);
  EXPECT_NEAR(n[0], 0.0f, 1e-6f);
  EXPECT_NEAR(n[1], 2.0f, 1e-6f);
  EXPECT_NEAR(n[2], -1.0f, 1e-6f);
}

TEST(Normalize, SpecFromSkeletonNames) {
  absl::StatusOr<NormalizationSpec> spec = SpecForSkeleton(Skeleton::Sbu15());
  ASSERT_TRUE(spec.ok());
  EXPECT_EQ(spec->root_joint, 2);
  EXPECT_EQ(spec->left_hip, 9);
  EXPECT_EQ(spec->right_hip, 12);
  absl::StatusOr<Skeleton> other = Skeleton::Create("x", {"a", "b"}, {-1, 0}, {});
  ASSERT_TRUE(other.ok());
  EXPECT_FALSE(SpecForSkeleton(*other).ok());
}

}  // namespace
}  // namespace mixmatch
