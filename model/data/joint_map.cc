#include "model/data/joint_map.h"

#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

using Entry = std::pair<std::string, std::vector<std::string>>;

// The SBU15 joints from a rig's limb names: L/R shoulder, elbow, hand, hip, knee, foot.
std::vector<Entry> Limbs(const std::string& shoulder, const std::string& elbow,
                         const std::string& hand, const std::string& hip, const std::string& knee,
                         const std::string& foot) {
  std::vector<Entry> e;
  for (const char* side : {"Left", "Right"}) {
    const std::string s = side[0] == 'L' ? "L_" : "R_";
    e.push_back({s + "SHOULDER", {side + shoulder}});
    e.push_back({s + "ELBOW", {side + elbow}});
    e.push_back({s + "HAND", {side + hand}});
    e.push_back({s + "HIP", {side + hip}});
    e.push_back({s + "KNEE", {side + knee}});
    e.push_back({s + "FOOT", {side + foot}});
  }
  return e;
}

JointMap Make(std::string name, double unit, std::vector<Entry> trunk, std::vector<Entry> limbs) {
  JointMap m;
  m.name = std::move(name);
  m.metres_per_unit = unit;
  m.joints = std::move(trunk);
  for (Entry& e : limbs) m.joints.push_back(std::move(e));
  return m;
}

const std::vector<std::string>& SmplNames() {
  static const auto* k = new std::vector<std::string>{
      "pelvis",     "left_hip",    "right_hip",    "spine1",      "left_knee",     "right_knee",
      "spine2",     "left_ankle",  "right_ankle",  "spine3",      "left_foot",     "right_foot",
      "neck",       "left_collar", "right_collar", "head",        "left_shoulder", "right_shoulder",
      "left_elbow", "right_elbow", "left_wrist",   "right_wrist", "left_hand",     "right_hand"};
  return *k;
}

std::vector<Entry> SmplEntries() {
  std::vector<Entry> e = {{"HEAD", {"head"}}, {"NECK", {"neck"}}, {"TORSO", {"spine2"}}};
  for (const char* side : {"left", "right"}) {
    const std::string s = side[0] == 'l' ? "L_" : "R_", p = std::string(side) + "_";
    e.push_back({s + "SHOULDER", {p + "shoulder"}});
    e.push_back({s + "ELBOW", {p + "elbow"}});
    e.push_back({s + "HAND", {p + "wrist"}});
    e.push_back({s + "HIP", {p + "hip"}});
    e.push_back({s + "KNEE", {p + "knee"}});
    e.push_back({s + "FOOT", {p + "ankle"}});
  }
  return e;
}

// "mixamorig:LeftArm" -> "leftarm".
std::string Key(absl::string_view name) {
  if (const size_t colon = name.rfind(':'); colon != absl::string_view::npos) {
    name = name.substr(colon + 1);
  }
  return absl::AsciiStrToLower(name);
}

// The target joints `map` cannot place from `names` ("TORSO (Spine, Spine1)").
std::vector<std::string> Unplaced(const JointMap& map, const std::vector<std::string>& names,
                                  const std::vector<std::string>& target) {
  std::vector<std::string> out;
  for (const std::string& t : target) {
    const Entry* e = nullptr;
    for (const Entry& x : map.joints) {
      if (absl::EqualsIgnoreCase(x.first, t)) e = &x;
    }
    if (e == nullptr) {
      out.push_back(t + " (not in the map)");
      continue;
    }
    std::vector<std::string> lacking;
    for (const std::string& s : e->second) {
      if (FindRigJoint(names, s) < 0) lacking.push_back(s);
    }
    if (!lacking.empty()) out.push_back(absl::StrCat(t, " (", absl::StrJoin(lacking, ", "), ")"));
  }
  return out;
}

