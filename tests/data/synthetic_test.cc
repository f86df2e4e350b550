#include "model/data/synthetic.h"

#include <cmath>

#include "gtest/gtest.h"
#include "model/data/leader.h"

namespace mixmatch {
namespace {

TEST(Synthetic, DeterministicPerSeed) {
  SyntheticOptions opt;
  const auto a = GenerateSyntheticInteractions(opt);
  const auto b = GenerateSyntheticInteractions(opt);
  ASSERT_EQ(a.size(), 16u);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].persons[1], b[i].persons[1]);
  opt.seed = 2;
  const auto c = GenerateSyntheticInteractions(opt);
  EXPECT_NE(a[0].persons[1].rows() == c[0].persons[1].rows() && a[0].persons[1] == c[0].persons[1],
            true);
}

TEST(Synthetic, PlausibleMotion) {
  SyntheticOptions opt;
  opt.noise_m = 0.0;
  for (const MotionSequence& s : GenerateSyntheticInteractions(opt)) {
    EXPECT_GE(s.num_frames(), opt.min_frames);
    EXPECT_LE(s.num_frames(), opt.max_frames);
    // Without noise every bone keeps its length (float rounding only).
    for (int p = 0; p < 2; ++p) {
      for (const auto& [c, par] : s.skeleton->bones()) {
        auto len = [&](int t) {
          return (s.persons[p].row(t).segment<3>(3 * c) - s.persons[p].row(t).segment<3>(3 * par))
              .norm();
        };
        for (int t = 1; t < s.num_frames(); ++t) ASSERT_NEAR(len(t), len(0), 1e-5f) << s.id;
      }
    }
    // The leader acts first, so the leader rule finds it.
    EXPECT_EQ(ChooseLeader(s), 0) << s.id;
  }
}

TEST(Synthetic, ClassesDifferInTheFollower) {
  SyntheticOptions opt;
  opt.noise_m = 0.0;
  const auto seqs = GenerateSyntheticInteractions(opt);
  // Class 1 steps back (the follower's torso moves), class 2 reaches (the right hand rises).
  for (const MotionSequence& s : seqs) {
    const Frames& f = s.follower_frames();
    const int last = s.num_frames() - 1;
    const float torso_move = (f.row(last).segment<3>(6) - f.row(0).segment<3>(6)).norm();
    const float hand_rise = f(last, 3 * 8 + 1) - f(0, 3 * 8 + 1);
    if (s.class_id == 1) {
      EXPECT_GT(torso_move, 0.1f) << s.id;
    } else {
      EXPECT_LT(torso_move, 1e-4f) << s.id;
      EXPECT_GT(hand_rise, 0.2f) << s.id;
    }
  }
}

}  // namespace
}  // namespace mixmatch
