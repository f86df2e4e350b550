#include "model/data/motion_io.h"

#include <charconv>
#include <cmath>
#include <map>
#include <system_error>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "model/data/bvh_reader.h"
#include "model/data/leader.h"
#include "model/data/sbu_reader.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

// Frame rates read from files: outside this range a rate is a typo or an attack (a leader at
// 1e-6 fps resampled to 15 fps asks for billions of frames).
constexpr double kMinFps = 0.1, kMaxFps = 10000;
bool FpsInRange(double fps) { return fps >= kMinFps && fps <= kMaxFps; }
std::string FpsRangeText() {
  return absl::StrCat("[", kMinFps, ", ", kMaxFps, "] frames per second");
}

// A finite float, the whole field (surrounding blanks allowed).
bool ParseFloat(absl::string_view s, float* out) {
  s = absl::StripAsciiWhitespace(s);
  if (s.empty()) return false;
  if (s.front() == '+') s.remove_prefix(1);
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end && std::isfinite(*out);
}

// Calls fn(line_number, line) for every line with content (blank lines skipped); stops at the
// first error.
template <typename Fn>
absl::Status ForEachLine(absl::string_view text, Fn fn) {
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    if (absl::Status s = fn(line_no, line); !s.ok()) return s;
  }
  return absl::OkStatus();
}

Frames FromRows(const std::vector<std::vector<float>>& rows, int cols) {
  Frames f(static_cast<Eigen::Index>(rows.size()), cols);
  for (size_t t = 0; t < rows.size(); ++t) {
    for (int c = 0; c < cols; ++c) f(static_cast<Eigen::Index>(t), c) = rows[t][c];
  }
  return f;
}

// ---- SBU text ----

absl::StatusOr<MotionClip> ParseSbuText(absl::string_view text, absl::string_view file,
                                        const MotionReadOptions& options) {
  constexpr int kOne = 1 + kSbuNumJoints * 3;  // 46
  int columns = 0;
  std::vector<std::vector<float>> a, b;
  int last_index = 0;
  absl::Status s = ForEachLine(text, [&](int line_no, absl::string_view line) -> absl::Status {
    std::vector<absl::string_view> fields = absl::StrSplit(line, ',');
    if (!fields.empty() && absl::StripAsciiWhitespace(fields.back()).empty()) fields.pop_back();
    const int n = static_cast<int>(fields.size());
    if (columns == 0) {
      if (n != kOne && n != kSbuNumColumns) {
        return ParseError(file, line_no,
                          absl::StrCat("expected ", kOne, " (one person) or ", kSbuNumColumns,
                                       " (two persons) comma-separated numbers, found ", n));
      }
      columns = n;
    } else if (n != columns) {
      return ParseError(file, line_no,
                        absl::StrCat("expected ", columns, " numbers like line 1, found ", n));
    }
    int index = 0;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(fields[0]), &index)) {
      return ParseError(file, line_no,
                        absl::StrCat("frame index \"", fields[0], "\" is not an integer"));
    }
    if (!a.empty() && int64_t{index} != int64_t{last_index} + 1) {  // no signed overflow
      return ParseError(file, line_no,
                        absl::StrCat("frame index ", index, " does not follow ", last_index));
    }
    last_index = index;
    std::vector<float> ra(kSbuNumJoints * 3), rb;
    if (columns == kSbuNumColumns) rb.resize(kSbuNumJoints * 3);
    for (int i = 1; i < n; ++i) {
      float v;
      if (!ParseFloat(fields[i], &v)) {
        return ParseError(
            file, line_no,
            absl::StrCat("field ", i + 1, " \"", fields[i], "\" is not a finite number"));
      }
      const int k = i - 1;
      if (k < kSbuNumJoints * 3) {
        ra[k] = v;
      } else {
        rb[k - kSbuNumJoints * 3] = v;
      }
    }
    a.push_back(std::move(ra));
    if (!rb.empty()) b.push_back(std::move(rb));
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  if (a.empty()) return ParseError(file, 1, "no frames");
  MotionClip clip;
  clip.joint_names = Skeleton::Sbu15().joint_names();
  clip.parents = Skeleton::Sbu15().parents();
  clip.fps = kSbuFps;
  Frames pa = FromRows(a, kSbuNumJoints * 3);
  SbuRawToMetres(&pa);
  if (b.empty()) {
    clip.leader = std::move(pa);
    return clip;
  }
  Frames pb = FromRows(b, kSbuNumJoints * 3);
  SbuRawToMetres(&pb);
  int leader = options.sbu_leader;
  if (leader < 0 || leader > 1) {
    MotionSequence seq;
    seq.skeleton = std::shared_ptr<const Skeleton>(&Skeleton::Sbu15(), [](const Skeleton*) {});
    seq.persons[0] = pa;
    seq.persons[1] = pb;
    leader = ChooseLeader(seq);
  }
  clip.leader = leader == 0 ? std::move(pa) : std::move(pb);
  clip.follower = leader == 0 ? std::move(pb) : std::move(pa);
  return clip;
}

