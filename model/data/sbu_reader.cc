#include "model/data/sbu_reader.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <system_error>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

namespace fs = std::filesystem;

std::shared_ptr<const Skeleton> SbuSkeleton() {
  // The built-in skeleton is static; share it without ownership.
  static const std::shared_ptr<const Skeleton> kSkeleton(&Skeleton::Sbu15(),
                                                         [](const Skeleton*) {});
  return kSkeleton;
}

// Parses "sXXsYY/CC/NNN" into its numbers.
absl::Status ParseId(absl::string_view id, int* sa, int* sb, int* cls, int* take) {
  std::vector<absl::string_view> parts = absl::StrSplit(id, '/');
  auto bad = [&](absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat(id, ": ", why));
  };
  if (parts.size() != 3) return bad("expected sXXsYY/CC/NNN");
  const absl::string_view pair = parts[0];
  if (pair.size() != 6 || pair[0] != 's' || pair[3] != 's' ||
      !absl::SimpleAtoi(pair.substr(1, 2), sa) || !absl::SimpleAtoi(pair.substr(4, 2), sb) ||
      *sa < 1 || *sa > 7 || *sb < 1 || *sb > 7 || *sa == *sb) {
    return bad("subject pair folder must be sXXsYY with two different subjects 01..07");
  }
  if (parts[1].size() != 2 || !absl::SimpleAtoi(parts[1], cls) || *cls < 1 || *cls > 8) {
    return bad("unknown class folder (expected 01..08)");
  }
  if (parts[2].empty() || !absl::SimpleAtoi(parts[2], take) || *take < 0) {
    return bad("take folder must be a number");
  }
  return absl::OkStatus();
}

bool ParseFloat(absl::string_view s, float* out) {
  s = absl::StripAsciiWhitespace(s);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end;
}

void ApplyAffine(Frames* f, const double scale[3], const double offset[3]) {
  for (Eigen::Index t = 0; t < f->rows(); ++t) {
    for (Eigen::Index c = 0; c < f->cols(); ++c) {
      const int k = static_cast<int>(c % 3);
      (*f)(t, c) = static_cast<float>(offset[k] + scale[k] * static_cast<double>((*f)(t, c)));
    }
  }
}

}  // namespace

const std::vector<std::string>& SbuClassNames() {
  static const std::vector<std::string> kNames = {"approaching", "departing",     "kicking",
                                                  "pushing",     "shaking_hands", "hugging",
                                                  "exchanging",  "punching"};
  return kNames;
}

const std::vector<int>& SbuPaperClasses() {
  static const std::vector<int> kClasses = {3, 4, 5, 6, 7, 8};
  return kClasses;
}

const std::vector<int>& SbuSymmetricClasses() {
  static const std::vector<int> kClasses = {5, 6};
  return kClasses;
}

// metres = offset + scale * raw, per axis (from X = 1280 - 2560 x mm, etc.).
void SbuRawToMetres(Frames* frames) {
  static const double kScale[3] = {-2.56, -1.92, 1.28};
  static const double kOffset[3] = {1.28, 0.96, 0.0};
  ApplyAffine(frames, kScale, kOffset);
}

void SbuMetresToRaw(Frames* frames) {
  static const double kScale[3] = {-1.0 / 2.56, -1.0 / 1.92, 1.0 / 1.28};
  static const double kOffset[3] = {1.28 / 2.56, 0.96 / 1.92, 0.0};
  ApplyAffine(frames, kScale, kOffset);
}

void ConvertSbuUnits(MotionSequence* seq, Units units) {
  if (seq->units == units) return;
  for (Frames& p : seq->persons) {
    if (units == Units::kMetres) {
      SbuRawToMetres(&p);
    } else {
      SbuMetresToRaw(&p);
    }
  }
  seq->units = units;
}

absl::StatusOr<MotionSequence> ParseSbuSequence(absl::string_view text, absl::string_view file,
                                                absl::string_view id, Units units) {
  MotionSequence seq;
  if (absl::Status s = ParseId(id, &seq.subject_a, &seq.subject_b, &seq.class_id, &seq.take);
      !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": ", s.message()));
  }
  seq.id = std::string(id);
  seq.skeleton = SbuSkeleton();
  seq.fps = kSbuFps;
  seq.units = Units::kSbuRaw;

  constexpr int kCoords = kSbuNumJoints * 3;
  std::vector<float> values;  // (T, 90), filled row by row
  int line_no = 0;
  std::vector<absl::string_view> fields;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    fields = absl::StrSplit(line, ',');
    if (static_cast<int>(fields.size()) != kSbuNumColumns) {
      return ParseError(file, line_no,
                        absl::StrCat("expected ", kSbuNumColumns,
                                     " comma-separated columns, found ", fields.size()));
    }
    int frame_index = 0;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(fields[0]), &frame_index)) {
      return ParseError(file, line_no,
                        absl::StrCat("frame index '", fields[0], "' is not an integer"));
    }
    if (!seq.frame_indices.empty() &&
        int64_t{frame_index} != int64_t{seq.frame_indices.back()} + 1) {  // no signed overflow
      return ParseError(
          file, line_no,
          absl::StrCat("frame index ", frame_index, " does not follow ", seq.frame_indices.back()));
    }
    seq.frame_indices.push_back(frame_index);
    for (int c = 1; c < kSbuNumColumns; ++c) {
      float v = 0;
      if (!ParseFloat(fields[c], &v)) {
        return ParseError(file, line_no,
                          absl::StrCat("column ", c + 1, ": '", fields[c], "' is not a number"));
      }
      if (!std::isfinite(v)) {
        return ParseError(file, line_no, absl::StrCat("column ", c + 1, ": non-finite value"));
      }
      values.push_back(v);
    }
  }
  const int frames = static_cast<int>(seq.frame_indices.size());
  if (frames == 0) return ParseError(file, LastLineNumber(text), "no frames");
  for (int p = 0; p < 2; ++p) {
    seq.persons[p].resize(frames, kCoords);
    for (int t = 0; t < frames; ++t) {
      for (int c = 0; c < kCoords; ++c) {
        seq.persons[p](t, c) = values[static_cast<size_t>(t) * 2 * kCoords + p * kCoords + c];
      }
    }
  }
  // The leader rule measures motion; choose it in metres so all axes count alike.
  MotionSequence metric = seq;
  ConvertSbuUnits(&metric, Units::kMetres);
  seq.leader = ChooseLeader(metric);
  if (units == Units::kMetres) {
    seq.persons = std::move(metric.persons);
    seq.units = Units::kMetres;
  }
  return seq;
}

