#include "model/data/normalize.h"

#include <algorithm>
#include <cmath>
#include <random>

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

NormalizationSpec RobustSpec() {
  NormalizationSpec spec;
  spec.heading = Heading::kRobust;
  return spec;
}

// Swaps the left/right labels of every joint pair of one person (a mirrored Kinect fit).
void SwapLeftRight(Frames* f) {
  const int pairs[][2] = {{3, 6}, {4, 7}, {5, 8}, {9, 12}, {10, 13}, {11, 14}};
  for (const auto& p : pairs) {
    for (int a = 0; a < 3; ++a) f->col(3 * p[0] + a).swap(f->col(3 * p[1] + a));
  }
}

TEST(Normalize, RobustHeadingRoundTripsAndIsStreamingSafe) {
  SyntheticOptions opt;
  opt.sequences_per_class = 2;
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const NormalizedSequence n = Normalize(seq, RobustSpec());
    for (int p = 0; p < 2; ++p) {
      const Frames back = Denormalize(n.motion.persons[p], n.transforms);
      ASSERT_LT((back - seq.persons[p]).cwiseAbs().maxCoeff(), kRoundTrip) << seq.id;
    }
    StreamNormalizer stream(RobustSpec());
    for (int k = 0; k < seq.num_frames(); ++k) {
      const FrameTransform tf = stream.Next(seq.leader_frames().row(k).data());
      EXPECT_EQ(tf.cos_yaw, n.transforms[k].cos_yaw) << k;
      EXPECT_EQ(tf.sin_yaw, n.transforms[k].sin_yaw) << k;
    }
    // The yaw is fixed after heading_frames frames.
    for (int k = RobustSpec().heading_frames; k < seq.num_frames(); ++k) {
      EXPECT_EQ(n.transforms[k].cos_yaw, n.transforms.back().cos_yaw);
    }
  }
}

// Both persons in a world turned by 70 degrees about the vertical and moved by (3, 0, -1).
MotionSequence TurnedAndMoved(const MotionSequence& seq) {
  MotionSequence turned = seq;
  const float c = std::cos(1.22f), s = std::sin(1.22f);
  for (Frames& person : turned.persons) {
    for (Eigen::Index t = 0; t < person.rows(); ++t) {
      for (Eigen::Index j = 0; j < person.cols() / 3; ++j) {
        const float x = person(t, 3 * j), z = person(t, 3 * j + 2);
        person(t, 3 * j) = c * x - s * z + 3.0f;
        person(t, 3 * j + 2) = s * x + c * z - 1.0f;
      }
    }
  }
  return turned;
}

// Heading axis: the world turned by 70 degrees and moved gives the same normalised motion n, and
// a stream saved after frame 3 and continued in a fresh normaliser gives the same transforms.
void ExpectWorldFreeAndResumable(const MotionSequence& seq, const NormalizationSpec& spec,
                                 const NormalizedSequence& n) {
  const NormalizedSequence m = Normalize(TurnedAndMoved(seq), spec);
  for (int p = 0; p < 2; ++p) {
    EXPECT_LT((m.motion.persons[p] - n.motion.persons[p]).cwiseAbs().maxCoeff(), 1e-4f) << seq.id;
  }
  const int r = spec.root_joint;
  StreamNormalizer first(spec);
  first.SetFollowerStart(seq.follower_frames().row(0).data() + 3 * r);
  for (int t = 0; t < 3; ++t) first.Next(seq.leader_frames().row(t).data());
  StreamNormalizer second(spec);
  second.SetFollowerStart(seq.follower_frames().row(0).data() + 3 * r);
  second.set_state(first.state());
  for (int t = 3; t < seq.num_frames(); ++t) {
    const FrameTransform tf = second.Next(seq.leader_frames().row(t).data());
    for (int k = 0; k < 3; ++k) ASSERT_EQ(tf.origin[k], n.transforms[t].origin[k]) << t;
    ASSERT_EQ(tf.cos_yaw, n.transforms[t].cos_yaw);
  }
}