// ---- CSV ----

absl::StatusOr<MotionClip> ParseCsv(absl::string_view text, absl::string_view file) {
  MotionClip clip;
  bool header_seen = false, two = false;
  std::map<std::string, int> joint_index;  // name -> column block
  // Per frame and person, one row being filled; `seen` counts joints filled.
  std::vector<std::vector<float>> rows[2];
  std::vector<int> seen[2];
  int frame0 = 0, current = -1;
  absl::Status s = ForEachLine(text, [&](int line_no, absl::string_view line) -> absl::Status {
    const absl::string_view trimmed = absl::StripAsciiWhitespace(line);
    if (trimmed.front() == '#') {
      std::vector<absl::string_view> w = absl::StrSplit(trimmed.substr(1), ' ', absl::SkipEmpty());
      if (w.size() == 2 && w[0] == "fps") {
        double fps;
        if (!absl::SimpleAtod(w[1], &fps) || !FpsInRange(fps)) {
          return ParseError(file, line_no, "\"# fps\" needs a number in " + FpsRangeText());
        }
        clip.fps = fps;
      }
      return absl::OkStatus();
    }
    std::vector<absl::string_view> f = absl::StrSplit(line, ',');
    for (auto& x : f) x = absl::StripAsciiWhitespace(x);
    if (!header_seen) {
      if (f.size() == 5 && f[0] == "frame" && f[1] == "joint" && f[2] == "x" && f[3] == "y" &&
          f[4] == "z") {
        two = false;
      } else if (f.size() == 6 && f[0] == "frame" && f[1] == "person" && f[2] == "joint" &&
                 f[3] == "x" && f[4] == "y" && f[5] == "z") {
        two = true;
      } else {
        return ParseError(file, line_no,
                          "expected the header \"frame,joint,x,y,z\" or "
                          "\"frame,person,joint,x,y,z\"");
      }
      header_seen = true;
      return absl::OkStatus();
    }
    const size_t want = two ? 6 : 5;
    if (f.size() != want) {
      return ParseError(file, line_no,
                        absl::StrCat("expected ", want, " fields, found ", f.size()));
    }
    int frame;
    if (!absl::SimpleAtoi(f[0], &frame)) {
      return ParseError(file, line_no, absl::StrCat("frame \"", f[0], "\" is not an integer"));
    }
    int person = 0;
    if (two) {
      if (f[1] == "leader") {
        person = 0;
      } else if (f[1] == "follower") {
        person = 1;
      } else {
        return ParseError(file, line_no,
                          absl::StrCat("person \"", f[1], "\" must be leader or follower"));
      }
    }
    const std::string joint(f[two ? 2 : 1]);
    if (joint.empty()) return ParseError(file, line_no, "empty joint name");
    float xyz[3];
    for (int k = 0; k < 3; ++k) {
      const absl::string_view v = f[(two ? 3 : 2) + k];
      if (!ParseFloat(v, &xyz[k])) {
        return ParseError(
            file, line_no,
            absl::StrCat(std::string(1, "xyz"[k]), " \"", v, "\" is not a finite number"));
      }
    }
    const auto check_complete = [&](int at_line) -> absl::Status {
      const int J = static_cast<int>(clip.joint_names.size());
      for (int p = 0; p < (two ? 2 : 1); ++p) {
        if (seen[p].empty() || seen[p].back() != J) {
          return ParseError(
              file, at_line,
              absl::StrCat("frame ", current, " has ", seen[p].empty() ? 0 : seen[p].back(), " of ",
                           J, " joints",
                           two ? (p == 0 ? " for the leader" : " for the follower") : ""));
        }
      }
      return absl::OkStatus();
    };
    if (current < 0) {
      frame0 = frame;
      current = frame;
    } else if (frame != current) {
      if (int64_t{frame} != int64_t{current} + 1) {  // no signed overflow
        return ParseError(file, line_no,
                          absl::StrCat("frame ", frame, " does not follow frame ", current));
      }
      if (current == frame0) {  // the first frame fixed the joints
        for (int p = 0; p < (two ? 2 : 1); ++p) {
          if (!rows[p].empty()) rows[p][0].resize(3 * clip.joint_names.size());
        }
      }
      if (absl::Status c = check_complete(line_no); !c.ok()) return c;
      current = frame;
    }
    const bool first_frame = current == frame0;
    auto it = joint_index.find(joint);
    if (it == joint_index.end()) {
      if (!first_frame) {
        return ParseError(file, line_no,
                          absl::StrCat("joint \"", joint, "\" is not in frame ", frame0));
      }
      it = joint_index.emplace(joint, static_cast<int>(clip.joint_names.size())).first;
      clip.joint_names.push_back(joint);
    }
    auto& r = rows[person];
    auto& n = seen[person];
    if (r.empty() || static_cast<int>(r.size()) <= current - frame0) {
      r.resize(current - frame0 + 1);
      n.resize(current - frame0 + 1, 0);
    }
    std::vector<float>& row = r[current - frame0];
    const int j = it->second;
    if (static_cast<int>(row.size()) < 3 * (j + 1)) row.resize(3 * (j + 1), NAN);
    if (!std::isnan(row[3 * j])) {
      return ParseError(file, line_no,
                        absl::StrCat("joint \"", joint, "\" repeated in frame ", current));
    }
    for (int k = 0; k < 3; ++k) row[3 * j + k] = xyz[k];
    ++n[current - frame0];
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  if (!header_seen || current < 0) return ParseError(file, LastLineNumber(text), "no frames");
  const int J = static_cast<int>(clip.joint_names.size());
  for (int p = 0; p < (two ? 2 : 1); ++p) {
    const int T = current - frame0 + 1;
    if (static_cast<int>(seen[p].size()) != T || seen[p].back() != J) {
      return ParseError(
          file, LastLineNumber(text),
          absl::StrCat("frame ", current, " is incomplete",
                       two ? (p == 0 ? " for the leader" : " for the follower") : ""));
    }
    for (auto& row : rows[p]) row.resize(3 * J);
  }
  clip.leader = FromRows(rows[0], 3 * J);
  if (two) clip.follower = FromRows(rows[1], 3 * J);
  return clip;
}

// ---- JSON ----

// "json: ... at byte N" -> "file:line: ...".
absl::Status JsonSyntaxError(absl::string_view text, absl::string_view file,
                             const absl::Status& s) {
  const absl::string_view m = s.message();
  const size_t at = m.rfind(" at byte ");
  size_t offset = 0;
  if (at == absl::string_view::npos || !absl::SimpleAtoi(m.substr(at + 9), &offset)) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": ", m));
  }
  int line = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) line += text[i] == '\n';
  return ParseError(file, line, m.substr(0, at));
}

