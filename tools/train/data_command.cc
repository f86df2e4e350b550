#include "tools/train/data_command.h"

#include <algorithm>
#include <chrono>

#include "absl/strings/str_cat.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/data/stats.h"
#include "model/util/file.h"
#include "tools/train/command.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage:\n"
    "  mixmatch-train data stats --sbu DIR [--json] [--leader-overrides FILE] [--role-swap]\n"
    "  mixmatch-train data export --sbu DIR --id sXXsYY/CC/NNN [--format csv|json]\n"
    "                             [--units metres|raw] [--normalized] [--out FILE]\n";

absl::StatusOr<SbuDataset> Load(const Args& args) {
  SbuOptions options;
  options.leader_overrides = args.Get("leader-overrides");
  options.add_role_swapped = args.Has("role-swap");
  if (args.Get("units", "metres") == "raw") options.units = Units::kSbuRaw;
  return ReadSbuDataset(args.Get("sbu"), options);
}

int Stats(const Args& args, std::ostream& out, std::ostream& err) {
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<SbuDataset> data = Load(args);
  if (!data.ok()) {
    err << "error: " << data.status().message() << "\n";
    return 1;
  }
  const double load_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  Json stats =
      DatasetStats(data->sequences, data->leader_report, SbuClassNames(), SbuPaperClasses());
  stats.set("load_seconds", load_s);
  // Sequences whose normalisation still puts the follower behind the leader, per heading
  // (metres for the robust one, whose facing check is in metres).
  Json unnormalised = Json::Object();
  std::string unnormalised_text;
  for (Heading h : {Heading::kReference, Heading::kRobust}) {
    auto spec = SpecForSkeleton(Skeleton::Sbu15(), h);
    if (!spec.ok()) break;
    Json list = Json::Array();
    for (const MotionSequence& s : data->sequences) {
      // Approaching and departing (1, 2) do not face each other; the check is for 3..8.
      const auto& paper = SbuPaperClasses();
      if (std::find(paper.begin(), paper.end(), s.class_id) == paper.end()) continue;
      MotionSequence m = s;
      ConvertSbuUnits(&m, Units::kMetres);
      const std::string why = CheckNormalized(Normalize(m, *spec).motion, *spec);
      if (why.empty()) continue;
      list.push_back(absl::StrCat(s.id, ": ", why));
      absl::StrAppend(&unnormalised_text, "  ", HeadingName(h), " heading: ", s.id, ": ", why,
                      "\n");
    }
    unnormalised.set(HeadingName(h), std::move(list));
  }
  stats.set("cannot_normalise", std::move(unnormalised));
  Json skipped = Json::Array();
  std::string skipped_text;
  for (const std::string& e : data->skipped) {
    skipped.push_back(e);
    absl::StrAppend(&skipped_text, "  skipped ", e, "\n");
  }
  stats.set("skipped", std::move(skipped));
  if (args.Has("json")) {
    out << stats.Dump(2) << "\n";
  } else {
    out << FormatDatasetStats(stats)
        << (unnormalised_text.empty()
                ? std::string("normalisation: every follower is in front of its leader\n")
                : "sequences of classes 3..8 that cannot be normalised (follower behind the "
                  "leader):\n" +
                      unnormalised_text)
        << (skipped_text.empty() ? "" : "folder entries that could not be read:\n" + skipped_text)
        << absl::StrCat("loaded in ", load_s, " s\n");
  }
  return 0;
}

int Export(const Args& args, std::ostream& out, std::ostream& err) {
  const std::string id = args.Get("id"), format = args.Get("format", "csv");
  if (id.empty() || (format != "csv" && format != "json")) {
    err << kUsage;
    return 2;
  }
  absl::StatusOr<SbuDataset> data = Load(args);
  if (!data.ok()) {
    err << "error: " << data.status().message() << "\n";
    return 1;
  }
  for (const MotionSequence& s : data->sequences) {
    if (s.id != id) continue;
    MotionSequence seq = s;
    if (args.Has("normalized")) seq = Normalize(s, NormalizationSpec{}).motion;
    const std::string text = format == "csv" ? MotionToCsv(seq) : MotionToJson(seq).Dump() + "\n";
    const std::string path = args.Get("out", "-");
    if (path == "-") {
      out << text;
      return 0;
    }
    if (absl::Status st = WriteFileAtomic(path, text); !st.ok()) {
      err << "error: " << st.message() << "\n";
      return 1;
    }
    return 0;
  }
  err << "error: no sequence " << id << " in " << args.Get("sbu") << "\n";
  return 1;
}

}  // namespace

int RunDataCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  if (argv.empty() || argv[0] == "--help" || argv[0] == "help") {
    (argv.empty() ? err : out) << kUsage;
    return argv.empty() ? 2 : 0;
  }
  const std::vector<std::string> rest(argv.begin() + 1, argv.end());
  FlagSpec spec;
  spec.values = {"sbu", "leader-overrides", "id", "format", "units", "out"};
  spec.switches = {"json", "role-swap", "normalized"};
  absl::StatusOr<Args> args = ParsedArgs::Parse(rest, spec);
  if (!args.ok()) {
    err << "error: " << args.status().message() << "\n" << kUsage;
    return 2;
  }
  if (!args->Has("sbu")) {
    err << "error: --sbu DIR is required\n" << kUsage;
    return 2;
  }
  if (argv[0] == "stats") return Stats(*args, out, err);
  if (argv[0] == "export") return Export(*args, out, err);
  err << "error: unknown data command '" << argv[0] << "'\n" << kUsage;
  return 2;
}

}  // namespace mixmatch::tools