absl::StatusOr<Frames> Apply(const Frames& frames, const std::vector<std::string>& names,
                             const std::vector<std::string>& target, const JointMap& map,
                             const std::string& file) {
  if (auto u = Unplaced(map, names, target); !u.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": joints do not match the model's skeleton with the ", map.name,
                     " joint map; cannot place ", absl::StrJoin(u, ", ")));
  }
  Frames out = Frames::Zero(frames.rows(), 3 * static_cast<int>(target.size()));
  for (size_t j = 0; j < target.size(); ++j) {
    for (const Entry& e : map.joints) {
      if (!absl::EqualsIgnoreCase(e.first, target[j])) continue;
      for (const std::string& s : e.second) {
        out.middleCols(3 * j, 3) += frames.middleCols(3 * FindRigJoint(names, s), 3);
      }
      out.middleCols(3 * j, 3) /= static_cast<float>(e.second.size());
      break;
    }
  }
  return out;
}

}  // namespace

int FindRigJoint(const std::vector<std::string>& names, absl::string_view want) {
  const std::string k = Key(want);
  for (int i = 0; i < static_cast<int>(names.size()); ++i) {
    if (Key(names[i]) == k) return i;
  }
  return -1;
}

const std::vector<JointMap>& KnownJointMaps() {
  static const auto* k = [] {
    auto* v = new std::vector<JointMap>;
    v->push_back(Make("cmu", 0.0254 / 0.45,
                      {{"HEAD", {"Head"}}, {"NECK", {"Neck1"}}, {"TORSO", {"Spine", "Spine1"}}},
                      Limbs("Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot")));
    v->push_back(Make("biovision", 0,
                      {{"HEAD", {"Head"}}, {"NECK", {"Neck"}}, {"TORSO", {"Ab", "Chest"}}},
                      Limbs("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle")));
    v->push_back(Make("mixamo", 0, {{"HEAD", {"Head"}}, {"NECK", {"Neck"}}, {"TORSO", {"Spine1"}}},
                      Limbs("Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot")));
    v->push_back(Make("unity", 0,
                      {{"HEAD", {"Head"}}, {"NECK", {"Neck"}}, {"TORSO", {"Spine", "Chest"}}},
                      Limbs("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")));
    JointMap smpl = Make("smpl", 0, SmplEntries(), {});
    smpl.standard_order = SmplNames();
    smpl.unnamed_counts = {24};
    v->push_back(smpl);
    JointMap smplx = smpl;
    smplx.name = "smplx";
    smplx.standard_order.resize(22);  // SMPL-X's first 22 joints are SMPL's body joints
    smplx.unnamed_counts = {22, 55, 127};
    v->push_back(smplx);
    return v;
  }();
  return *k;
}

std::string KnownJointMapNames() {
  std::vector<std::string> n;
  for (const JointMap& m : KnownJointMaps()) n.push_back(m.name);
  return absl::StrJoin(n, ", ");
}

absl::StatusOr<JointMap> ParseJointMap(absl::string_view text, absl::string_view file) {
  JointMap m;
  m.name = std::filesystem::path(std::string(file)).stem().string();
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    if (const size_t hash = line.find('#'); hash != absl::string_view::npos) {
      line = line.substr(0, hash);
    }
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    std::vector<std::string> words =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (words[0] == "name" && words.size() == 2) {
      m.name = words[1];
      continue;
    }
    if (words[0] == "units") {
      double u = 0;
      if (words.size() != 2 || !absl::SimpleAtod(words[1], &u) || !(u > 0) || u > 1e6) {
        return ParseError(file, line_no, "units needs one positive number (metres per unit)");
      }
      m.metres_per_unit = u;
      continue;
    }
    if (words.size() < 3 || words[1] != "=") {
      return ParseError(file, line_no,
                        "expected \"TARGET = SOURCE [SOURCE...]\", \"name NAME\" or \"units M\"");
    }
    for (const Entry& e : m.joints) {
      if (absl::EqualsIgnoreCase(e.first, words[0])) {
        return ParseError(file, line_no, absl::StrCat("target ", words[0], " mapped twice"));
      }
    }
    m.joints.push_back({words[0], std::vector<std::string>(words.begin() + 2, words.end())});
  }
  if (m.joints.empty()) return ParseError(file, line_no, "the map names no joints");
  return m;
}