absl::StatusOr<Frames> JsonFrames(const Json& a, absl::string_view file, const char* key,
                                  int cols) {
  auto bad = [&](const std::string& where, absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": ", key, where, ": ", what));
  };
  if (!a.is_array()) return bad("", "must be an array of frames");
  Frames f(static_cast<Eigen::Index>(a.items().size()), cols);
  for (size_t t = 0; t < a.items().size(); ++t) {
    const Json& row = a.items()[t];
    if (!row.is_array() || static_cast<int>(row.items().size()) != cols) {
      return bad(absl::StrCat("[", t, "]"), absl::StrCat("must be an array of ", cols, " numbers"));
    }
    for (int c = 0; c < cols; ++c) {
      const Json& v = row.items()[c];
      if (!v.is_number() || !std::isfinite(v.as_number()) || std::abs(v.as_number()) > 3.4e38) {
        return bad(absl::StrCat("[", t, "][", c, "]"), "is not a finite number");
      }
      f(static_cast<Eigen::Index>(t), c) = static_cast<float>(v.as_number());
    }
  }
  return f;
}

absl::StatusOr<MotionClip> ParseJsonMotion(absl::string_view text, absl::string_view file) {
  auto j = Json::Parse(text);
  if (!j.ok()) return JsonSyntaxError(text, file, j.status());
  auto bad = [&](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": ", what));
  };
  if (!j->is_object()) return bad("must be a JSON object");
  MotionClip clip;
  const Json* leader = j->find("leader");
  if (leader == nullptr || !leader->is_array() || leader->items().empty() ||
      !leader->items()[0].is_array()) {
    return bad("needs a non-empty \"leader\" array of frames");
  }
  const int cols = static_cast<int>(leader->items()[0].items().size());
  if (cols == 0 || cols % 3 != 0) {
    return bad(absl::StrCat("leader[0]: needs 3J numbers, found ", cols));
  }
  auto lf = JsonFrames(*leader, file, "leader", cols);
  if (!lf.ok()) return lf.status();
  clip.leader = *std::move(lf);
  if (const Json* fo = j->find("follower"); fo != nullptr && !fo->is_null()) {
    auto ff = JsonFrames(*fo, file, "follower", cols);
    if (!ff.ok()) return ff.status();
    if (ff->rows() != 0 && ff->rows() != clip.leader.rows()) {
      return bad(absl::StrCat("follower: ", ff->rows(), " frames but the leader has ",
                              clip.leader.rows()));
    }
    clip.follower = *std::move(ff);
  }
  const int J = cols / 3;
  if (const Json* names = j->find("joints"); names != nullptr) {
    if (!names->is_array() || static_cast<int>(names->items().size()) != J) {
      return bad(absl::StrCat("joints: must be an array of ", J, " names"));
    }
    for (size_t i = 0; i < names->items().size(); ++i) {
      if (!names->items()[i].is_string() || names->items()[i].as_string().empty()) {
        return bad(absl::StrCat("joints[", i, "]: must be a non-empty string"));
      }
      clip.joint_names.push_back(names->items()[i].as_string());
    }
  } else if (J == kSbuNumJoints) {
    clip.joint_names = Skeleton::Sbu15().joint_names();
  }
  if (const Json* parents = j->find("parents"); parents != nullptr) {
    if (!parents->is_array() || static_cast<int>(parents->items().size()) != J) {
      return bad(absl::StrCat("parents: must be an array of ", J, " integers"));
    }
    for (size_t i = 0; i < parents->items().size(); ++i) {
      const Json& p = parents->items()[i];
      if (!p.is_number() || p.as_number() != std::floor(p.as_number()) || p.as_number() < -1 ||
          p.as_number() >= J) {
        return bad(absl::StrCat("parents[", i, "]: must be -1 or a joint index below ", J));
      }
      clip.parents.push_back(static_cast<int>(p.as_number()));
    }
  }
  if (const Json* fps = j->find("fps"); fps != nullptr) {
    if (!fps->is_number() || !FpsInRange(fps->as_number())) {
      return bad("fps: must be a number in " + FpsRangeText());
    }
    clip.fps = fps->as_number();
  }
  if (const Json* u = j->find("units"); u != nullptr) {
    if (!u->is_string() || (u->as_string() != "metres" && u->as_string() != "sbu_raw")) {
      return bad("units: must be \"metres\" or \"sbu_raw\"");
    }
    if (u->as_string() == "sbu_raw") {
      SbuRawToMetres(&clip.leader);
      if (clip.has_follower()) SbuRawToMetres(&clip.follower);
    }
  }
  return clip;
}

