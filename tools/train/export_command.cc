#include "tools/train/export_command.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/data/splits.h"
#include "model/eval/pose_metrics.h"
#include "model/gan/nearest_neighbour.h"
#include "model/gan/trainer.h"
#include "model/nn/checkpoint.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "model/util/sha256.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train export --checkpoint TRAIN.safetensors --sbu DIR --holdout K --out DIR\n"
    "                             [--name NAME] [--version V] [--recreate \"COMMAND\"]\n"
    "                             [--compare CHECKPOINT [--compare-name NAME]]\n"
    "                             [--epochs-why TEXT]\n"
    "  --compare: another model (e.g. the previous version) measured on the same validation\n"
    "  subject, in its own geometry, beside this one in the card.\n"
    "  --epochs-why: how the epoch budget was chosen, for the card (default: to fit a 40-minute\n"
    "  budget on a shared 2-core machine).\n";

// The card's words for the normalisation of the config's heading and origin.
std::string HeadingWords(const gan::TrainConfig& config) {
  const std::string& heading = config.heading;
  if (heading == "axis") {
    return absl::StrCat(
        "normalised to face the follower (heading axis: forward is the horizontal direction "
        "from the leader's root to the follower's root at the first frame, a position every "
        "request must send as follower_start)",
        config.origin == "follower_start"
            ? ", with the origin at the follower's start (the leader's root moved by that "
              "horizontal offset: the model reads the distance from the leader's input, and its "
              "follower starts where the request says)"
            : "",
        config.origin_lag_frames > 0
            ? absl::StrFormat(
                  ", the origin following the leader with a lag (time constant %g frames: the "
                  "model sees the leader's steps and places the follower's over ground)",
                  config.origin_lag_frames)
            : "");
  }
  if (heading == "robust")
    return "normalised with the robust heading (hips and shoulders, facing check)";
  return "normalised with the reference heading (the hip line of the first frame)";
}
using nn::Mat;
constexpr int kTorso = 2;  // SBU joint TORSO (0-based); the leader's is the origin after Normalize

// The follower for one leader (T, 3J) and label (N values).
absl::StatusOr<Frames> Generate(const gan::TrainConfig& c, const gan::GeneratorParams<float>& g,
                                const Frames& leader, const std::vector<float>& label) {
  Mat x = leader;  // (T*1, 3J): batch 1 is frame-major already
  Mat l(1, static_cast<int>(label.size()));
  for (size_t k = 0; k < label.size(); ++k) l(0, static_cast<int>(k)) = label[k];
  const std::vector<int> lengths = {static_cast<int>(leader.rows())};
  Mat y;
  gan::GeneratorCache<float> cache;
  if (auto s = gan::GeneratorForward(c.generator, g, x, l, lengths, &y, &cache); !s.ok()) return s;
  return Frames(y);
}

// AFD-style distance of two followers: squared pose distance summed over frames / frames.
double Distance(const Frames& a, const Frames& b) {
  double sum = 0;
  for (int t = 0; t < a.rows(); ++t) sum += (a.row(t) - b.row(t)).cast<double>().squaredNorm();
  return a.rows() > 0 ? sum / a.rows() : 0;
}

// Mean over frames of the follower's torso distance from the leader's torso (the origin).
double TorsoDistance(const Frames& f) {
  double sum = 0;
  for (int t = 0; t < f.rows(); ++t) sum += f.row(t).segment<3>(3 * kTorso).cast<double>().norm();
  return f.rows() > 0 ? sum / f.rows() : 0;
}

Json AfdJson(const gan::Evaluation& e, const std::vector<std::string>& names) {
  Json j = Json::Object();
  for (size_t k = 0; k < e.afd.size(); ++k) {
    j.set(names[k], std::isnan(e.afd[k]) ? Json() : Json(e.afd[k]));
  }
  j.set("mean", e.mean_afd);
  return j;
}

std::string AfdRow(const gan::Evaluation& e) {
  std::string s;
  for (double v : e.afd) absl::StrAppendFormat(&s, "%.3f | ", v);
  absl::StrAppendFormat(&s, "%.3f", e.mean_afd);
  return s;
}

