// Choosing the leader (the actor) of a two-person sequence.
//
// Rule: the leader is the person who starts moving first. A person's displacement at frame t is
// the mean over joints of |p(t, j) - p(0, j)| (distance from their own first pose); their onset is
// the first frame at which it exceeds 30% of the larger of the two persons' maximum displacement.
// The earlier onset leads. Equal onsets fall back to more motion in the first half (summed
// frame-to-frame joint displacement over frames 1..ceil(T/2)); a full tie goes to raw person A.
// Deterministic, and independent of units up to the tie-breaks.
//
// Why onset and not "moves most": the one being pushed or kicked often moves more (the whole body
// is displaced), but later. On SBU the onset rule agrees with class-specific cues (the kicker's
// foot rises most; the pusher's, puncher's and giver's hand reaches furthest) far more often than
// the motion-amount rule; `mixmatch-train data stats` prints that agreement per class.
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

// Index (0 = raw person A, 1 = B) of the leader by the rule above.
int ChooseLeader(const MotionSequence& seq);
// First frame at which person p's displacement exceeds `threshold` (num_frames() if never).
int MotionOnset(const MotionSequence& seq, int person, double threshold);
// Motion of person p over frames [1, ceil(T/2)] (the tie-break).
double EarlyMotion(const MotionSequence& seq, int person);

// A class-specific cue for SBU sequences in metres (Y up), used only to check the generic rule:
// kicking (3): whose foot rises most relative to their torso; pushing (4), shaking hands (5),
// exchanging (7), punching (8): whose hand reaches furthest from their torso horizontally.
// Returns -1 for classes without a cue.
int SbuCueLeader(const MotionSequence& seq);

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
    int cue_checked = 0;  // sequences with a class cue (SbuCueLeader)
    int cue_agrees = 0;   // of those, how many the rule chose like the cue
  };
  std::map<int, Counts> per_class;
};

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_LEADER_H_
