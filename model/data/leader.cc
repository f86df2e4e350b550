#include "model/data/leader.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "model/util/file.h"

namespace mixmatch {

double EarlyMotion(const MotionSequence& seq, int person) {
  const Frames& p = seq.persons[person];
  const int t_end = (seq.num_frames() + 1) / 2;  // frames 1..ceil(T/2)
  const int joints = seq.num_joints();
  double total = 0;
  for (int t = 1; t <= t_end && t < seq.num_frames(); ++t) {
    for (int j = 0; j < joints; ++j) {
      const float dx = p(t, 3 * j) - p(t - 1, 3 * j);
      const float dy = p(t, 3 * j + 1) - p(t - 1, 3 * j + 1);
      const float dz = p(t, 3 * j + 2) - p(t - 1, 3 * j + 2);
      total += std::sqrt(static_cast<double>(dx) * dx + static_cast<double>(dy) * dy +
                         static_cast<double>(dz) * dz);
    }
  }
  return total;
}

int ChooseLeader(const MotionSequence& seq) {
  return EarlyMotion(seq, 1) > EarlyMotion(seq, 0) ? 1 : 0;
}

absl::StatusOr<LeaderOverrides> ParseLeaderOverrides(absl::string_view text,
                                                     absl::string_view file) {
  LeaderOverrides out;
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = line.substr(0, line.find('#'));
    std::vector<absl::string_view> tok =
        absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
    if (tok.empty()) continue;
    if (tok.size() != 2 || (tok[1] != "A" && tok[1] != "B")) {
      return ParseError(file, line_no, "expected: SEQUENCE_ID A|B");
    }
    if (!out.emplace(std::string(tok[0]), tok[1] == "A" ? 0 : 1).second) {
      return ParseError(file, line_no, absl::StrCat("duplicate override for ", tok[0]));
    }
  }
  return out;
}

}  // namespace mixmatch
