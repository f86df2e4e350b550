// The paper's nearest-neighbour baseline: the reaction to a leader is the follower of the
// training sequence whose leader is nearest.
//
// Distance between two leaders a (Ta, 3J) and b (Tb, 3J): the squared Euclidean distance of the
// whole pose vector (AFD's per-frame measure), averaged over the frames of the longer one, with
// the shorter one extended by repeating its last frame (so length differences count). The
// chosen follower is cut to the query's length, or extended by repeating its last frame.
#ifndef MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_
#define MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_

#include <vector>

#include "model/data/motion.h"

namespace mixmatch::gan {

double LeaderDistance(const Frames& a, const Frames& b);

// For each query seqs[queries[i]], the index (into seqs) of the nearest sequence among
// seqs[pool] (ties: the first in pool), optionally restricted to the query's class.
// REQUIRES: pool is not empty (and holds every query class when same_class).
std::vector<int> NearestLeaders(const std::vector<MotionSequence>& seqs,
                                const std::vector<int>& pool, const std::vector<int>& queries,
                                bool same_class);

// The baseline's follower for a query of `frames` frames from the neighbour's follower.
Frames NeighbourFollower(const MotionSequence& neighbour, int frames);

}  // namespace mixmatch::gan

#endif  // MIXMATCH_MODEL_GAN_NEAREST_NEIGHBOUR_H_
