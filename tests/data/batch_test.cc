#include "model/data/batch.h"

#include <set>

#include "gtest/gtest.h"
#include "model/data/synthetic.h"

namespace mixmatch {
namespace {

std::vector<MotionSequence> Data() {
  SyntheticOptions opt;
  opt.sequences_per_class = 10;
  opt.min_frames = 8;
  opt.max_frames = 30;
  return GenerateSyntheticInteractions(opt);
}

TEST(Batch, PadsTimeMajorWithMask) {
  const std::vector<MotionSequence> seqs = Data();
  const std::vector<int> idx = {3, 0, 7};
  const Batch b = MakeBatch(seqs, idx, /*pad_to=*/32);
  ASSERT_EQ(b.batch_size, 3);
  ASSERT_EQ(b.max_len, 32);
  ASSERT_EQ(b.leader.rows(), 32 * 3);
  for (int k = 0; k < 3; ++k) {
    const MotionSequence& s = seqs[idx[k]];
    EXPECT_EQ(b.lengths[k], s.num_frames());
    EXPECT_EQ(b.class_ids[k], s.class_id);
    for (int t = 0; t < b.max_len; ++t) {
      const bool valid = t < s.num_frames();
      EXPECT_EQ(b.mask(t, k), valid ? 1.0f : 0.0f);
      if (valid) {
        EXPECT_EQ(b.leader.row(t * 3 + k), s.leader_frames().row(t));
        EXPECT_EQ(b.follower.row(t * 3 + k), s.follower_frames().row(t));
      } else {
        EXPECT_EQ(b.leader.row(t * 3 + k).cwiseAbs().sum(), 0.0f);
      }
    }
  }
}

TEST(Batch, BucketingCoversEveryIndexOnceAndIsDeterministic) {
  const std::vector<MotionSequence> seqs = Data();
  std::vector<int> idx;
  for (int i = 0; i < static_cast<int>(seqs.size()); i += 1) idx.push_back(i);
  const auto batches = BucketByLength(seqs, idx, 4, 7);
  std::multiset<int> seen;
  int spread = 0;
  for (const auto& b : batches) {
    EXPECT_LE(b.size(), 4u);
    int lo = 1 << 30, hi = 0;
    for (int i : b) {
      seen.insert(i);
      lo = std::min(lo, seqs[i].num_frames());
      hi = std::max(hi, seqs[i].num_frames());
    }
    spread = std::max(spread, hi - lo);
  }
  EXPECT_EQ(seen.size(), idx.size());
  for (int i : idx) EXPECT_EQ(seen.count(i), 1u);
  // Buckets hold neighbours in length order: the spread within a batch is far below the range.
  EXPECT_LT(spread, 22);
  EXPECT_EQ(batches, BucketByLength(seqs, idx, 4, 7));
  EXPECT_NE(batches, BucketByLength(seqs, idx, 4, 8));
}

}  // namespace
}  // namespace mixmatch
