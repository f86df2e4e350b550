#include "model/eval/motion_quality.h"

#include "gtest/gtest.h"

namespace mixmatch::eval {
namespace {

TEST(MotionQuality, StepsBoneChangesAndErrors) {
  // Two joints, a bone 1 -> 0; the child moves 0.3 m in x at step 1, then the bone stretches.
  Frames f(3, 6);
  f << 0, 0, 0, 0, 1, 0,    //
      0, 0, 0, 0.3f, 1, 0,  //
      0, 0, 0, 0.3f, 1.5f, 0;
  const std::vector<double> steps = FrameSteps(f);
  ASSERT_EQ(steps.size(), 2u);
  EXPECT_NEAR(steps[0], 0.15, 1e-6);  // mean over the two joints
  EXPECT_NEAR(steps[1], 0.25, 1e-6);
  const std::vector<double> jumps = MaxJointSteps(f);
  EXPECT_NEAR(jumps[0], 0.3, 1e-6);
  // Tolerance: float32 frames: a few ulps of values near 1
  EXPECT_NEAR(jumps[1], 0.5, 1e-6);
  const std::vector<std::pair<int, int>> bones = {{1, 0}};
  const std::vector<double> change = BoneChanges(f, bones);
  // Tolerance: float32 frames: a few ulps of values near 1
  EXPECT_NEAR(change[0], std::sqrt(1.09) - 1, 1e-6);
  // Tolerance: float32 frames: a few ulps of values near 1
  EXPECT_NEAR(change[1], std::sqrt(0.09 + 2.25) - std::sqrt(1.09), 1e-6);
  const std::vector<float> want = {0, 1};
  // Tolerance: float32 frames: a few ulps of values near 1
  EXPECT_NEAR(MaxBoneError(f, bones, want), std::sqrt(2.34) - 1, 1e-6);
}

TEST(MotionQuality, SummarizeUsesNearestRank) {
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(i);
  const Spread s = Summarize(v);
  EXPECT_EQ(s.n, 100);
  EXPECT_EQ(s.median, 50);
  EXPECT_EQ(s.p90, 90);
  EXPECT_EQ(s.p99, 99);
  EXPECT_EQ(s.max, 100);
  EXPECT_EQ(Summarize({}).n, 0);
}

}  // namespace
}  // namespace mixmatch::eval
