#include "tools/train/evaluate_command.h"

#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/data/sbu_reader.h"
#include "model/data/synthetic.h"
#include "model/eval/diversity.h"
#include "model/eval/fid.h"
#include "model/eval/paper_tables.h"
#include "model/eval/physical.h"
#include "model/eval/pose_metrics.h"
#include "model/eval/recognizer.h"
#include "model/gan/trainer.h"
#include "model/serving/generator_file.h"
#include "model/util/json.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"
#include "tools/train/strips.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train evaluate --checkpoint FILE (--sbu DIR --fold K | --synthetic)\n"
    "                               [--split validation|test] [--recognizer FILE] [--json]\n"
    "                               [--pictures DIR] [--follower-bones rest|recorded]\n"
    "  --follower-bones (exact-bones models): rest (default) gives every follower the model's\n"
    "  typical skeleton; recorded gives each the recorded follower's bone lengths, as a client\n"
    "  that sends its character's Rig.bone_lengths (and as in training).\n";

// The paper's AFD (Table 1, "OURS") for SBU classes 3..8.
const std::map<int, double>& PaperAfd() {
  static const auto* m = [] {
    auto* afd = new std::map<int, double>;
    const eval::paper::Row* ours = eval::paper::FindRow(eval::paper::Table1Afd(), "OURS");
    for (size_t k = 0; k < eval::paper::kSbuClassIds.size(); ++k) {
      (*afd)[eval::paper::kSbuClassIds[k]] = ours->values[k];
    }
    return afd;
  }();
  return *m;
}

Json ByClass(const eval::ClassMeans& m, const std::vector<std::string>& names, double scale = 1) {
  Json j = Json::Object();
  for (size_t k = 0; k < m.mean.size(); ++k) j.set(names[k], NumberOrNull(m.mean[k] * scale));
  j.set("mean", m.mean_of_classes * scale);  // the one mean: of the classes
  j.set("mean_over_sequences", m.mean_all * scale);
  return j;
}

nn::MatD Rows(const nn::MatD& m, const std::vector<int>& class_of, int c) {
  std::vector<int> rows;
  for (int i = 0; i < static_cast<int>(class_of.size()); ++i) {
    if (class_of[i] == c) rows.push_back(i);
  }
  nn::MatD out(rows.size(), m.cols());
  for (size_t i = 0; i < rows.size(); ++i) out.row(i) = m.row(rows[i]);
  return out;
}

}  // namespace

Json PhysicalJson(const eval::PhysicalSummary& p) {
  Json j = Json::Object();
  j.set("bone_length_error_mm", 1000 * p.bone_abs);
  j.set("bone_length_relative_error", p.bone_rel);
  j.set("bone_length_jitter_mm", 1000 * p.bone_std);
  j.set("foot_sliding_m_per_s", p.slide_speed);
  j.set("foot_contact_share", p.contact_share);
  j.set("interpenetration_frame_share", p.pen_share);
  j.set("interpenetration_mean_depth_m", p.pen_depth);
  j.set("interpenetration_max_depth_m", p.pen_max);
  return j;
}

absl::StatusOr<EvalData> LoadEvalData(const std::string& sbu_dir, bool synthetic, int fold,
                                      const std::vector<int>& class_ids) {
  EvalData d;
  std::vector<MotionSequence> raw;
  if (synthetic) {
    // As `train --synthetic`: 12 sequences per class, seed 1, metres.
    SyntheticOptions o;
    o.sequences_per_class = 12;
    raw = GenerateSyntheticInteractions(o);
    d.raw_units = false;
  } else {
    SbuOptions o;
    o.units = Units::kSbuRaw;
    o.classes = class_ids;
    auto ds = ReadSbuDataset(sbu_dir, o);
    if (!ds.ok()) return ds.status();
    raw = std::move(ds->sequences);
  }
  if (raw.empty()) return absl::NotFoundError("no sequences");
  auto spec = SpecForSkeleton(*raw[0].skeleton);
  if (!spec.ok()) return spec.status();
  for (const MotionSequence& s : raw) {
    NormalizedSequence n = Normalize(s, *spec);
    d.seqs.push_back(std::move(n.motion));
    d.transforms.push_back(std::move(n.transforms));
  }
  if (synthetic) {
    d.split.name = "synthetic";
    for (int i = 0; i < static_cast<int>(d.seqs.size()); ++i) {
      (i % 7 == 5 ? d.split.validation : i % 7 == 6 ? d.split.test : d.split.train).push_back(i);
    }
  } else {
    auto split = LeaveOneSubjectOut(d.seqs, fold);
    if (!split.ok()) return split.status();
    d.split = *std::move(split);
  }
  return d;
}

int RunEvaluateCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(
      argv, {"checkpoint", "sbu", "fold", "split", "recognizer", "pictures", "follower-bones"},
      {"synthetic", "json", "help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  const bool synthetic = args->Has("synthetic");
  const std::string split_name = args->Get("split", "test");
  if (args->Get("checkpoint").empty() || (!synthetic && args->Get("sbu").empty()) ||
      (split_name != "test" && split_name != "validation")) {
    err << kUsage;
    return 2;
  }
  const std::string bones_name = args->Get("follower-bones", "rest");
  if (bones_name != "rest" && bones_name != "recorded") {
    err << "error: --follower-bones must be rest or recorded, not \"" << bones_name << "\"\n"
        << kUsage;
    return 2;
  }
  auto fold = args->GetInt("fold", synthetic ? 1 : 0);
  if (!fold.ok() || (!synthetic && (*fold < 1 || *fold > kSbuSubjects))) {
    err << "error: --fold must be 1.." << kSbuSubjects << "\n" << kUsage;
    return 2;
  }
  auto ckpt = nn::ReadCheckpoint(args->Get("checkpoint"));
  if (!ckpt.ok()) return Fail(err, ckpt.status());
  auto loaded = serving::LoadGenerator(*ckpt);
  if (!loaded.ok()) return Fail(err, loaded.status());
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  const bool metric_sbu = !synthetic && config.units == "metres";
  const auto ck_units = ckpt->metadata.find("units");  // absent: any data goes
  absl::StatusOr<EvalData> data;
  ModelData geo;  // metric SBU models: the model's geometry and the paper's frame
  if (metric_sbu) {
    auto g2 = LoadModelData(args->Get("sbu"), config);
    if (!g2.ok()) return Fail(err, g2.status());
    geo = *std::move(g2);
    EvalData d;
    d.seqs = geo.seqs;
    d.transforms = geo.transforms;
    d.raw_units = false;
    auto split = LeaveOneSubjectOut(d.seqs, *fold);
    if (!split.ok()) return Fail(err, split.status());
    d.split = *std::move(split);
    data = std::move(d);
  } else {
    data = LoadEvalData(args->Get("sbu"), synthetic, *fold, config.class_ids);
  }
  if (!data.ok()) return Fail(err, data.status());
  const std::string units = data->raw_units ? "sbu_raw" : "metres";
  if (ck_units != ckpt->metadata.end() && ck_units->second != units) {
    return Fail(err, absl::InvalidArgumentError("the generator was trained in " + ck_units->second +
                                                ", the data is in " + units));
  }
  const std::vector<int>& idx = split_name == "test" ? data->split.test : data->split.validation;
  if (idx.empty()) return Fail(err, absl::NotFoundError("the " + split_name + " split is empty"));

  const gan::FollowerBones bones =
      bones_name == "recorded" ? gan::FollowerBones::kRecorded : gan::FollowerBones::kRest;
  auto gen = gan::GenerateFollowers(config, g, data->seqs, idx, nullptr, bones);
  if (!gen.ok()) return Fail(err, gen.status());
  // Evaluation units (normalised) and metric poses in the camera frame.
  std::vector<Frames> truth, pred_m, truth_m, leader_m;
  std::vector<int> class_of;
  auto to_metres = [&](const Frames& f, int i) {
    return data->raw_units ? eval::SbuNormalizedRawToMetres(f, data->transforms[i])
                           : Denormalize(f, data->transforms[i]);
  };
  std::vector<Frames> paper_gen;  // the AFD's frame: the model's, or the paper's for metric SBU
  for (size_t n = 0; n < idx.size(); ++n) {
    const MotionSequence& s = data->seqs[idx[n]];
    if (metric_sbu) {
      truth.push_back(geo.reference[idx[n]].follower_frames());
      paper_gen.push_back(eval::MetricNormalizedToReferenceRaw((*gen)[n], geo.transforms[idx[n]],
                                                               geo.reference_transforms[idx[n]]));
    } else {
      truth.push_back(s.follower_frames());
      paper_gen.push_back((*gen)[n]);
    }
    class_of.push_back(s.class_id);
    pred_m.push_back(to_metres((*gen)[n], idx[n]));
    truth_m.push_back(to_metres(s.follower_frames(), idx[n]));
    leader_m.push_back(to_metres(s.leader_frames(), idx[n]));
  }
  std::vector<std::string> names;
  for (int id : config.class_ids) {
    if (synthetic && id >= 1 && id <= 2) {
      names.push_back(SyntheticClassNames()[id - 1]);
    } else if (!synthetic && id >= 1 && id <= 8) {
      names.push_back(SbuClassNames()[id - 1]);
    } else {
      names.push_back(absl::StrCat(id));
    }
  }
  const eval::PoseErrors pe = eval::ComputePoseErrors(paper_gen, truth, pred_m, truth_m);
  const eval::ClassMeans afd = eval::MeanByClass(pe.afd, class_of, config.class_ids);
  const eval::ClassMeans afd_m = eval::MeanByClass(pe.afd_m, class_of, config.class_ids);
  const eval::ClassMeans mpjpe = eval::MeanByClass(pe.mpjpe_mm, class_of, config.class_ids);
  const Skeleton& skel = *data->seqs[idx[0]].skeleton;
  const eval::PhysicalSummary phys_gen = eval::SummarizePhysical(pred_m, truth_m, leader_m, skel);
  const eval::PhysicalSummary phys_real = eval::SummarizePhysical(truth_m, truth_m, leader_m, skel);

  Json report = Json::Object();
  report.set("checkpoint", args->Get("checkpoint"));
  report.set("split", split_name);
  report.set("follower_bones", bones_name);
  report.set("fold", data->split.name);
  report.set("sequences", static_cast<int>(idx.size()));
  report.set("units", units);
  // The AFD keeps the paper's definition: raw units after the reference normalisation (a
  // metric model's followers are mapped there, tools/train/geometry.h).
  report.set("afd_units", metric_sbu || data->raw_units ? "sbu_raw" : units);
  report.set("afd", ByClass(afd, names));
  const bool paper_classes = !synthetic && config.class_ids == std::vector<int>{3, 4, 5, 6, 7, 8};
  if (paper_classes) {
    Json p = Json::Object();
    for (size_t k = 0; k < names.size(); ++k) p.set(names[k], PaperAfd().at(config.class_ids[k]));
    report.set("paper_afd", p);
  }
  report.set("afd_m2", ByClass(afd_m, names));
  report.set("mpjpe_mm", ByClass(mpjpe, names));
  Json phys = Json::Object();
  phys.set("generated", PhysicalJson(phys_gen));
  phys.set("real", PhysicalJson(phys_real));
  phys.set("foot_contact_height_m", eval::FootSlidingOptions{}.contact_height);
  report.set("physical", phys);

  std::string text = absl::StrFormat("evaluate: %s, %s split (%d sequences), units %s\n",
                                     data->split.name, split_name, idx.size(), units);
  std::vector<double> fid_c(names.size(), std::nan("")), acc_g(names.size(), std::nan("")),
      acc_r(names.size(), std::nan(""));
  if (args->Has("recognizer")) {
    auto rc = nn::ReadCheckpoint(args->Get("recognizer"));
    if (!rc.ok()) return Fail(err, rc.status());
    auto r_units = rc->metadata.find("units");
    if (r_units != rc->metadata.end() && r_units->second != units) {
      return Fail(err, absl::InvalidArgumentError("the recognizer was trained in " +
                                                  r_units->second + ", the data is in " + units));
    }
    auto r = eval::Recognizer::FromCheckpoint(*rc);
    if (!r.ok()) return Fail(err, r.status());
    if (r->config().class_ids != config.class_ids) {
      return Fail(err, absl::InvalidArgumentError(
                           "the recognizer and the generator have different classes"));
    }
    auto fg = r->Run(*gen);
    if (!fg.ok()) return Fail(err, fg.status());
    auto fr = r->Run(truth);
    if (!fr.ok()) return Fail(err, fr.status());
    Json rj = Json::Object();
    rj.set("recognizer", args->Get("recognizer"));
    Json fid = Json::Object();
    for (size_t k = 0; k < names.size(); ++k) {
      const nn::MatD a = Rows(fg->features, class_of, config.class_ids[k]);
      const nn::MatD b = Rows(fr->features, class_of, config.class_ids[k]);
      if (a.rows() == 0) {
        fid.set(names[k], Json());
        continue;
      }
      auto d = eval::Fid(a, b);
      if (!d.ok()) return Fail(err, d.status());
      fid_c[k] = *d;
      fid.set(names[k], *d);
    }
    auto all = eval::Fid(fg->features, fr->features);
    if (!all.ok()) return Fail(err, all.status());
    fid.set("all", *all);
    rj.set("fid", fid);
    std::vector<double> cg(idx.size()), cr(idx.size());
    for (size_t i = 0; i < idx.size(); ++i) {
      cg[i] = fg->predicted[i] == class_of[i] ? 1 : 0;
      cr[i] = fr->predicted[i] == class_of[i] ? 1 : 0;
    }
    const eval::ClassMeans ag = eval::MeanByClass(cg, class_of, config.class_ids);
    const eval::ClassMeans ar = eval::MeanByClass(cr, class_of, config.class_ids);
    acc_g = ag.mean;
    acc_r = ar.mean;
    rj.set("accuracy_generated", ByClass(ag, names));
    rj.set("accuracy_real", ByClass(ar, names));
    const eval::DiversityOptions dopt;
    Json div = Json::Object();
    div.set("generated", eval::Diversity(fg->features, dopt));
    div.set("real", eval::Diversity(fr->features, dopt));
    rj.set("diversity", div);
    Json mm = Json::Object();
    mm.set("generated",
           eval::ComputeMultimodality(fg->features, class_of, config.class_ids, dopt).mean);
    mm.set("real", eval::ComputeMultimodality(fr->features, class_of, config.class_ids, dopt).mean);
    rj.set("multimodality", mm);
    rj.set("fid_all", *all);
    report.set("recognition", rj);
    absl::StrAppendFormat(&text,
                          "FID (all) %.3f   diversity gen %.3f real %.3f   multimodality gen %.3f "
                          "real %.3f\n",
                          *all, div.find("generated")->as_number(), div.find("real")->as_number(),
                          mm.find("generated")->as_number(), mm.find("real")->as_number());
  }
  if (args->Has("pictures")) {
    // Best, median and worst sequence of each class by the paper-comparable AFD.
    std::vector<EvaluatedSequence> evaluated;
    for (size_t n = 0; n < idx.size(); ++n) {
      evaluated.push_back(
          {data->seqs[idx[n]].id, class_of[n], pe.afd[n], &leader_m[n], &truth_m[n], &pred_m[n]});
    }
    auto strips = WriteAfdStrips(args->Get("pictures"), evaluated, config.class_ids, names, skel);
    if (!strips.ok()) return Fail(err, strips.status());
    report.set("pictures", strips->index);
    absl::StrAppendFormat(&text, "pictures: %d strips in %s (best, median, worst per class)\n",
                          strips->index.items().size(), args->Get("pictures"));
  }
  if (args->Has("json")) {
    out << report.Dump(2) << "\n";
    return 0;
  }
  absl::StrAppendFormat(&text, "%-16s %4s %8s %8s %9s %9s %8s %7s %7s\n", "class", "n", "AFD",
                        "paper", "AFD m^2", "MPJPE mm", "FID", "acc gen", "acc real");
  for (size_t k = 0; k < names.size(); ++k) {
    const double paper = paper_classes ? PaperAfd().at(config.class_ids[k]) : std::nan("");
    absl::StrAppendFormat(&text, "%-16s %4d %8.4f %8.2f %9.5f %9.1f %8.3f %7.3f %7.3f\n", names[k],
                          afd.count[k], afd.mean[k], paper, afd_m.mean[k], mpjpe.mean[k], fid_c[k],
                          acc_g[k], acc_r[k]);
  }
  absl::StrAppendFormat(&text, "%-16s %4d %8.4f %8s %9.5f %9.1f\n", "mean", idx.size(),
                        afd.mean_of_classes, "", afd_m.mean_of_classes, mpjpe.mean_of_classes);
  for (const auto& [who, p] :
       {std::pair<const char*, const eval::PhysicalSummary*>{"generated", &phys_gen},
        {"real", &phys_real}}) {
    absl::StrAppendFormat(&text,
                          "%-9s bone error %.1f mm (%.3f rel, jitter %.1f mm)  foot sliding %.3f "
                          "m/s (%.2f in contact)  interpenetration %.3f of frames, mean depth %.3f "
                          "m, max %.3f m\n",
                          who, 1000 * p->bone_abs, p->bone_rel, 1000 * p->bone_std, p->slide_speed,
                          p->contact_share, p->pen_share, p->pen_depth, p->pen_max);
  }
  out << text;
  return 0;
}

}  // namespace mixmatch::tools
