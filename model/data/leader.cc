#include "model/data/leader.h"

#include <algorithm>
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

namespace {

double Displacement(const Frames& p, int t, int joints) {
  double d = 0;
  for (int j = 0; j < joints; ++j) {
    const double dx = p(t, 3 * j) - p(0, 3 * j);
    const double dy = p(t, 3 * j + 1) - p(0, 3 * j + 1);
    const double dz = p(t, 3 * j + 2) - p(0, 3 * j + 2);
    d += std::sqrt(dx * dx + dy * dy + dz * dz);
  }
  return d / joints;
}

}  // namespace

int MotionOnset(const MotionSequence& seq, int person, double threshold) {
  for (int t = 0; t < seq.num_frames(); ++t) {
    if (Displacement(seq.persons[person], t, seq.num_joints()) > threshold) return t;
  }
  return seq.num_frames();
}

int ChooseLeader(const MotionSequence& seq) {
  double max_disp = 0;
  for (int p = 0; p < 2; ++p) {
    for (int t = 0; t < seq.num_frames(); ++t) {
      max_disp = std::max(max_disp, Displacement(seq.persons[p], t, seq.num_joints()));
    }
  }
  const double threshold = 0.3 * max_disp;
  const int onset_a = MotionOnset(seq, 0, threshold), onset_b = MotionOnset(seq, 1, threshold);
  if (onset_a != onset_b) return onset_b < onset_a ? 1 : 0;
  return EarlyMotion(seq, 1) > EarlyMotion(seq, 0) ? 1 : 0;
}

int SbuCueLeader(const MotionSequence& seq) {
  constexpr int kTorso = 2, kLeftHand = 5, kRightHand = 8, kLeftFoot = 11, kRightFoot = 14;
  auto foot_rise = [&](int p) {
    const Frames& f = seq.persons[p];
    double lo = 1e30, hi = -1e30;
    for (int t = 0; t < seq.num_frames(); ++t) {
      const double y =
          std::max(f(t, 3 * kLeftFoot + 1), f(t, 3 * kRightFoot + 1)) - f(t, 3 * kTorso + 1);
      lo = std::min(lo, y);
      hi = std::max(hi, y);
    }
    return hi - lo;
  };
  auto reach = [&](int p) {
    const Frames& f = seq.persons[p];
    double best = 0;
    for (int t = 0; t < seq.num_frames(); ++t) {
      for (int h : {kLeftHand, kRightHand}) {
        const double dx = f(t, 3 * h) - f(t, 3 * kTorso),
                     dz = f(t, 3 * h + 2) - f(t, 3 * kTorso + 2);
        best = std::max(best, std::sqrt(dx * dx + dz * dz));
      }
    }
    return best;
  };
  switch (seq.class_id) {
    case 3:
      return foot_rise(1) > foot_rise(0) ? 1 : 0;
    case 4:
    case 5:
    case 7:
    case 8:
      return reach(1) > reach(0) ? 1 : 0;
    default:
      return -1;
  }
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