// Heading::kAxis: the follower's root starts straight ahead of the leader (-z), whichever way
// the world is turned; the frame round-trips, and without the start position the yaw stays the
// identity.
TEST(Normalize, AxisHeadingFacesTheFollowerInAnyWorldYaw) {
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  NormalizationSpec spec;
  spec.heading = Heading::kAxis;
  const int r = spec.root_joint;
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const NormalizedSequence n = Normalize(seq, spec);
    const Frames& f = n.motion.follower_frames();
    const float dx = seq.follower_frames()(0, 3 * r) - seq.leader_frames()(0, 3 * r);
    const float dz = seq.follower_frames()(0, 3 * r + 2) - seq.leader_frames()(0, 3 * r + 2);
    EXPECT_NEAR(f(0, 3 * r), 0.0f, 1e-5f) << seq.id;
    EXPECT_NEAR(f(0, 3 * r + 2), -std::hypot(dx, dz), 1e-5f) << seq.id;
    EXPECT_TRUE(CheckNormalized(n.motion, spec).empty()) << seq.id;
    for (int p = 0; p < 2; ++p) {
      const Frames back = Denormalize(n.motion.persons[p], n.transforms);
      ASSERT_LT((back - seq.persons[p]).cwiseAbs().maxCoeff(), kRoundTrip) << seq.id;
    }
    // The world turned by 70 degrees about the vertical and moved: the same normalised motion.
    const NormalizedSequence m = Normalize(TurnedAndMoved(seq), spec);
    for (int p = 0; p < 2; ++p) {
      EXPECT_LT((m.motion.persons[p] - n.motion.persons[p]).cwiseAbs().maxCoeff(), 1e-4f) << seq.id;
    }
    StreamNormalizer bare(spec);  // no start position: the identity
    const FrameTransform tf = bare.Next(seq.leader_frames().row(0).data());
    EXPECT_EQ(tf.cos_yaw, 1.0f);
    EXPECT_EQ(tf.sin_yaw, 0.0f);
  }
  EXPECT_EQ(*ParseHeading("axis"), Heading::kAxis);
  EXPECT_STREQ(HeadingName(Heading::kAxis), "axis");
}

// origin_at_follower_start: the follower starts at the origin (horizontally), the leader's root
// sits d behind it in every frame, the frame round-trips and does not depend on the world's yaw,
// and a stream saved at frame 3 and continued elsewhere gives the same transforms (the offset is
// in the state). Without it the same sequence keeps the leader at the origin.
TEST(Normalize, OriginAtTheFollowersStartPutsTheLeaderAtItsDistance) {
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  NormalizationSpec spec;
  spec.heading = Heading::kAxis;
  spec.origin_at_follower_start = true;
  NormalizationSpec at_leader = spec;
  at_leader.origin_at_follower_start = false;
  const int r = spec.root_joint;
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const NormalizedSequence n = Normalize(seq, spec);
    const NormalizedSequence l = Normalize(seq, at_leader);
    const float dx = seq.follower_frames()(0, 3 * r) - seq.leader_frames()(0, 3 * r);
    const float dz = seq.follower_frames()(0, 3 * r + 2) - seq.leader_frames()(0, 3 * r + 2);
    const float d = std::hypot(dx, dz);
    ASSERT_GT(d, 0.1f) << seq.id;
    const Frames& f = n.motion.follower_frames();
    EXPECT_NEAR(f(0, 3 * r), 0.0f, 1e-5f) << seq.id;
    EXPECT_NEAR(f(0, 3 * r + 2), 0.0f, 1e-5f) << seq.id;
    for (int t = 0; t < seq.num_frames(); ++t) {
      EXPECT_NEAR(n.motion.leader_frames()(t, 3 * r), 0.0f, 1e-5f) << seq.id << " t " << t;
      EXPECT_NEAR(n.motion.leader_frames()(t, 3 * r + 2), d, 1e-5f) << seq.id << " t " << t;
    }
    // The same scene as the leader-origin frame, moved by d along +z (away from the follower).
    for (int p = 0; p < 2; ++p) {
      for (Eigen::Index j = 0; j < f.cols() / 3; ++j) {
        const auto a = n.motion.persons[p].col(3 * j + 2), b = l.motion.persons[p].col(3 * j + 2);
        EXPECT_LT(((a.array() - b.array()) - d).abs().maxCoeff(), 1e-5f) << seq.id;
        EXPECT_LT(
            (n.motion.persons[p].col(3 * j) - l.motion.persons[p].col(3 * j)).cwiseAbs().maxCoeff(),
            1e-5f);
      }
      const Frames back = Denormalize(n.motion.persons[p], n.transforms);
      ASSERT_LT((back - seq.persons[p]).cwiseAbs().maxCoeff(), kRoundTrip) << seq.id;
    }
    EXPECT_TRUE(CheckNormalized(n.motion, spec).empty()) << seq.id;
    ExpectWorldFreeAndResumable(seq, spec, n);
  }
}