Json SpreadJson(const eval::Spread& s) {
  Json j = Json::Object();
  j.set("n", s.n);
  j.set("median_m", s.median);
  j.set("p90_m", s.p90);
  j.set("p99_m", s.p99);
  j.set("max_m", s.max);
  return j;
}

Json QualityJson(const MotionQuality& q) {
  Json j = Json::Object();
  j.set("sequences", q.sequences);
  Json afd = Json::Array();
  for (double v : q.afd_metres) afd.push_back(std::isnan(v) ? Json() : Json(v));
  j.set("afd_metres_per_class", std::move(afd));
  j.set("afd_metres_mean_of_classes", q.afd_metres_mean);
  j.set("start_jump", SpreadJson(q.start_jump));
  j.set("real_start_jump", SpreadJson(q.real_start));
  j.set("start_position_error", SpreadJson(q.start_error));
  j.set("steps", SpreadJson(q.steps));
  j.set("real_steps", SpreadJson(q.real_steps));
  j.set("bone_change_per_step", SpreadJson(q.bone_change));
  j.set("bone_error_m", q.bone_error);
  j.set("real_bone_error_m", q.real_bone_error);
  j.set("bone_jitter_m", q.bone_jitter);
  j.set("real_bone_jitter_m", q.real_bone_jitter);
  if (q.max_rest_error >= 0) j.set("max_error_vs_rest_bones_m", q.max_rest_error);
  return j;
}

struct QualityRow {
  std::string name;
  MotionQuality val, all;
};

// The motion-quality table of the card (centimetres / millimetres).
std::string QualityTable(const std::vector<QualityRow>& rows) {
  std::string s =
      "| model | start position error, all 197 (median / p90 / max, cm) | frame 0 -> 1 jump, all "
      "197 (median / p90 / max, cm) | later steps (median / p90, cm) | bone error vs the real "
      "follower (mm) | bone jitter (mm) | largest bone change per step (p90 / max, cm) | bones "
      "vs the lengths used (max, mm) |\n"
      "|---|---|---|---|---|---|---|---|\n";
  for (const QualityRow& r : rows) {
    const MotionQuality& a = r.all;
    absl::StrAppendFormat(
        &s,
        "| %s | %.1f / %.1f / %.1f | %.1f / %.1f / %.1f | %.1f / %.1f | %.1f | %.1f | %.1f / %.1f "
        "| %s |\n",
        r.name, 100 * a.start_error.median, 100 * a.start_error.p90, 100 * a.start_error.max,
        100 * a.start_jump.median, 100 * a.start_jump.p90, 100 * a.start_jump.max,
        100 * a.steps.median, 100 * a.steps.p90, 1000 * r.val.bone_error, 1000 * r.val.bone_jitter,
        100 * a.bone_change.p90, 100 * a.bone_change.max,
        a.max_rest_error >= 0 ? absl::StrFormat("%.3f", 1000 * a.max_rest_error)
                              : std::string("-"));
  }
  if (!rows.empty()) {
    const MotionQuality& a = rows[0].all;
    absl::StrAppendFormat(
        &s, "| real followers | 0 | %.1f / %.1f / %.1f | %.1f / %.1f | %.1f | %.1f | | |\n",
        100 * a.real_start.median, 100 * a.real_start.p90, 100 * a.real_start.max,
        100 * a.real_steps.median, 100 * a.real_steps.p90, 1000 * rows[0].val.real_bone_error,
        1000 * rows[0].val.real_bone_jitter);
  }
  return s;
}

std::string LabelText(const std::vector<float>& label) {
  std::string s;
  for (size_t k = 0; k < label.size(); ++k) absl::StrAppend(&s, k ? "," : "", label[k]);
  return s;
}

// The card's mix and negative-label examples: the first validation sequence of shaking hands
// (class 5) generated with one-hot shake and hug, the mix shake + hug, and shake with hug
// negated; distances in the paper's frame. Empty when the model lacks those classes.
struct MixExamples {
  Json json = Json::Object();
  std::string markdown;
};