absl::StatusOr<SbuDataset> ReadSbuDataset(const std::string& root, const SbuOptions& options) {
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    return absl::NotFoundError(absl::StrCat(root, ": SBU data set directory not found"));
  }
  LeaderOverrides overrides;
  if (!options.leader_overrides.empty()) {
    absl::StatusOr<std::string> text = ReadFileToString(options.leader_overrides);
    if (!text.ok()) return text.status();
    absl::StatusOr<LeaderOverrides> parsed = ParseLeaderOverrides(*text, options.leader_overrides);
    if (!parsed.ok()) return parsed.status();
    overrides = std::move(*parsed);
  }
  // Collect take folders: root/pair/class/take. Entries that cannot be read are reported in
  // `skipped` and left out (the non-throwing filesystem calls: nothing here may throw).
  SbuDataset out;
  auto subdirs = [&](const fs::path& dir) {
    std::vector<fs::path> found;
    std::error_code e;
    fs::directory_iterator it(dir, e), end;
    if (e) {
      out.skipped.push_back(absl::StrCat(dir.string(), ": ", e.message()));
      return found;
    }
    for (; it != end; it.increment(e)) {
      if (e) {
        out.skipped.push_back(absl::StrCat(dir.string(), ": ", e.message()));
        break;
      }
      std::error_code d;
      const bool is_dir = it->is_directory(d);
      if (d) {
        out.skipped.push_back(absl::StrCat(it->path().string(), ": ", d.message()));
      } else if (is_dir) {
        found.push_back(it->path());
      }
    }
    return found;
  };
  std::vector<std::string> ids;
  for (const fs::path& pair : subdirs(root)) {
    for (const fs::path& cls : subdirs(pair)) {
      for (const fs::path& take : subdirs(cls)) {
        ids.push_back(absl::StrCat(pair.filename().string(), "/", cls.filename().string(), "/",
                                   take.filename().string()));
      }
    }
  }
  std::sort(ids.begin(), ids.end());
  if (ids.empty()) return absl::NotFoundError(absl::StrCat(root, ": no sXXsYY/CC/NNN folders"));

  for (const std::string& id : ids) {
    const std::string file = absl::StrCat(root, "/", id, "/skeleton_pos.txt");
    int sa, sb, cls, take;
    if (absl::Status s = ParseId(id, &sa, &sb, &cls, &take); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(root, "/", s.message()));
    }
    if (!options.classes.empty() &&
        std::find(options.classes.begin(), options.classes.end(), cls) == options.classes.end()) {
      continue;
    }
    absl::StatusOr<std::string> text = ReadFileToString(file);
    if (!text.ok()) return text.status();
    absl::StatusOr<MotionSequence> seq = ParseSbuSequence(*text, file, id, options.units);
    if (!seq.ok()) return seq.status();
    LeaderReport::Counts& counts = out.leader_report.per_class[seq->class_id];
    if (auto it = overrides.find(id); it != overrides.end()) {
      seq->leader = it->second;
      ++counts.overridden;
      overrides.erase(it);
    }
    ++(seq->leader == 0 ? counts.person_a : counts.person_b);
    if (const int cue = SbuCueLeader(*seq); cue >= 0 && seq->units == Units::kMetres) {
      ++counts.cue_checked;
      counts.cue_agrees += cue == seq->leader;
    }
    out.sequences.push_back(std::move(*seq));
  }
  if (!overrides.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(options.leader_overrides, ": override for ",
                                                   overrides.begin()->first,
                                                   " names no sequence in ", root));
  }
  if (options.add_role_swapped) {
    const std::vector<int>& sym = SbuSymmetricClasses();
    const size_t n = out.sequences.size();
    for (size_t i = 0; i < n; ++i) {
      const MotionSequence& s = out.sequences[i];
      if (std::find(sym.begin(), sym.end(), s.class_id) == sym.end()) continue;
      MotionSequence copy = s;
      copy.leader = 1 - s.leader;
      copy.role_swapped = true;
      copy.id += "#swapped";
      out.sequences.push_back(std::move(copy));
    }
  }
  return out;
}

}  // namespace mixmatch