absl::StatusOr<MotionClip> ParseBvhMotion(absl::string_view text, absl::string_view file,
                                          const MotionReadOptions& options) {
  BvhOptions bo;
  bo.scale = options.bvh_scale;
  auto bvh = ParseBvh(text, file, bo);
  if (!bvh.ok()) return bvh.status();
  MotionClip clip;
  clip.joint_names = bvh->skeleton->joint_names();
  clip.parents = bvh->skeleton->parents();
  if (!FpsInRange(bvh->fps())) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": Frame Time ", bvh->frame_time,
                                                   " s is a rate outside ", FpsRangeText()));
  }
  clip.fps = bvh->fps();
  clip.leader = std::move(bvh->positions);
  return clip;
}

absl::Status CheckShapes(const MotionClip& clip, bool need_names) {
  if (clip.leader.rows() == 0 || clip.leader.cols() == 0 || clip.leader.cols() % 3 != 0) {
    return absl::InvalidArgumentError("motion: the leader needs T >= 1 frames of 3J values");
  }
  if (clip.has_follower() &&
      (clip.follower.rows() != clip.leader.rows() || clip.follower.cols() != clip.leader.cols())) {
    return absl::InvalidArgumentError(absl::StrCat("motion: follower is ", clip.follower.rows(),
                                                   " x ", clip.follower.cols(), ", leader ",
                                                   clip.leader.rows(), " x ", clip.leader.cols()));
  }
  if (need_names && static_cast<int>(clip.joint_names.size()) != clip.num_joints()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "motion: ", clip.joint_names.size(), " joint names for ", clip.num_joints(), " joints"));
  }
  if (!clip.parents.empty() && static_cast<int>(clip.parents.size()) != clip.num_joints()) {
    return absl::InvalidArgumentError("motion: parents must have one entry per joint");
  }
  return absl::OkStatus();
}

}  // namespace

