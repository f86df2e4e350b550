// Choosing the leader (the actor) of a two-person sequence.
//
// Rule: the leader is the person who moves more in the first half of the sequence. Motion is the
// summed frame-to-frame displacement of all joints, sum_{t=1..ceil(T/2)} sum_j |p(t,j) - p(t-1,j)|,
// in the sequence's own coordinates. The actor of SBU's interactions (the one who kicks, pushes,
// punches, offers the hand or the object, approaches or departs) starts the interaction, so most of
// the early motion is theirs; the reaction comes later. Ties go to raw person A. Deterministic.
//
// An override file fixes the choice for listed sequences:
//   # comment
//   s01s02/03/001 B
#ifndef MIXMATCH_MODEL_DATA_LEADER_H_
#define MIXMATCH_MODEL_DATA_LEADER_H_

#include <map>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/data/motion.h"

namespace mixmatch {

// Index (0 = raw person A, 1 = B) of the person who moves more in the first half.
int ChooseLeader(const MotionSequence& seq);
// Motion (as above) of person p over frames [1, ceil(T/2)].
double EarlyMotion(const MotionSequence& seq, int person);

// id -> leader index. Errors name the file and line.
using LeaderOverrides = absl::flat_hash_map<std::string, int>;
absl::StatusOr<LeaderOverrides> ParseLeaderOverrides(absl::string_view text,
                                                     absl::string_view file);

// How often each raw person was chosen, per class id.
struct LeaderReport {
  struct Counts {
    int person_a = 0;
    int person_b = 0;
    int overridden = 0;
  };
  std::map<int, Counts> per_class;
};

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_LEADER_H_
