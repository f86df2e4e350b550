#include "model/data/batch.h"

#include <algorithm>
#include <random>

namespace mixmatch {

Batch MakeBatch(const std::vector<MotionSequence>& seqs, const std::vector<int>& indices,
                int pad_to) {
  Batch b;
  b.batch_size = static_cast<int>(indices.size());
  b.max_len = pad_to;
  for (int i : indices) b.max_len = std::max(b.max_len, seqs[i].num_frames());
  const int coords = indices.empty() ? 0 : static_cast<int>(seqs[indices[0]].persons[0].cols());
  const int B = b.batch_size, T = b.max_len;
  b.leader = Frames::Zero(T * B, coords);
  b.follower = Frames::Zero(T * B, coords);
  b.mask = Eigen::MatrixXf::Zero(T, B);
  for (int k = 0; k < B; ++k) {
    const MotionSequence& s = seqs[indices[k]];
    b.lengths.push_back(s.num_frames());
    b.class_ids.push_back(s.class_id);
    b.indices.push_back(indices[k]);
    for (int t = 0; t < s.num_frames(); ++t) {
      b.leader.row(t * B + k) = s.leader_frames().row(t);
      b.follower.row(t * B + k) = s.follower_frames().row(t);
      b.mask(t, k) = 1.0f;
    }
  }
  return b;
}

std::vector<std::vector<int>> BucketByLength(const std::vector<MotionSequence>& seqs,
                                             const std::vector<int>& indices, int batch_size,
                                             uint64_t seed) {
  std::vector<int> order = indices;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    const int la = seqs[a].num_frames(), lb = seqs[b].num_frames();
    return la != lb ? la < lb : a < b;
  });
  std::vector<std::vector<int>> batches;
  for (size_t i = 0; i < order.size(); i += static_cast<size_t>(batch_size)) {
    batches.emplace_back(
        order.begin() + i,
        order.begin() + std::min(order.size(), i + static_cast<size_t>(batch_size)));
  }
  // Fisher-Yates with a fixed engine: identical across platforms for a seed.
  std::mt19937_64 rng(seed);
  for (size_t i = batches.size(); i > 1; --i) {
    std::swap(batches[i - 1], batches[rng() % i]);
  }
  return batches;
}

}  // namespace mixmatch