std::string MotionToCsv(const MotionSequence& seq) {
  std::string out = "frame,person,joint,x,y,z\n";
  const auto& names = seq.skeleton->joint_names();
  const char* roles[2] = {"leader", "follower"};
  for (int t = 0; t < seq.num_frames(); ++t) {
    for (int r = 0; r < 2; ++r) {
      const Frames& p = r == 0 ? seq.leader_frames() : seq.follower_frames();
      for (int j = 0; j < seq.num_joints(); ++j) {
        absl::StrAppend(&out, absl::StrFormat("%d,%s,%s,%.6g,%.6g,%.6g\n", t, roles[r], names[j],
                                              p(t, 3 * j), p(t, 3 * j + 1), p(t, 3 * j + 2)));
      }
    }
  }
  return out;
}

Json MotionToJson(const MotionSequence& seq) {
  Json j = Json::Object();
  j.set("id", seq.id);
  j.set("class_id", seq.class_id);
  j.set("fps", seq.fps);
  j.set("units", seq.units == Units::kMetres ? "metres" : "sbu_raw");
  Json names = Json::Array(), parents = Json::Array();
  for (const std::string& n : seq.skeleton->joint_names()) names.push_back(n);
  for (int p : seq.skeleton->parents()) parents.push_back(p);
  j.set("joints", std::move(names));
  j.set("parents", std::move(parents));
  auto frames = [](const Frames& f) {
    Json rows = Json::Array();
    for (Eigen::Index t = 0; t < f.rows(); ++t) {
      Json row = Json::Array();
      for (Eigen::Index c = 0; c < f.cols(); ++c) row.push_back(static_cast<double>(f(t, c)));
      rows.push_back(std::move(row));
    }
    return rows;
  };
  j.set("leader", frames(seq.leader_frames()));
  j.set("follower", frames(seq.follower_frames()));
  return j;
}

absl::StatusOr<MotionFormat> MotionFormatForPath(absl::string_view path) {
  const std::string lower = absl::AsciiStrToLower(path);
  if (absl::EndsWith(lower, ".txt")) return MotionFormat::kSbuText;
  if (absl::EndsWith(lower, ".csv")) return MotionFormat::kCsv;
  if (absl::EndsWith(lower, ".json")) return MotionFormat::kJson;
  if (absl::EndsWith(lower, ".bvh")) return MotionFormat::kBvh;
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": unknown motion format (expected .txt (SBU), .csv, .json or .bvh)"));
}

absl::string_view MotionFormatName(MotionFormat format) {
  switch (format) {
    case MotionFormat::kSbuText:
      return "sbu";
    case MotionFormat::kCsv:
      return "csv";
    case MotionFormat::kJson:
      return "json";
    case MotionFormat::kBvh:
      return "bvh";
  }
  return "?";
}

absl::StatusOr<MotionClip> ParseMotion(absl::string_view text, absl::string_view file,
                                       MotionFormat format, const MotionReadOptions& options) {
  switch (format) {
    case MotionFormat::kSbuText:
      return ParseSbuText(text, file, options);
    case MotionFormat::kCsv:
      return ParseCsv(text, file);
    case MotionFormat::kJson:
      return ParseJsonMotion(text, file);
    case MotionFormat::kBvh:
      return ParseBvhMotion(text, file, options);
  }
  return absl::InvalidArgumentError("unknown motion format");
}

