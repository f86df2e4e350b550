#include "model/gan/nearest_neighbour.h"

#include <vector>

#include "gtest/gtest.h"

namespace mixmatch::gan {
namespace {

MotionSequence Seq(int frames, float leader_value, float follower_value, int class_id) {
  MotionSequence s;
  s.class_id = class_id;
  s.persons[0] = Frames::Constant(frames, 6, leader_value);
  s.persons[1] = Frames::Constant(frames, 6, follower_value);
  return s;
}

TEST(NearestNeighbourTest, PicksTheNearestLeaderAndFitsTheLength) {
  const std::vector<MotionSequence> seqs = {Seq(4, 0.0f, 10, 1), Seq(5, 1.0f, 20, 2),
                                            Seq(3, 0.9f, 0, 1)};
  // Query 2 (leader 0.9, class 1) is nearest to sequence 1 (leader 1.0), which is of class 2:
  // the neighbour is the nearest of its own class, sequence 0.
  EXPECT_EQ(NearestLeaders(seqs, {0, 1}, {2}), std::vector<int>({0}));
  // No sequence of the query's class in the pool: -1.
  EXPECT_EQ(NearestLeaders(seqs, {1}, {2}), std::vector<int>({-1}));
  // 6 coordinates of 0.1 difference: 6 * 0.01 per frame.
  EXPECT_NEAR(LeaderDistance(seqs[1].persons[0], seqs[2].persons[0]), 0.06, 1e-6);
  const Frames f = NeighbourFollower(seqs[0], 6);
  ASSERT_EQ(f.rows(), 6);
  EXPECT_EQ(f(5, 0), 10.0f);  // last frame repeated
  EXPECT_EQ(NeighbourFollower(seqs[1], 2).rows(), 2);
}

TEST(NearestNeighbourTest, FollowersNeedTheQueryClassInThePool) {
  std::vector<MotionSequence> seqs = {Seq(4, 0.0f, 10, 1), Seq(5, 1.0f, 20, 2), Seq(3, 0.9f, 0, 1)};
  seqs[2].id = "query";
  auto f = NeighbourFollowers(seqs, {0, 1}, {2});
  ASSERT_TRUE(f.ok()) << f.status();
  ASSERT_EQ(f->size(), 1u);
  EXPECT_EQ((*f)[0].rows(), 3);     // the query's length
  EXPECT_EQ((*f)[0](0, 0), 10.0f);  // sequence 0's follower
  auto none = NeighbourFollowers(seqs, {1}, {2});
  EXPECT_EQ(none.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(none.status().message().find("query"), absl::string_view::npos);
}

}  // namespace
}  // namespace mixmatch::gan
