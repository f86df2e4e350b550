#include "model/eval/physical.h"

#include <cmath>

#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

// One bone of length len along x from joint 0 (origin + offset) to joint 1.
void SetBone(Frames* f, int t, double len, double x0 = 0, double y0 = 0, double z0 = 0) {
  (*f)(t, 0) = x0;
  (*f)(t, 1) = y0;
  (*f)(t, 2) = z0;
  (*f)(t, 3) = x0 + len;
  (*f)(t, 4) = y0;
  (*f)(t, 5) = z0;
}

TEST(BoneLengthErrorTest, ScaledAndJitteringBones) {
  const std::vector<std::pair<int, int>> bones = {{1, 0}};
  Frames truth(4, 6), scaled(4, 6), jitter(4, 6);
  for (int t = 0; t < 4; ++t) {
    SetBone(&truth, t, 0.5, 0.1 * t);
    SetBone(&scaled, t, 0.55);
    SetBone(&jitter, t, t % 2 == 0 ? 0.5 : 0.6);
  }
  const BoneLengthError s = ComputeBoneLengthError(scaled, truth, bones);
  // float coordinates: lengths exact to ~1e-7.
  EXPECT_NEAR(s.mean_abs, 0.05, 1e-6);
  EXPECT_NEAR(s.mean_relative, 0.1, 1e-6);
  EXPECT_NEAR(s.mean_std, 0.0, 1e-6);
  const BoneLengthError j = ComputeBoneLengthError(jitter, truth, bones);
  EXPECT_NEAR(j.mean_abs, 0.05, 1e-6);  // |0| and |0.1| alternate
  EXPECT_NEAR(j.mean_std, 0.05, 1e-6);  // lengths 0.5, 0.6, 0.5, 0.6
  EXPECT_NEAR(ComputeBoneLengthError(truth, truth, bones).mean_abs, 0.0, 1e-7);
}

TEST(FootSlidingTest, SpeedOfFeetOnTheGround) {
  // Joint 0 slides along x at 1 cm per frame on the floor; joint 1 is 30 cm up (never in
  // contact). 15 fps: 0.15 m/s.
  const int T = 6;
  Frames m = Frames::Zero(T, 6);
  for (int t = 0; t < T; ++t) {
    m(t, 0) = 0.01 * t;
    m(t, 4) = 0.3;
  }
  const FootSliding s = ComputeFootSliding(m, std::vector<int>{0, 1});
  EXPECT_EQ(s.steps, 2 * (T - 1));
  EXPECT_EQ(s.contact_steps, T - 1);
  // Tolerance: float32 positions, speeds averaged in double: a few float ulps
  EXPECT_NEAR(s.mean_speed, 0.15, 1e-6);
  EXPECT_DOUBLE_EQ(s.contact_share(), 0.5);
  // Lifting the foot above the threshold at frame 3 removes the steps (2, 3) and (3, 4).
  m(3, 1) = 0.08;
  EXPECT_EQ(ComputeFootSliding(m, std::vector<int>{0, 1}).contact_steps, T - 3);
  // A planted foot does not slide.
  EXPECT_DOUBLE_EQ(ComputeFootSliding(Frames::Zero(T, 6), std::vector<int>{0}).mean_speed, 0.0);
}

TEST(FootJointsTest, Sbu) {
  auto f = FootJoints(Skeleton::Sbu15());
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(*f, (std::vector<int>{11, 14}));
}

TEST(SegmentDistanceTest, KnownCases) {
  const double o[3] = {0, 0, 0}, x1[3] = {1, 0, 0};
  // Perpendicular, crossing over each other 1 apart in z.
  const double a[3] = {0.5, -1, 1}, b[3] = {0.5, 1, 1};
  EXPECT_NEAR(SegmentDistance(o, x1, a, b), 1.0, 1e-12);
  // Parallel, overlapping, 2 apart.
  const double c[3] = {0.2, 2, 0}, d[3] = {3, 2, 0};
  EXPECT_NEAR(SegmentDistance(o, x1, c, d), 2.0, 1e-12);
  // Collinear and disjoint: the gap.
  const double e[3] = {1.5, 0, 0}, f[3] = {4, 0, 0};
  EXPECT_NEAR(SegmentDistance(o, x1, e, f), 0.5, 1e-12);
  // Degenerate: a point against a segment and two points.
  const double p[3] = {0.5, 0.3, 0.4};
  EXPECT_NEAR(SegmentDistance(p, p, o, x1), 0.5, 1e-12);
  EXPECT_NEAR(SegmentDistance(p, p, o, o), std::sqrt(0.25 + 0.09 + 0.16), 1e-12);
  // Endpoint region: the closest points are end points.
  const double g[3] = {2, 1, 0}, h[3] = {3, 2, 0};
  EXPECT_NEAR(SegmentDistance(o, x1, g, h), std::sqrt(2.0), 1e-12);
}