absl::StatusOr<JointMap> LoadJointMap(const std::string& name_or_path) {
  for (const JointMap& m : KnownJointMaps()) {
    if (m.name == absl::AsciiStrToLower(name_or_path)) return m;
  }
  if (!std::filesystem::exists(name_or_path)) {
    return absl::NotFoundError(absl::StrCat("joint map \"", name_or_path,
                                            "\": neither a known rig (", KnownJointMapNames(),
                                            ") nor a file"));
  }
  auto text = ReadFileToString(name_or_path);
  if (!text.ok()) return text.status();
  return ParseJointMap(*text, name_or_path);
}

const JointMap* DetectJointMap(const std::vector<std::string>& names) {
  for (const JointMap& m : KnownJointMaps()) {
    bool all = true;
    for (const Entry& e : m.joints) {
      for (const std::string& s : e.second) all = all && FindRigJoint(names, s) >= 0;
    }
    if (all) return &m;
  }
  return nullptr;
}

absl::StatusOr<MappedJoints> MapJoints(const Frames& frames, const std::vector<std::string>& names,
                                       const std::vector<std::string>& target, const JointMap* map,
                                       const std::string& file) {
  const int J = static_cast<int>(target.size());
  const int Jf = static_cast<int>(frames.cols() / 3);
  MappedJoints out;
  if (map != nullptr) {
    std::vector<std::string> n = names;
    if (n.empty() && !map->standard_order.empty() &&
        std::find(map->unnamed_counts.begin(), map->unnamed_counts.end(), Jf) !=
            map->unnamed_counts.end()) {
      n = map->standard_order;
      n.resize(Jf);
    }
    auto f = Apply(frames, n, target, *map, file);
    if (!f.ok()) return f.status();
    return MappedJoints{*std::move(f), map->name, map->metres_per_unit};
  }
  if (names.empty()) {
    if (Jf == J) return MappedJoints{frames, "same order", 0};
    for (const JointMap& m : KnownJointMaps()) {
      if (std::find(m.unnamed_counts.begin(), m.unnamed_counts.end(), Jf) !=
          m.unnamed_counts.end()) {
        std::vector<std::string> n = m.standard_order;
        n.resize(Jf);
        auto f = Apply(frames, n, target, m, file);
        if (!f.ok()) return f.status();
        return MappedJoints{*std::move(f), m.name, m.metres_per_unit};
      }
    }
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": ", Jf, " unnamed joints; the model's skeleton has ", J,
                     " (unnamed files of 22, 24, 55 or 127 joints are read as SMPL / SMPL-X)"));
  }
  // The target's own names.
  std::vector<int> pick(J, -1);
  std::vector<std::string> missing;
  for (int j = 0; j < J; ++j) {
    pick[j] = FindRigJoint(names, target[j]);
    if (pick[j] < 0) missing.push_back(target[j]);
  }
  if (missing.empty()) {
    out.frames.resize(frames.rows(), 3 * J);
    for (int j = 0; j < J; ++j) out.frames.middleCols(3 * j, 3) = frames.middleCols(3 * pick[j], 3);
    out.rig = "same names";
    return out;
  }
  for (const JointMap& m : KnownJointMaps()) {
    if (!Unplaced(m, names, target).empty()) continue;
    auto f = Apply(frames, names, target, m, file);
    if (!f.ok()) return f.status();
    return MappedJoints{*std::move(f), m.name, m.metres_per_unit};
  }
  // The closest built-in map, to say what is missing.
  const JointMap* best = nullptr;
  size_t best_missing = 0;
  for (const JointMap& m : KnownJointMaps()) {
    const size_t u = Unplaced(m, names, target).size();
    if (best == nullptr || u < best_missing) best = &m, best_missing = u;
  }
  std::string hint;
  if (best != nullptr && best_missing < static_cast<size_t>(J)) {
    hint = absl::StrCat("; nearest known rig ", best->name, " cannot place ",
                        absl::StrJoin(Unplaced(*best, names, target), ", "));
  }
  return absl::InvalidArgumentError(absl::StrCat(
      file, ": joints do not match the model's skeleton; missing ", absl::StrJoin(missing, ", "),
      hint, " (known rigs: ", KnownJointMapNames(), "; or a map file, --joint-map FILE)"));
}

}  // namespace mixmatch
