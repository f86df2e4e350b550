#include "tools/train/motion_command.h"

#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/gan/nearest_neighbour.h"
#include "model/serving/generator_file.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train motion --checkpoint C --sbu DIR --holdout K [--preroll P,...]\n"
    "       mixmatch-train motion --headings --sbu DIR\n"
    "  The first form: paper-comparable validation AFD (subject K) and motion quality of the\n"
    "  model (frame 0 -> 1 jump and later steps over all sequences, bone error and jitter),\n"
    "  once per pre-roll P (default: the model's own).\n"
    "  --headings: the nearest-neighbour baseline (no model) over the 7 leave-one-subject-out\n"
    "  folds under each normalisation, and how far the follower's bearing from the leader\n"
    "  spreads: how much of the AFD a heading costs before any model; beside them the camera's\n"
    "  own frame (not facing-independent) and the spread of the leader-follower line in it.\n";

// The nearest-neighbour baseline's paper-comparable AFD, mean over the 7 leave-one-subject-out
// folds, placed in geo's frame.
absl::StatusOr<double> MeanNeighbourAfd(const gan::TrainConfig& c, const ModelData& geo) {
  double afd = 0;
  for (int fold = 1; fold <= kSbuSubjects; ++fold) {
    auto split = LeaveOneSubjectOut(geo.seqs, fold, /*validation_subject=*/-1);
    if (!split.ok()) return split.status();
    auto f = gan::NeighbourFollowers(geo.seqs, split->train, split->test);
    if (!f.ok()) return f.status();
    afd += PaperAfdOfFollowers(c, geo, split->test, *f).mean_afd / kSbuSubjects;
  }
  return afd;
}

int Headings(const Args& args, std::ostream& out, std::ostream& err) {
  struct Variant {
    const char* name;
    const char* units;
    const char* heading;
    int frames;
  };
  const Variant variants[] = {{"reference, raw units (model version 1)", "sbu_raw", "reference", 1},
                              {"reference, metres", "metres", "reference", 1},
                              {"robust, 1 frame (model version 2)", "metres", "robust", 1},
                              {"robust, 3 frames", "metres", "robust", 3},
                              {"robust, 8 frames", "metres", "robust", 8},
                              {"axis (given the follower's start)", "metres", "axis", 1}};
  out << "nearest-neighbour baseline, paper-comparable AFD, mean over the 7 folds; follower\n"
         "bearing = the angle of the follower's torso around the leader's at frame 0 in the\n"
         "normalised frame (its spread over the 197 sequences)\n";
  out << absl::StrFormat("%-40s %10s %14s %8s\n", "normalisation", "NN AFD", "bearing sd",
                         "behind");
  for (const Variant& v : variants) {
    gan::TrainConfig c;
    c.units = v.units;
    c.heading = v.heading;
    c.heading_frames = v.frames;
    auto geo = LoadModelData(args.Get("sbu"), c);
    if (!geo.ok()) return Fail(err, geo.status());
    auto afd = MeanNeighbourAfd(c, *geo);
    if (!afd.ok()) return Fail(err, afd.status());
    // Bearing in the normalised frame; raw units have y down, so forward is +z there.
    double sum = 0, sum2 = 0;
    const double forward = c.units == "metres" ? -1 : 1;
    for (const MotionSequence& s : geo->seqs) {
      const auto& f = s.follower_frames();
      const double a = std::atan2(f(0, 6), forward * f(0, 8)) * 180 / M_PI;
      sum += a;
      sum2 += a * a;
    }
    const double n = static_cast<double>(geo->seqs.size());
    const double sd = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
    out << absl::StrFormat("%-40s %10.3f %11.1f deg %8d\n", v.name, *afd, sd,
                           geo->unnormalised.size());
  }
  // The camera's own frame (the leader's root subtracted, no rotation): not independent of the
  // world's facing, so no model uses it; it shows what the recording set's fixed layout is worth.
  gan::TrainConfig c;
  c.units = "metres";
  SbuOptions o;
  o.units = Units::kMetres;
  o.classes = c.class_ids;
  auto ds = ReadSbuDataset(args.Get("sbu"), o);
  if (!ds.ok()) return Fail(err, ds.status());
  if (ds->sequences.empty()) return Fail(err, absl::NotFoundError("no sequences"));
  auto geo = NormalizeForModel(ds->sequences, c);  // the paper's reference frame, then re-placed
  if (!geo.ok()) return Fail(err, geo.status());
  auto spec = SpecForSkeleton(*ds->sequences[0].skeleton, Heading::kReference);
  if (!spec.ok()) return Fail(err, spec.status());
  spec->left_hip = spec->right_hip = spec->root_joint;  // a degenerate hip line: no rotation
  double sum = 0, sum2 = 0;
  for (size_t i = 0; i < geo->seqs.size(); ++i) {
    NormalizedSequence n = Normalize(ds->sequences[i], *spec);
    geo->seqs[i] = std::move(n.motion);
    geo->transforms[i] = std::move(n.transforms);
    const auto& f = geo->seqs[i].follower_frames();
    const int r = spec->root_joint;
    // The line from the leader to the follower, as an axis (either may stand on the left).
    const double a = std::fmod(std::atan2(f(0, 3 * r), f(0, 3 * r + 2)) * 180 / M_PI + 360, 180);
    sum += a;
    sum2 += a * a;
  }
  auto afd = MeanNeighbourAfd(c, *geo);
  if (!afd.ok()) return Fail(err, afd.status());
  const double n = static_cast<double>(geo->seqs.size());
  out << absl::StrFormat("%-40s %10.3f\n", "camera frame (no rotation; not served)", *afd);
  out << absl::StrFormat(
      "the line from the leader to the follower at frame 0 in the camera frame: %.1f +- %.1f deg "
      "(sd) from the camera's depth axis (90: across the image)\n",
      sum / n, std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n))));
  return 0;
}