// origin_lag_frames: frame 0's origin is the unlagged one; after it the origin's horizontal
// position is the exponential moving average of the unlagged origins (time constant L frames),
// its height the leader's root's at that frame; the frame round-trips, does not depend on the
// world's yaw and position, and a stream saved at frame 3 continues exactly elsewhere.
TEST(Normalize, LaggedOriginFollowsTheLeaderSlowly) {
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  NormalizationSpec unlagged;
  unlagged.heading = Heading::kAxis;
  unlagged.origin_at_follower_start = true;
  NormalizationSpec spec = unlagged;
  spec.origin_lag_frames = 10;
  const double a = 1 - std::exp(-1.0 / 10);
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const NormalizedSequence n = Normalize(seq, spec);
    const NormalizedSequence u = Normalize(seq, unlagged);
    double x = u.transforms[0].origin[0], z = u.transforms[0].origin[2];
    double moved = 0;
    for (int t = 0; t < seq.num_frames(); ++t) {
      if (t > 0) {
        x += a * (u.transforms[t].origin[0] - x);
        z += a * (u.transforms[t].origin[2] - z);
      }
      EXPECT_NEAR(n.transforms[t].origin[0], x, 1e-4) << seq.id << " t " << t;
      EXPECT_NEAR(n.transforms[t].origin[2], z, 1e-4) << seq.id << " t " << t;
      EXPECT_EQ(n.transforms[t].origin[1], u.transforms[t].origin[1]);
      EXPECT_EQ(n.transforms[t].cos_yaw, u.transforms[t].cos_yaw);
      moved = std::max<double>(moved,
                               std::hypot(n.transforms[t].origin[0] - u.transforms[t].origin[0],
                                          n.transforms[t].origin[2] - u.transforms[t].origin[2]));
    }
    EXPECT_GT(moved, 0.01) << seq.id;  // the leader moves: the lag shows
    for (int p = 0; p < 2; ++p) {
      const Frames back = Denormalize(n.motion.persons[p], n.transforms);
      ASSERT_LT((back - seq.persons[p]).cwiseAbs().maxCoeff(), kRoundTrip) << seq.id;
    }
    ExpectWorldFreeAndResumable(seq, spec, n);
  }
}

