#include "model/data/splits.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch {
namespace {

bool Involves(const MotionSequence& s, int subject) {
  return s.subject_a == subject || s.subject_b == subject;
}

std::string PairName(const MotionSequence& s) {
  return absl::StrFormat("s%02ds%02d", s.subject_a, s.subject_b);
}

// Adds sequence i to a validation or test part unless it is an added role-swapped copy: a copy
// trains beside its original or is left out.
void Place(const MotionSequence& s, int i, std::vector<int>* part) {
  if (!s.role_swapped) part->push_back(i);
}

}  // namespace

absl::StatusOr<Split> LeaveOneSubjectOut(const std::vector<MotionSequence>& seqs, int test_subject,
                                         int validation_subject) {
  if (test_subject < 1 || test_subject > kSbuSubjects) {
    return absl::InvalidArgumentError(absl::StrCat("test subject ", test_subject, " not in 1..7"));
  }
  if (validation_subject == 0) validation_subject = test_subject % kSbuSubjects + 1;
  if (validation_subject == test_subject || validation_subject > kSbuSubjects ||
      validation_subject < -1) {
    return absl::InvalidArgumentError(
        absl::StrCat("validation subject ", validation_subject, " is invalid"));
  }
  Split split;
  split.name = absl::StrCat("loso-", test_subject);
  for (int i = 0; i < static_cast<int>(seqs.size()); ++i) {
    if (Involves(seqs[i], test_subject)) {
      Place(seqs[i], i, &split.test);
    } else if (validation_subject > 0 && Involves(seqs[i], validation_subject)) {
      Place(seqs[i], i, &split.validation);
    } else {
      split.train.push_back(i);
    }
  }
  return split;
}

const std::vector<std::string>& SbuPairSet(int k) {
  static const std::vector<std::string> kSets[5] = {
      {"s01s02", "s03s04", "s05s02", "s06s04"},
      {"s02s03", "s02s07", "s03s05", "s05s03"},
      {"s01s03", "s01s07", "s07s01", "s07s03"},
      {"s02s01", "s02s06", "s03s02", "s03s06"},
      {"s04s02", "s04s03", "s04s06", "s06s02", "s06s03"}};
  return kSets[std::clamp(k, 1, 5) - 1];
}

absl::StatusOr<Split> SbuPairFold(const std::vector<MotionSequence>& seqs, int fold,
                                  bool with_validation) {
  if (fold < 1 || fold > 5)
    return absl::InvalidArgumentError(absl::StrCat("fold ", fold, " not in 1..5"));
  const std::vector<std::string>& test = SbuPairSet(fold);
  const std::vector<std::string>& val = SbuPairSet(fold % 5 + 1);
  Split split;
  split.name = absl::StrCat("pairs-", fold);
  for (int i = 0; i < static_cast<int>(seqs.size()); ++i) {
    const std::string pair = PairName(seqs[i]);
    if (std::find(test.begin(), test.end(), pair) != test.end()) {
      Place(seqs[i], i, &split.test);
    } else if (with_validation && std::find(val.begin(), val.end(), pair) != val.end()) {
      Place(seqs[i], i, &split.validation);
    } else {
      split.train.push_back(i);
    }
  }
  return split;
}

}  // namespace mixmatch