absl::StatusOr<MotionClip> ReadMotionFile(const std::string& path,
                                          const MotionReadOptions& options) {
  auto format = MotionFormatForPath(path);
  if (!format.ok()) return format.status();
  auto text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseMotion(*text, path, *format, options);
}

absl::StatusOr<std::string> FormatMotion(const MotionClip& clip, MotionFormat format) {
  const int T = clip.num_frames(), J = clip.num_joints();
  std::string out;
  switch (format) {
    case MotionFormat::kBvh:
      return absl::InvalidArgumentError("motion: BVH output is not supported (.txt, .csv, .json)");
    case MotionFormat::kSbuText: {
      if (absl::Status s = CheckShapes(clip, false); !s.ok()) return s;
      if (J != kSbuNumJoints) {
        return absl::InvalidArgumentError(
            absl::StrCat("motion: SBU text needs ", kSbuNumJoints, " joints, the clip has ", J));
      }
      Frames a = clip.leader, b = clip.follower;
      SbuMetresToRaw(&a);
      if (clip.has_follower()) SbuMetresToRaw(&b);
      for (int t = 0; t < T; ++t) {
        absl::StrAppend(&out, t + 1);
        for (int c = 0; c < 3 * J; ++c) absl::StrAppend(&out, absl::StrFormat(",%.9g", a(t, c)));
        if (clip.has_follower()) {
          for (int c = 0; c < 3 * J; ++c) absl::StrAppend(&out, absl::StrFormat(",%.9g", b(t, c)));
        }
        out += "\n";
      }
      return out;
    }
    case MotionFormat::kCsv: {
      if (absl::Status s = CheckShapes(clip, true); !s.ok()) return s;
      if (clip.fps > 0) absl::StrAppend(&out, absl::StrFormat("# fps %.17g\n", clip.fps));
      const bool two = clip.has_follower();
      out += two ? "frame,person,joint,x,y,z\n" : "frame,joint,x,y,z\n";
      for (int t = 0; t < T; ++t) {
        for (int p = 0; p < (two ? 2 : 1); ++p) {
          const Frames& f = p == 0 ? clip.leader : clip.follower;
          for (int j = 0; j < J; ++j) {
            absl::StrAppend(&out, t, ",", two ? (p == 0 ? "leader," : "follower,") : "",
                            clip.joint_names[j],
                            absl::StrFormat(",%.9g,%.9g,%.9g\n", f(t, 3 * j), f(t, 3 * j + 1),
                                            f(t, 3 * j + 2)));
          }
        }
      }
      return out;
    }
    case MotionFormat::kJson: {
      if (absl::Status s = CheckShapes(clip, true); !s.ok()) return s;
      Json names = Json::Array(), parents = Json::Array();
      for (const std::string& n : clip.joint_names) names.push_back(n);
      for (int p : clip.parents) parents.push_back(p);
      // A clip of unknown rate (fps 0: a JSON file without "fps") is written without one.
      absl::StrAppend(&out, "{", clip.fps > 0 ? absl::StrFormat("\"fps\": %.17g, ", clip.fps) : "",
                      "\"units\": \"metres\",\n \"joints\": ", names.Dump(), ",\n");
      if (!clip.parents.empty()) absl::StrAppend(&out, " \"parents\": ", parents.Dump(), ",\n");
      auto frames = [&](const char* key, const Frames& f) {
        absl::StrAppend(&out, " \"", key, "\": [");
        for (int t = 0; t < T; ++t) {
          absl::StrAppend(&out, t == 0 ? "\n  [" : ",\n  [");
          for (int c = 0; c < 3 * J; ++c) {
            absl::StrAppend(&out, c == 0 ? "" : ", ", absl::StrFormat("%.9g", f(t, c)));
          }
          out += "]";
        }
        out += "]";
      };
      frames("leader", clip.leader);
      if (clip.has_follower()) {
        out += ",\n";
        frames("follower", clip.follower);
      }
      out += "}\n";
      return out;
    }
  }
  return absl::InvalidArgumentError("unknown motion format");
}

absl::Status WriteMotionFile(const std::string& path, const MotionClip& clip) {
  auto format = MotionFormatForPath(path);
  if (!format.ok()) return format.status();
  auto text = FormatMotion(clip, *format);
  if (!text.ok()) {
    return absl::Status(text.status().code(), absl::StrCat(path, ": ", text.status().message()));
  }
  return WriteFileAtomic(path, *text);
}

}  // namespace mixmatch