absl::StatusOr<MixExamples> ShakeAndHugExamples(const gan::TrainConfig& config,
                                                const gan::GeneratorParams<float>& g,
                                                const ModelData& geo, const std::vector<int>& val,
                                                const std::vector<std::string>& names) {
  const int shake = config.LabelIndex(5), hug = config.LabelIndex(6);
  MixExamples out;
  Json& examples = out.json;
  std::string& examples_md = out.markdown;
  const std::vector<MotionSequence>& seqs = geo.seqs;
  // The paper's frame (raw units, reference normalisation) of a follower of sequence i.
  auto paper = [&](int i, const Frames& f) {
    return geo.reference.empty() ? f
                                 : eval::MetricNormalizedToReferenceRaw(
                                       f, geo.transforms[i], geo.reference_transforms[i]);
  };
  int ex = -1;
  for (int i : val) {
    if (seqs[i].class_id == 5) {
      ex = i;
      break;
    }
  }
  if (ex >= 0 && shake >= 0 && hug >= 0) {
    const int n = static_cast<int>(config.class_ids.size());
    auto label = [&](float s, float h) {
      std::vector<float> l(n, 0.f);
      l[shake] = s;
      l[hug] = h;
      return l;
    };
    const Frames& leader = seqs[ex].leader_frames();
    const Frames truth = paper(ex, seqs[ex].follower_frames());
    auto f_shake = Generate(config, g, leader, label(1, 0));
    auto f_hug = Generate(config, g, leader, label(0, 1));
    if (!f_shake.ok() || !f_hug.ok()) return f_shake.status();
    *f_shake = paper(ex, *f_shake);
    *f_hug = paper(ex, *f_hug);
    examples.set("sequence", seqs[ex].id);
    examples.set("summary_units",
                 "distance: squared pose distance per frame (AFD units, sbu_raw); torso: mean "
                 "distance of the follower's torso from the leader's (sbu_raw)");
    absl::StrAppendFormat(&examples_md,
                          "Leader of validation sequence `%s` (shaking hands), follower generated "
                          "with each label. Distances are AFD-style (squared pose distance per "
                          "frame, sbu_raw units); torso = mean leader-follower torso distance.\n\n"
                          "| example | label (%s) | distance to one-hot shake | distance to "
                          "one-hot hug | distance to the true follower | torso |\n"
                          "|---|---|---|---|---|---|\n",
                          seqs[ex].id, absl::StrJoin(names, ","));
    struct Case {
      const char* key;
      std::vector<float> l;
    };
    for (const Case& c : {Case{"one_hot_shake", label(1, 0)}, Case{"one_hot_hug", label(0, 1)},
                          Case{"mix", label(1, 1)}, Case{"negative", label(1, -1)}}) {
      auto f = Generate(config, g, leader, c.l);
      if (!f.ok()) return f.status();
      *f = paper(ex, *f);
      Json e = Json::Object();
      e.set("label", LabelText(c.l));
      e.set("distance_to_one_hot_shake", Distance(*f, *f_shake));
      e.set("distance_to_one_hot_hug", Distance(*f, *f_hug));
      e.set("distance_to_true_follower", Distance(*f, truth));
      e.set("torso_distance", TorsoDistance(*f));
      examples.set(c.key, std::move(e));
      absl::StrAppendFormat(&examples_md, "| %s | %s | %.4f | %.4f | %.4f | %.4f |\n", c.key,
                            LabelText(c.l), Distance(*f, *f_shake), Distance(*f, *f_hug),
                            Distance(*f, truth), TorsoDistance(*f));
    }
    absl::StrAppendFormat(&examples_md, "| true follower | | | | 0 | %.4f |\n",
                          TorsoDistance(truth));
  }
  return out;
}

}  // namespace

int RunExportCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv,
                             {"checkpoint", "sbu", "holdout", "out", "name", "version", "recreate",
                              "compare", "compare-name", "epochs-why"},
                             {"help"}, kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  auto holdout = args->GetInt("holdout", 0);
  if (args->Get("checkpoint").empty() || args->Get("sbu").empty() || args->Get("out").empty() ||
      !holdout.ok() || *holdout < 1 || *holdout > kSbuSubjects) {
    err << kUsage;
    return 2;
  }
  const std::string name = args->Get("name", "sbu-online");
  const std::string version = args->Get("version", "1");
  auto train_ckpt = nn::ReadCheckpoint(args->Get("checkpoint"));
  if (!train_ckpt.ok()) return Fail(err, train_ckpt.status());
  auto trained = serving::LoadGenerator(*train_ckpt);
  if (!trained.ok()) return Fail(err, trained.status());
  gan::TrainConfig config = trained->config;
  gan::GeneratorParams<float> g = std::move(trained->params);

  // The generator alone, float16.
  nn::Checkpoint model;
  model.metadata["config"] = config.ToJson().Dump();
  for (const char* key : {"units", "epoch"}) {
    auto it = train_ckpt->metadata.find(key);
    if (it != train_ckpt->metadata.end()) model.metadata[key] = it->second;
  }
  int64_t num_params = 0;
  for (auto& t : g.Tensors(config.generator)) {
    model.Add(t.name, *t.tensor);
    num_params += t.tensor->size();
  }
  const std::string dir = args->Get("out");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Fail(err, absl::InternalError("cannot create " + dir + ": " + ec.message()));
  const std::string path = dir + "/model.safetensors";
  if (auto s = nn::WriteCheckpoint(path, model, nn::DType::kF16); !s.ok()) return Fail(err, s);
  // Everything below measures the model as shipped: the float16 weights read back.
  auto shipped = serving::ReadGenerator(path);
  if (!shipped.ok()) return Fail(err, shipped.status());
  config = shipped->config;
  g = std::move(shipped->params);

  auto geo = LoadModelData(args->Get("sbu"), config);
  if (!geo.ok()) return Fail(err, geo.status());
  const std::vector<MotionSequence>& seqs = geo->seqs;
  auto split = LeaveOneSubjectOut(seqs, *holdout, /*validation_subject=*/-1);
  if (!split.ok()) return Fail(err, split.status());
  const std::vector<int>& train = split->train;
  const std::vector<int>& val = split->test;
  std::vector<std::string> names;
  for (int id : config.class_ids) {
    names.push_back(id >= 1 && id <= 8 ? SbuClassNames()[id - 1] : absl::StrCat(id));
  }
  auto ev = PaperAfd(config, g, *geo, val);
  if (!ev.ok()) return Fail(err, ev.status());
  auto nn_followers = gan::NeighbourFollowers(seqs, train, val);
  if (!nn_followers.ok()) return Fail(err, nn_followers.status());
  const gan::Evaluation nn_eval = PaperAfdOfFollowers(config, *geo, val, *nn_followers);
  // Motion quality: the validation sequences, and all of them as the geometry issue measured.
  std::vector<int> all(seqs.size());
  for (size_t i = 0; i < seqs.size(); ++i) all[i] = static_cast<int>(i);
  auto q_val = MeasureMotion(config, g, *geo, val);
  if (!q_val.ok()) return Fail(err, q_val.status());
  auto q_all = MeasureMotion(config, g, *geo, all);
  if (!q_all.ok()) return Fail(err, q_all.status());
  // The model to compare with (the previous version) on the same validation subject.
  std::string compare_md;
  Json compare = Json::Object();
  std::vector<QualityRow> card_quality_rows;
  if (args->Has("compare")) {
    auto other = serving::ReadGenerator(args->Get("compare"));
    if (!other.ok()) return Fail(err, other.status());
    const gan::TrainConfig& c2 = other->config;
    const gan::GeneratorParams<float>& g2 = other->params;
    auto geo2 = LoadModelData(args->Get("sbu"), c2);
    if (!geo2.ok()) return Fail(err, geo2.status());
    auto ev2 = PaperAfd(c2, g2, *geo2, val);
    if (!ev2.ok()) return Fail(err, ev2.status());
    auto q2_val = MeasureMotion(c2, g2, *geo2, val);
    auto q2_all = MeasureMotion(c2, g2, *geo2, all);
    if (!q2_val.ok() || !q2_all.ok()) return Fail(err, q2_val.status());
    compare.set("checkpoint", args->Get("compare"));
    compare.set("validation_afd", AfdJson(*ev2, names));
    compare.set("motion_validation", QualityJson(*q2_val));
    compare.set("motion_all", QualityJson(*q2_all));
    compare_md =
        absl::StrCat("| ", args->Get("compare-name", "previous"), " | ", AfdRow(*ev2), " |\n");
    card_quality_rows.push_back({args->Get("compare-name", "previous"), *q2_val, *q2_all});
  }
  card_quality_rows.insert(card_quality_rows.begin(), {"this model", *q_val, *q_all});

  auto mix_examples = ShakeAndHugExamples(config, g, *geo, val, names);
  if (!mix_examples.ok()) return Fail(err, mix_examples.status());
  Json examples = std::move(mix_examples->json);
  const std::string examples_md = std::move(mix_examples->markdown);

  const std::string epoch =
      model.metadata.count("epoch") ? model.metadata.at("epoch") : std::string("?");
  Json card = Json::Object();
  card.set("name", name);
  card.set("version", version);
  Json cn = Json::Array();
  for (const auto& s : names) cn.push_back(s);
  card.set("class_names", std::move(cn));
  card.set("fps", 15);
  card.set("variant", config.generator.causal ? "online" : "offline");
  card.set("epochs_trained", epoch);
  card.set("parameters", static_cast<int64_t>(num_params));
  card.set("weights", "float16 (model.safetensors)");
  {
    // The server refuses the checkpoint when its bytes no longer hash to this (a flipped bit).
    auto bytes = ReadFileToString(dir + "/model.safetensors");
    if (!bytes.ok()) return Fail(err, bytes.status());
    card.set("checkpoint_sha256", Sha256Hex(*bytes));
  }
  card.set("config", config.ToJson());
  Json data = Json::Object();
  data.set("dataset", "SBU Kinect Interaction (clean skeletons), classes 3..8");
  data.set("units", config.units == "metres"
                        ? absl::StrCat("metres (the SBU camera frame), ", HeadingWords(config),
                                       "; AFD mapped to the reference frame in sbu_raw")
                        : "sbu_raw, normalised as in the reference (leader torso origin, hip "
                          "line +x)");
  data.set("split", absl::StrCat("holdout-", *holdout));
  data.set("validation_subject", *holdout);
  data.set("train_sequences", static_cast<int>(train.size()));
  Json ids = Json::Array();
  for (int i : val) ids.push_back(seqs[i].id);
  data.set("validation_sequences", std::move(ids));
  card.set("data", std::move(data));
  card.set("validation_afd", AfdJson(*ev, names));
  card.set("nearest_neighbour_validation_afd", AfdJson(nn_eval, names));
  card.set("motion_validation", QualityJson(*q_val));
  card.set("motion_all", QualityJson(*q_all));
  if (args->Has("compare")) card.set("compare", std::move(compare));
  card.set("examples", std::move(examples));
  card.set("command", args->Get("recreate"));
  {
    std::ofstream f(dir + "/card.json");
    f << card.Dump(2) << "\n";
    if (!f) return Fail(err, absl::InternalError("cannot write card.json"));
  }

  std::string md = absl::StrFormat(
      "# %s / %s: online interaction-reaction generator (SBU)\n\n"
      "The online (streaming) variant of the conditional hierarchical GAN of \"Interaction Mix "
      "and Match\" (Goel, Men, Ho 2022): causal LSTM(%d) encoders for the five body parts and the "
      "label (%s), local attention over the last %d encoder steps, lookahead %d frames, decoder "
      "%d units. %lld parameters, stored as float16 in `model.safetensors` (the training config "
      "is in its metadata and in `card.json`).\n\n"
      "**Training is shorter than the paper's**: %s epochs (the paper trains 1600-2000), %s. "
      "The checkpoint is the last epoch, not selected on validation data.%s\n\n"
      "## Data\n\nSBU Kinect Interaction, six classes (%s), %d training sequences: every "
      "sequence without subject %d. Validation: the %d sequences with subject %d (listed in "
      "`card.json` under data.validation_sequences). Geometry: %s.\n\n"
      "## Validation AFD (float16 weights, last checkpoint)\n\n| | %s | mean |\n|---|",
      name, version, config.generator.stream_hidden,
      gan::LabelPlacementName(config.generator.label), config.generator.window,
      config.generator.lookahead, config.generator.decoder_dim(),
      static_cast<long long>(num_params), epoch,
      args->Get("epochs-why", "chosen to fit a 40-minute budget on a shared 2-core machine"),
      config.mix_weight > 0
          ? absl::StrFormat(
                " Training adds the mix term (weight %g): every batch also generates each "
                "leader with its own class and one other at 1 (a two-class mix), and the "
                "discriminator's class head should read half of each in it.",
                config.mix_weight)
          : "",
      absl::StrJoin(names, ", "), static_cast<int>(train.size()), *holdout,
      static_cast<int>(val.size()), *holdout,
      config.units == "metres"
          ? absl::StrCat("the SBU camera frame in metres, ", HeadingWords(config),
                         config.generator.exact_bones()
                             ? "; exact bones (the follower's bone directions through forward "
                               "kinematics with the training followers' median skeleton)"
                             : "",
                         config.generator.preroll > 0
                             ? absl::StrCat("; pre-roll ", config.generator.preroll,
                                            " (the first leader frame fed that many extra "
                                            "times, so the first answers do not jump)")
                             : "")
          : "raw SBU coordinates after the reference normalisation",
      absl::StrJoin(names, " | "));
  for (size_t k = 0; k <= names.size(); ++k) md += "---|";
  md += "\n| this model |";
  for (double a : ev->afd) absl::StrAppendFormat(&md, " %.3f |", a);
  absl::StrAppendFormat(&md, " %.3f |\n| nearest neighbour |", ev->mean_afd);
  for (double a : nn_eval.afd) absl::StrAppendFormat(&md, " %.3f |", a);
  absl::StrAppendFormat(&md, " %.3f |\n", nn_eval.mean_afd);
  md += compare_md;
  md +=
      "\nAFD as the reference computes it (squared distance of the 45-dim pose, summed over "
      "frames / frames, averaged per class) in raw SBU units after the reference normalisation; "
      "a metric model's followers are mapped there first. Not comparable to the paper's table "
      "directly: the paper reports the offline model, 1600+ epochs, on leave-one-subject-out "
      "test folds (with per-class best-epoch selection on the test fold).\n\n"
      "## Motion quality\n\nFollowers generated with their own one-hot labels, in metres. "
      "Start position error: the horizontal distance of the follower's root at frame 0 from the "
      "recorded follower's (the position a request sends as follower_start). Jumps and steps: "
      "the mean joint displacement between consecutive frames at 15 fps, over all 197 sequences; "
      "bone figures over the validation sequences (error: mean |L - the real "
      "follower's mean L|; jitter: mean std of a bone's length within a sequence).\n\n";
  md += QualityTable(card_quality_rows);
  md += "\n## Mix and negative labels\n\n";
  md += examples_md;
  absl::StrAppendFormat(
      &md,
      "\n## Recreate\n\n```\n%s\n```\n\nthen\n\n```\nmixmatch-train export "
      "--checkpoint OUT/last.safetensors --sbu DIR --holdout %d --out "
      "models/%s/%s --recreate \"...\"\n```\n\nThe test "
      "`tests/tools/shipped_model_test.cc` reproduces the validation AFD above.\n",
      args->Get("recreate"), *holdout, name, version);
  {
    std::ofstream f(dir + "/README.md");
    f << md;
    if (!f) return Fail(err, absl::InternalError("cannot write README.md"));
  }
  out << "wrote " << path << " (" << std::filesystem::file_size(path) << " bytes), " << dir
      << "/card.json, " << dir << "/README.md\nvalidation AFD: " << AfdJson(*ev, names).Dump()
      << "\n";
  return 0;
}

}  // namespace mixmatch::tools
