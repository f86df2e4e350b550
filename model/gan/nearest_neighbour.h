// The nearest-neighbour baseline: the reaction to a leader is the follower of the training
// sequence of the same class whose leader is nearest. The class is known to every method (the
// model gets it as its label), so the neighbour is searched within it; this is the one
// definition every tool uses. (The paper lists an NN row among earlier methods; its code does
// not produce it, and no definition we tried reproduces its figures: docs/reference.md.)
//
// Distance between two leaders a (Ta, 3J) and b (Tb, 3J): the squared Euclidean distance of the
// whole pose vector (AFD's per-frame measure), averaged over the frames of the longer one, with
// the shorter one extended by repeating its last frame (so length differences count). The
// chosen follower is cut to the query's length, or extended by repeating its last frame.
#ifndef MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_
#define MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_

#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch::gan {

double LeaderDistance(const Frames& a, const Frames& b);

// For each query seqs[queries[i]], the index (into seqs) of the nearest sequence of the query's
// class among seqs[pool] (ties: the first in pool); -1 when the pool has none of that class.
std::vector<int> NearestLeaders(const std::vector<MotionSequence>& seqs,
                                const std::vector<int>& pool, const std::vector<int>& queries);

// The baseline's follower for a query of `frames` frames from the neighbour's follower.
Frames NeighbourFollower(const MotionSequence& neighbour, int frames);

// The baseline's followers of seqs[queries] from the pool (NearestLeaders, then
// NeighbourFollower at each query's length). FailedPrecondition naming the query when the pool
// has no sequence of its class.
absl::StatusOr<std::vector<Frames>> NeighbourFollowers(const std::vector<MotionSequence>& seqs,
                                                       const std::vector<int>& pool,
                                                       const std::vector<int>& queries);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_