std::string SpreadCm(const eval::Spread& s) {
  return absl::StrFormat("median %.1f p90 %.1f max %.1f cm", 100 * s.median, 100 * s.p90,
                         100 * s.max);
}

}  // namespace

int RunMotionCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv, {"checkpoint", "sbu", "holdout", "preroll"},
                             {"headings", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  if (args->Get("sbu").empty()) {
    err << kUsage;
    return 2;
  }
  if (args->Has("headings")) return Headings(*args, out, err);
  auto holdout = args->GetInt("holdout", 0);
  if (args->Get("checkpoint").empty() || !holdout.ok() || *holdout < 1 || *holdout > kSbuSubjects) {
    err << kUsage;
    return 2;
  }
  auto loaded = serving::ReadGenerator(args->Get("checkpoint"));
  if (!loaded.ok()) return Fail(err, loaded.status());
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  auto geo = LoadModelData(args->Get("sbu"), config);
  if (!geo.ok()) return Fail(err, geo.status());
  auto split = LeaveOneSubjectOut(geo->seqs, *holdout, /*validation_subject=*/-1);
  if (!split.ok()) return Fail(err, split.status());
  std::vector<int> all(geo->seqs.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  std::vector<int> prerolls = {config.generator.preroll};
  if (args->Has("preroll")) {
    prerolls.clear();
    for (absl::string_view p : absl::StrSplit(args->Get("preroll"), ',')) {
      int v = 0;
      if (!absl::SimpleAtoi(p, &v) || v < 0 || v > 64) {
        err << "error: --preroll takes integers in [0, 64]\n";
        return 2;
      }
      prerolls.push_back(v);
    }
  }
  out << absl::StrFormat("%s: units %s, heading %s, exact bones %s; validation subject %d\n",
                         args->Get("checkpoint"), config.units, config.heading,
                         config.generator.exact_bones() ? "on" : "off", *holdout);
  for (int p : prerolls) {
    gan::TrainConfig c = config;
    c.generator.preroll = p;
    auto ev = PaperAfd(c, g, *geo, split->test);
    if (!ev.ok()) return Fail(err, ev.status());
    auto q = MeasureMotion(c, g, *geo, all);
    if (!q.ok()) return Fail(err, q.status());
    auto qv = MeasureMotion(c, g, *geo, split->test);
    if (!qv.ok()) return Fail(err, qv.status());
    out << absl::StrFormat(
        "preroll %d: validation AFD %.3f (paper-comparable), %.3f in metres; start position "
        "error %s; frame 0 -> 1 jump %s (real %s); later steps %s; bone error %.1f mm, jitter "
        "%.1f mm (real %.1f, %.1f)\n",
        p, ev->mean_afd, qv->afd_metres_mean, SpreadCm(q->start_error), SpreadCm(q->start_jump),
        SpreadCm(q->real_start), SpreadCm(q->steps), 1000 * qv->bone_error, 1000 * qv->bone_jitter,
        1000 * qv->real_bone_error, 1000 * qv->real_bone_jitter);
  }
  return 0;
}

}  // namespace mixmatch::tools
