#include "model/data/skeleton.h"

#include <utility>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "model/util/file.h"

namespace mixmatch {

absl::StatusOr<Skeleton> Skeleton::Create(std::string name, std::vector<std::string> joint_names,
                                          std::vector<int> parents, std::vector<BodyPart> parts) {
  if (joint_names.empty()) return absl::InvalidArgumentError("skeleton has no joints");
  if (joint_names.size() != parents.size()) {
    return absl::InvalidArgumentError("skeleton: joint names and parents differ in count");
  }
  Skeleton s;
  s.name_ = std::move(name);
  const int n = static_cast<int>(joint_names.size());
  for (int j = 0; j < n; ++j) {
    if (parents[j] < -1 || parents[j] >= n || parents[j] == j) {
      return absl::InvalidArgumentError(
          absl::StrCat("skeleton: joint ", joint_names[j], " has invalid parent ", parents[j]));
    }
    for (int k = 0; k < j; ++k) {
      if (joint_names[k] == joint_names[j]) {
        return absl::InvalidArgumentError(
            absl::StrCat("skeleton: duplicate joint ", joint_names[j]));
      }
    }
  }
  // Reject cycles: every chain of parents must reach a root within n steps.
  for (int j = 0; j < n; ++j) {
    int p = j, steps = 0;
    while (p != -1 && steps <= n) p = parents[p], ++steps;
    if (p != -1) {
      return absl::InvalidArgumentError(
          absl::StrCat("skeleton: cycle through joint ", joint_names[j]));
    }
    if (parents[j] >= 0) s.bones_.emplace_back(j, parents[j]);
  }
  for (const BodyPart& part : parts) {
    if (part.joints.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("skeleton: part ", part.name, " is empty"));
    }
    for (int j : part.joints) {
      if (j < 0 || j >= n) {
        return absl::InvalidArgumentError(
            absl::StrCat("skeleton: part ", part.name, " names joint index ", j));
      }
    }
  }
  s.joint_names_ = std::move(joint_names);
  s.parents_ = std::move(parents);
  s.parts_ = std::move(parts);
  return s;
}

const Skeleton& Skeleton::Sbu15() {
  static const Skeleton* sbu = [] {
    // Joint order of the SBU files; 1-based ids in NOTES.md are index + 1.
    std::vector<std::string> names = {"HEAD",   "NECK",       "TORSO",   "L_SHOULDER", "L_ELBOW",
                                      "L_HAND", "R_SHOULDER", "R_ELBOW", "R_HAND",     "L_HIP",
                                      "L_KNEE", "L_FOOT",     "R_HIP",   "R_KNEE",     "R_FOOT"};
    std::vector<int> parents = {1, 2, -1, 1, 3, 4, 1, 6, 7, 2, 9, 10, 2, 12, 13};
    std::vector<BodyPart> parts = {{"left_arm", {5, 4, 3}},
                                   {"right_arm", {6, 7, 8}},
                                   {"left_leg", {11, 10, 9}},
                                   {"right_leg", {12, 13, 14}},
                                   {"trunk", {0, 1, 2}}};
    return new Skeleton(*Create("sbu15", std::move(names), std::move(parents), std::move(parts)));
  }();
  return *sbu;
}

int Skeleton::JointIndex(absl::string_view name) const {
  for (int j = 0; j < num_joints(); ++j) {
    if (joint_names_[j] == name) return j;
  }
  return -1;
}

std::string Skeleton::ToText() const {
  std::string out = absl::StrCat("name ", name_, "\n");
  for (int j = 0; j < num_joints(); ++j) {
    absl::StrAppend(&out, "joint ", joint_names_[j], " ",
                    parents_[j] < 0 ? std::string("-") : joint_names_[parents_[j]], "\n");
  }
  for (const BodyPart& p : parts_) {
    absl::StrAppend(&out, "part ", p.name);
    for (int j : p.joints) absl::StrAppend(&out, " ", joint_names_[j]);
    absl::StrAppend(&out, "\n");
  }
  return out;
}

absl::StatusOr<Skeleton> ParseSkeletonText(absl::string_view text, absl::string_view source) {
  std::string name = "custom";
  std::vector<std::string> names;
  std::vector<int> parents;
  std::vector<BodyPart> parts;
  auto find = [&](absl::string_view n) {
    for (size_t j = 0; j < names.size(); ++j) {
      if (names[j] == n) return static_cast<int>(j);
    }
    return -1;
  };
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = line.substr(0, line.find('#'));
    std::vector<absl::string_view> tok =
        absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
    if (tok.empty()) continue;
    if (tok[0] == "name") {
      if (tok.size() != 2) return ParseError(source, line_no, "expected: name NAME");
      name = std::string(tok[1]);
    } else if (tok[0] == "joint") {
      if (tok.size() != 3) return ParseError(source, line_no, "expected: joint NAME PARENT");
      if (find(tok[1]) >= 0)
        return ParseError(source, line_no, absl::StrCat("duplicate joint ", tok[1]));
      int parent = -1;
      if (tok[2] != "-") {
        parent = find(tok[2]);
        if (parent < 0) {
          return ParseError(source, line_no,
                            absl::StrCat("parent ", tok[2], " is not declared before ", tok[1]));
        }
      } else if (!names.empty()) {
        return ParseError(source, line_no, "only the first joint may be the root");
      }
      names.emplace_back(tok[1]);
      parents.push_back(parent);
    } else if (tok[0] == "part") {
      if (tok.size() < 3) return ParseError(source, line_no, "expected: part NAME JOINT...");
      BodyPart part{std::string(tok[1]), {}};
      for (size_t i = 2; i < tok.size(); ++i) {
        const int j = find(tok[i]);
        if (j < 0) return ParseError(source, line_no, absl::StrCat("unknown joint ", tok[i]));
        part.joints.push_back(j);
      }
      parts.push_back(std::move(part));
    } else {
      return ParseError(source, line_no, absl::StrCat("unknown keyword '", tok[0], "'"));
    }
  }
  if (names.empty()) return ParseError(source, line_no, "no joints declared");
  absl::StatusOr<Skeleton> s =
      Skeleton::Create(name, std::move(names), std::move(parents), std::move(parts));
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.status().message()));
  return s;
}

absl::StatusOr<Skeleton> ReadSkeletonFile(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseSkeletonText(*text, path);
}

}  // namespace mixmatch
