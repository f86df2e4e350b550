#include "model/data/skeleton.h"

#include <cstring>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

// A joint on a cycle of `parents` (every index valid or -1), or -1 when every chain reaches a
// root. Linear: each joint is walked once.
int FindParentCycle(const std::vector<int>& parents) {
  const int n = static_cast<int>(parents.size());
  std::vector<int> state(n, 0);  // 0 unvisited, 1 on the current walk, 2 reaches a root
  std::vector<int> walk;
  for (int j = 0; j < n; ++j) {
    walk.clear();
    int p = j;
    while (p != -1 && state[p] == 0) {
      state[p] = 1;
      walk.push_back(p);
      p = parents[p];
    }
    if (p != -1 && state[p] == 1) return p;  // back on this walk
    for (int k : walk) state[k] = 2;
  }
  return -1;
}

}  // namespace

absl::StatusOr<Skeleton> Skeleton::Create(std::string name, std::vector<std::string> joint_names,
                                          std::vector<int> parents, std::vector<BodyPart> parts) {
  if (joint_names.empty()) return absl::InvalidArgumentError("skeleton has no joints");
  if (joint_names.size() != parents.size()) {
    return absl::InvalidArgumentError("skeleton: joint names and parents differ in count");
  }
  Skeleton s;
  s.name_ = std::move(name);
  const int n = static_cast<int>(joint_names.size());
  absl::flat_hash_set<absl::string_view> seen;
  for (int j = 0; j < n; ++j) {
    if (parents[j] < -1 || parents[j] >= n || parents[j] == j) {
      return absl::InvalidArgumentError(
          absl::StrCat("skeleton: joint ", joint_names[j], " has invalid parent ", parents[j]));
    }
    if (!seen.insert(joint_names[j]).second) {
      return absl::InvalidArgumentError(absl::StrCat("skeleton: duplicate joint ", joint_names[j]));
    }
  }
  if (const int c = FindParentCycle(parents); c >= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("skeleton: cycle through joint ", joint_names[c]));
  }
  for (int j = 0; j < n; ++j) {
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
    // Joint order of the SBU files; 1-based ids in docs/reference.md are index + 1.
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

std::vector<int> MirrorPartners(const Skeleton& skeleton) {
  static const std::pair<const char*, const char*> kPrefixes[] = {
      {"L_", "R_"}, {"l_", "r_"}, {"Left", "Right"}, {"left", "right"}};
  std::vector<int> partner(skeleton.num_joints());
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    partner[j] = j;
    const std::string& name = skeleton.joint_names()[j];
    for (const auto& [a, b] : kPrefixes) {
      for (const auto& [from, to] : {std::pair{a, b}, std::pair{b, a}}) {
        if (!absl::StartsWith(name, from)) continue;
        const int k = skeleton.JointIndex(absl::StrCat(to, name.substr(strlen(from))));
        if (k >= 0) partner[j] = k;
      }
    }
  }
  return partner;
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
  // Pass 1 collects declarations with their lines; pass 2 resolves names, so joints may be listed
  // in any order (the SBU files list HEAD before its parent NECK).
  struct Decl {
    std::string name, other;  // joint: parent ("-" for the root); part: unused
    std::vector<std::string> joints;
    int line;
  };
  std::string name = "custom";
  std::vector<Decl> joints, parts;
  absl::flat_hash_map<std::string, int> index;  // joint name -> position in `joints`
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
      if (!index.emplace(std::string(tok[1]), static_cast<int>(joints.size())).second) {
        return ParseError(source, line_no, absl::StrCat("duplicate joint ", tok[1]));
      }
      joints.push_back({std::string(tok[1]), std::string(tok[2]), {}, line_no});
    } else if (tok[0] == "part") {
      if (tok.size() < 3) return ParseError(source, line_no, "expected: part NAME JOINT...");
      Decl d{std::string(tok[1]), "", {}, line_no};
      for (size_t i = 2; i < tok.size(); ++i) d.joints.emplace_back(tok[i]);
      parts.push_back(std::move(d));
    } else {
      return ParseError(source, line_no, absl::StrCat("unknown keyword '", tok[0], "'"));
    }
  }
  if (joints.empty()) return ParseError(source, LastLineNumber(text), "no joints declared");
  auto find = [&](const std::string& n) {
    const auto it = index.find(n);
    return it == index.end() ? -1 : it->second;
  };
  std::vector<std::string> names;
  std::vector<int> parents;
  int root_line = 0;
  for (const Decl& d : joints) {
    int parent = -1;
    if (d.other == "-") {
      if (root_line > 0) {
        return ParseError(
            source, d.line,
            absl::StrCat("second root ", d.name, " (first root on line ", root_line, ")"));
      }
      root_line = d.line;
    } else if ((parent = find(d.other)) < 0) {
      return ParseError(source, d.line, absl::StrCat("unknown parent ", d.other, " of ", d.name));
    }
    names.push_back(d.name);
    parents.push_back(parent);
  }
  if (const int c = FindParentCycle(parents); c >= 0) {
    return ParseError(source, joints[c].line,
                      absl::StrCat("parent cycle through ", joints[c].name));
  }
  std::vector<BodyPart> body_parts;
  for (const Decl& d : parts) {
    BodyPart part{d.name, {}};
    for (const std::string& jn : d.joints) {
      const int j = find(jn);
      if (j < 0)
        return ParseError(source, d.line, absl::StrCat("unknown joint ", jn, " in part ", d.name));
      part.joints.push_back(j);
    }
    body_parts.push_back(std::move(part));
  }
  absl::StatusOr<Skeleton> s =
      Skeleton::Create(name, std::move(names), std::move(parents), std::move(body_parts));
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.status().message()));
  return s;
}

absl::StatusOr<Skeleton> ReadSkeletonFile(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseSkeletonText(*text, path);
}

}  // namespace mixmatch