TEST(InterpenetrationTest, OverlappingCapsules) {
  const std::vector<Capsule> caps = {{1, 0, 0.04}};
  Frames a(4, 6), b(4, 6);
  for (int t = 0; t < 4; ++t) {
    SetBone(&a, t, 1.0);
    // Frames 0, 1: B's bone 5 cm from A's (radii 4 + 4 cm: depth 3 cm); frames 2, 3: 1 m away.
    SetBone(&b, t, 1.0, 0.2, t < 2 ? 0.05 : 1.0, 0);
  }
  const Interpenetration r = ComputeInterpenetration(a, b, caps);
  EXPECT_EQ(r.frames, 4);
  EXPECT_EQ(r.penetrating_frames, 2);
  EXPECT_DOUBLE_EQ(r.frame_share, 0.5);
  EXPECT_NEAR(r.mean_depth, 0.03, 1e-6);  // float coordinates
  EXPECT_NEAR(r.max_depth, 0.03, 1e-6);
}

TEST(InterpenetrationTest, SbuCapsules) {
  const std::vector<Capsule> caps = DefaultCapsules(Skeleton::Sbu15());
  ASSERT_EQ(caps.size(), 14u);
  for (const Capsule& c : caps) {
    if (Skeleton::Sbu15().joint_names()[c.child] == "HEAD") {
      EXPECT_DOUBLE_EQ(c.radius, 0.09);
    }
    EXPECT_GT(c.radius, 0.0);
  }
  // A person overlaps itself everywhere; the same person 3 m away does not overlap.
  Frames p = Frames::Zero(2, 45);
  for (int j = 0; j < 15; ++j) {
    p(0, 3 * j + 1) = 0.1f * j;
    p(1, 3 * j + 1) = 0.1f * j;
  }
  Frames far = p;
  for (int j = 0; j < 15; ++j) far.col(3 * j).array() += 3.0f;
  EXPECT_DOUBLE_EQ(ComputeInterpenetration(p, p, caps).frame_share, 1.0);
  EXPECT_DOUBLE_EQ(ComputeInterpenetration(p, far, caps).frame_share, 0.0);
}

TEST(SummarizePhysicalTest, PoolsOverSequences) {
  // Two sequences of a static SBU person: the first follower is its own truth, 3 m from its
  // leader; the second has every bone 10% too long (the pose scaled about joint 0) and stands
  // in its leader.
  const Skeleton& skel = Skeleton::Sbu15();
  Frames p = Frames::Zero(3, 45);
  for (int t = 0; t < 3; ++t) {
    for (int j = 0; j < 15; ++j) p(t, 3 * j + 1) = 0.1f * j;
  }
  Frames far = p;
  for (int j = 0; j < 15; ++j) far.col(3 * j).array() += 3.0f;
  const Frames scaled = (p.array() * 1.1f).matrix();
  const PhysicalSummary s = SummarizePhysical({p, scaled}, {p, p}, {far, p}, skel);
  // Bone error: 0 for the first, 10% for the second: the means are half of that.
  EXPECT_NEAR(s.bone_rel, 0.05, 1e-5);
  EXPECT_NEAR(s.bone_std, 0.0, 1e-6);
  EXPECT_DOUBLE_EQ(s.pen_share, 0.5);  // the 3 frames of the second sequence of 6
  EXPECT_GT(s.pen_depth, 0.0);
  EXPECT_GE(s.pen_max, s.pen_depth - 1e-12);
  EXPECT_DOUBLE_EQ(s.slide_speed, 0.0);  // nobody moves
  EXPECT_GT(s.contact_share, 0.0);
}

}  // namespace
}  // namespace mixmatch::eval
