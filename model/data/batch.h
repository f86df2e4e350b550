// Batching: padding, masks and length bucketing.
//
// B = batch, T = padded frames, C = 3J coordinates. Batches are time-major like the engine's
// tensors: row t*B + b of a (T*B, C) matrix is item b at frame t. Padded rows are zero and
// mask(t, b) = 0 there; valid frames of item b are [0, lengths[b]).
#ifndef MIXMATCH_MODEL_DATA_BATCH_H_
#define MIXMATCH_MODEL_DATA_BATCH_H_

#include <cstdint>
#include <vector>

#include "model/data/motion.h"

namespace mixmatch {

struct Batch {
  int batch_size = 0;          // B
  int max_len = 0;             // T
  Frames leader;               // (T*B, C)
  Frames follower;             // (T*B, C)
  Eigen::MatrixXf mask;        // (T, B), 1 for valid frames
  std::vector<int> lengths;    // (B)
  std::vector<int> class_ids;  // (B) data set class ids
  std::vector<int> indices;    // (B) indices into the source list
};

// Builds a batch of seqs[indices[b]] (leader and follower of each). pad_to > 0 pads to at least
// that many frames (the reference pads SBU to 46). REQUIRES: all sequences have the same joints.
Batch MakeBatch(const std::vector<MotionSequence>& seqs, const std::vector<int>& indices,
                int pad_to = 0);

// Groups `indices` into batches of at most batch_size whose lengths are close: sorted by length
// (ties by index), cut into consecutive chunks, and the chunk order shuffled with `seed`.
// Every index appears exactly once. Deterministic for a seed.
std::vector<std::vector<int>> BucketByLength(const std::vector<MotionSequence>& seqs,
                                             const std::vector<int>& indices, int batch_size,
                                             uint64_t seed);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_BATCH_H_
