// A seeded generator of simple two-person interactions on the SBU skeleton, for fast tests.
//
// Two people stand 1.2 m apart facing each other (metres, Y up). In every class the leader
// steps towards the follower and raises the right arm (the reach) early in the sequence.
// The follower reacts a few frames later:
//   class 1 "step_back":  the follower steps back, away from the leader;
//   class 2 "reach_back": the follower raises its right arm to meet the leader's hand.
// Per-sequence randomness: length, reach amplitude and speed, reaction delay, a small facing
// yaw and 1 mm of joint noise. Bone lengths are constant up to that noise (arms rotate about
// the shoulder).
#ifndef MIXMATCH_MODEL_DATA_SYNTHETIC_H_
#define MIXMATCH_MODEL_DATA_SYNTHETIC_H_

#include <cstdint>
#include <string>
#include <vector>

#include "model/data/motion.h"

namespace mixmatch {

struct SyntheticOptions {
  int sequences_per_class = 8;  // per class
  int num_classes = 2;          // 1 or 2 (class ids 1..num_classes)
  int min_frames = 12;
  int max_frames = 24;
  double noise_m = 0.001;  // joint noise, metres
  uint64_t seed = 1;
};

const std::vector<std::string>& SyntheticClassNames();

// Deterministic for a seed. Sequence ids are "syn/CC/NNN"; subject_a = 1, subject_b = 2.
std::vector<MotionSequence> GenerateSyntheticInteractions(const SyntheticOptions& options);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_SYNTHETIC_H_
