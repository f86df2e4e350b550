// Train / validation / test splits over a list of sequences (indices into it).
//
// Leave-one-subject-out (the paper's protocol): fold k tests on every sequence in which subject
// k takes part; 7 folds for SBU's 7 subjects. The validation carve-out takes the sequences of one
// training subject (by default the next subject, k mod 7 + 1) out of the training set, so model
// selection never sees the test fold. Train, validation and test are disjoint, and no training
// sequence involves the test or the validation subject. Added role-swapped copies
// (MotionSequence::role_swapped) only ever train: a copy whose original trains trains too, the
// others are in no part, so a model is never validated or tested on them.
//
// SBU five-fold pair split (the data set's standard one): fold k tests on the pairs of set k;
// validation uses the pairs of set (k mod 5) + 1.
#ifndef MIXMATCH_MODEL_DATA_SPLITS_H_
#define MIXMATCH_MODEL_DATA_SPLITS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"

namespace mixmatch {

struct Split {
  std::string name;        // e.g. "loso-3"
  std::vector<int> train;  // indices into the sequence list, ascending
  std::vector<int> validation;
  std::vector<int> test;
};

inline constexpr int kSbuSubjects = 7;

// REQUIRES: 1 <= test_subject <= 7. validation_subject: 0 = automatic (next subject),
// -1 = no validation carve-out, else a subject other than the test subject.
absl::StatusOr<Split> LeaveOneSubjectOut(const std::vector<MotionSequence>& seqs, int test_subject,
                                         int validation_subject = 0);

// REQUIRES: 1 <= fold <= 5. with_validation = false leaves the validation pairs in training.
absl::StatusOr<Split> SbuPairFold(const std::vector<MotionSequence>& seqs, int fold,
                                  bool with_validation = true);
// The pairs ("sXXsYY") of the standard set k (1..5).
const std::vector<std::string>& SbuPairSet(int k);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_DATA_SPLITS_H_