// PointInFront: 1 m straight ahead of the leader in its robust frame (0, 0, -1), whichever way the
// world is turned.
TEST(Normalize, PointInFrontIsAheadOfTheLeadersFacing) {
  SyntheticOptions opt;
  opt.sequences_per_class = 1;
  const NormalizationSpec spec = RobustSpec();
  for (const MotionSequence& seq : GenerateSyntheticInteractions(opt)) {
    const float* f0 = seq.leader_frames().row(0).data();
    float p[3], n[3];
    PointInFront(spec, f0, 1.0, p);
    StreamNormalizer norm(spec);
    NormalizeFrame(norm.Next(f0), p, n, 1);
    EXPECT_NEAR(n[0], 0.0f, 1e-5f) << seq.id;
    EXPECT_NEAR(n[1], 0.0f, 1e-5f) << seq.id;
    EXPECT_NEAR(n[2], -1.0f, 1e-5f) << seq.id;
    // The world turned by 70 degrees and moved: the point turns and moves with it.
    Frames turned = seq.leader_frames().topRows(1);
    const float c = std::cos(1.22f), s = std::sin(1.22f);
    for (Eigen::Index j = 0; j < turned.cols() / 3; ++j) {
      const float x = turned(0, 3 * j), z = turned(0, 3 * j + 2);
      turned(0, 3 * j) = c * x - s * z + 3.0f;
      turned(0, 3 * j + 2) = s * x + c * z - 1.0f;
    }
    float q[3];
    PointInFront(spec, turned.row(0).data(), 1.0, q);
    EXPECT_NEAR(q[0], c * p[0] - s * p[2] + 3.0f, 1e-4f) << seq.id;
    EXPECT_NEAR(q[2], s * p[0] + c * p[2] - 1.0f, 1e-4f) << seq.id;
  }
}

TEST(Normalize, RobustHeadingSurvivesSwappedLabelsAndANoisyFirstFrame) {
  MIXMATCH_REQUIRE_SBU();
  SbuOptions opt;
  opt.classes = SbuPaperClasses();
  absl::StatusOr<SbuDataset> data = ReadSbuDataset(testing::SbuDir(), opt);
  ASSERT_TRUE(data.ok()) << data.status();
  const auto spec = SpecForSkeleton(Skeleton::Sbu15(), Heading::kRobust);
  ASSERT_TRUE(spec.ok());
  int checked = 0, swaps = 0, behind_reference = 0, behind_robust = 0;
  for (const MotionSequence& seq : data->sequences) {
    const bool named = seq.id == "s06s03/05/001" || seq.id == "s02s03/04/001";
    const bool ref_ok = CheckNormalized(Normalize(seq, NormalizationSpec{}).motion, *spec).empty();
    const NormalizedSequence robust = Normalize(seq, *spec);
    const bool rob_ok = CheckNormalized(robust.motion, *spec).empty();
    behind_reference += !ref_ok;
    behind_robust += !rob_ok;
    if (named) {
      // The two sequences: the reference puts the follower behind the leader.
      EXPECT_FALSE(ref_ok) << seq.id;
      EXPECT_TRUE(rob_ok) << seq.id << ": " << CheckNormalized(robust.motion, *spec);
      EXPECT_TRUE(robust.mirrored) << seq.id;
      ++checked;
    }
    if (!ref_ok || named) continue;
    // Synthetic swap of the leader's labels. The facing check can only see it where the arms
    // reach forward over the first frames (neutral arms look the same either way): there, with
    // 5 cm of margin over the threshold, the swapped sequence gets the same heading.
    const Frames& lead = robust.motion.leader_frames();
    double forward = 0;
    const int frames = std::min(spec->heading_frames, seq.num_frames());
    for (int t = 0; t < frames; ++t) {
      for (int j : spec->arm_joints) forward += -lead(t, 3 * j + 2);  // forward is -z
    }
    forward /= frames * static_cast<double>(spec->arm_joints.size());
    if (forward > spec->mirror_cue + 0.05) {
      MotionSequence swapped = seq;
      SwapLeftRight(&swapped.persons[swapped.leader]);
      const NormalizedSequence sn = Normalize(swapped, *spec);
      EXPECT_TRUE(sn.mirrored) << seq.id << " swapped";
      EXPECT_TRUE(CheckNormalized(sn.motion, *spec).empty()) << seq.id << " swapped";
      ++swaps;
    }
    // A noisy first frame (5 cm on every joint of the leader): the heading moves little.
    MotionSequence noisy = seq;
    std::mt19937_64 rng(static_cast<uint64_t>(seq.id.size() + seq.num_frames()));
    std::uniform_real_distribution<double> noise(-0.05, 0.05);
    for (int i = 0; i < noisy.persons[noisy.leader].cols(); ++i) {
      noisy.persons[noisy.leader](0, i) += static_cast<float>(noise(rng));
    }
    const NormalizedSequence nn_ = Normalize(noisy, *spec);
    const double dot = nn_.transforms.back().cos_yaw * robust.transforms.back().cos_yaw +
                       nn_.transforms.back().sin_yaw * robust.transforms.back().sin_yaw;
    // cos 20 degrees: 5 cm noise on a ~0.3 m hip + shoulder line averaged over 3 frames.
    EXPECT_GT(dot, std::cos(20.0 * M_PI / 180)) << seq.id;
  }
  EXPECT_EQ(checked, 2);
  EXPECT_GE(swaps, 5);  // enough leaders reach forward at frame 0 for the check to mean much (9)
  // The robust heading leaves fewer sequences with the follower behind (reported by data stats).
  EXPECT_LT(behind_robust, behind_reference);
  EXPECT_LE(behind_robust, 3);
}

TEST(Normalize, MirroredCopyIsANormalisedSequenceWithSidesExchanged) {
  SyntheticOptions opt;
  opt.sequences_per_class = 2;
  const NormalizationSpec spec;
  const std::vector<int> partner = MirrorPartners(Skeleton::Sbu15());
  EXPECT_EQ(partner[spec.left_hip], spec.right_hip);
  EXPECT_EQ(partner[spec.right_hip], spec.left_hip);
  EXPECT_EQ(partner[spec.root_joint], spec.root_joint);
  for (const MotionSequence& s : GenerateSyntheticInteractions(opt)) {
    const NormalizedSequence n = Normalize(s, spec);
    const MotionSequence m = MirrorNormalized(n.motion);
    EXPECT_EQ(m.id, s.id + "~mirror");
    // Still normalised: the leader's root at the origin, its hip line along +x at frame 0, and
    // the follower in front.
    const Frames& lead = m.leader_frames();
    EXPECT_NEAR(lead.row(0).segment<3>(3 * spec.root_joint).norm(), 0.0f, 1e-6f);
    EXPECT_GE(lead(0, 3 * spec.right_hip) - lead(0, 3 * spec.left_hip), 0.0f);
    EXPECT_EQ(CheckNormalized(m, spec), CheckNormalized(n.motion, spec));
    // A reflection: the left hand of the copy is the right hand of the original, x negated.
    const int lh = Skeleton::Sbu15().JointIndex("L_HAND");
    const int rh = Skeleton::Sbu15().JointIndex("R_HAND");
    const Frames& f = n.motion.follower_frames();
    const Frames& g = m.follower_frames();
    EXPECT_EQ(g(3, 3 * lh), -f(3, 3 * rh));
    EXPECT_EQ(g(3, 3 * lh + 1), f(3, 3 * rh + 1));
    EXPECT_EQ(g(3, 3 * lh + 2), f(3, 3 * rh + 2));
    // Twice is the original.
    const MotionSequence back = MirrorNormalized(m);
    for (int p = 0; p < 2; ++p) EXPECT_EQ(back.persons[p], n.motion.persons[p]);
  }
  // BVH names pair too; a joint without a counterpart is its own.
  auto rig =
      Skeleton::Create("rig", {"Hips", "LeftUpLeg", "RightUpLeg", "Spine"}, {-1, 0, 0, 0}, {});
  ASSERT_TRUE(rig.ok());
  EXPECT_EQ(MirrorPartners(*rig), (std::vector<int>{0, 2, 1, 3}));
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
