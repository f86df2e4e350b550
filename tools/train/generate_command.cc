#include "tools/train/generate_command.h"

#include <memory>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/gan/trainer.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "tools/train/command.h"

namespace mixmatch::tools {
namespace {

using nn::Mat;

constexpr char kUsage[] =
    "usage: mixmatch-train generate --checkpoint FILE (--in LEADER.json | --sbu DIR --id ID)\n"
    "                               [--label 1,0,-1,...] [--out FILE]\n";

absl::StatusOr<Frames> LeaderFromJson(const std::string& path, int joints) {
  auto text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  auto j = Json::Parse(*text);
  if (!j.ok()) return j.status();
  const Json* leader = j->find("leader");
  if (leader == nullptr || !leader->is_array() || leader->items().empty()) {
    return absl::InvalidArgumentError(path + ": needs a non-empty \"leader\" array");
  }
  Frames f(static_cast<int>(leader->items().size()), 3 * joints);
  for (size_t t = 0; t < leader->items().size(); ++t) {
    const Json& row = leader->items()[t];
    if (!row.is_array() || static_cast<int>(row.items().size()) != 3 * joints) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": leader frame ", t, " must have ", 3 * joints, " numbers"));
    }
    for (int i = 0; i < 3 * joints; ++i) {
      if (!row.items()[i].is_number()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": leader frame ", t, " not numeric"));
      }
      f(t, i) = static_cast<float>(row.items()[i].as_number());
    }
  }
  return f;
}

}  // namespace

int RunGenerateCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv, {"checkpoint", "in", "sbu", "id", "label", "out"}, {"help"},
                             kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  const bool from_sbu = args->Has("sbu") && args->Has("id");
  if (args->Get("checkpoint").empty() || (!from_sbu && !args->Has("in"))) {
    err << kUsage;
    return 2;
  }
  auto ckpt = nn::ReadCheckpoint(args->Get("checkpoint"));
  if (!ckpt.ok()) return Fail(err, ckpt.status());
  auto loaded = serving::LoadGenerator(*ckpt);
  if (!loaded.ok()) return Fail(err, loaded.status());
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  const std::string& units = config.units;
  const int J = config.generator.num_joints;
  const int N = static_cast<int>(config.class_ids.size());

  MotionSequence seq;
  seq.skeleton = std::make_shared<Skeleton>(Skeleton::Sbu15());
  seq.units = units == "metres" ? Units::kMetres : Units::kSbuRaw;
  Mat label = Mat::Zero(1, N);
  if (from_sbu) {
    SbuOptions o;
    o.units = seq.units;
    auto ds = ReadSbuDataset(args->Get("sbu"), o);
    if (!ds.ok()) return Fail(err, ds.status());
    bool found = false;
    for (const MotionSequence& s : ds->sequences) {
      if (s.id != args->Get("id")) continue;
      seq = s;
      found = true;
      const int k = config.LabelIndex(s.class_id);
      if (k >= 0) label(0, k) = 1;
    }
    if (!found) return Fail(err, absl::NotFoundError("no sequence " + args->Get("id")));
  } else {
    auto f = LeaderFromJson(args->Get("in"), J);
    if (!f.ok()) return Fail(err, f.status());
    seq.id = args->Get("in");
    seq.persons[0] = *f;
    seq.leader = 0;
  }
  if (seq.num_joints() != J || seq.skeleton->num_joints() != J) {
    return Fail(err, absl::InvalidArgumentError(
                         absl::StrCat("the model expects ", J, " joints, got ", seq.num_joints())));
  }
  if (args->Has("label")) {
    std::vector<std::string> parts = absl::StrSplit(args->Get("label"), ',');
    if (static_cast<int>(parts.size()) != N) {
      err << "error: --label needs " << N << " comma-separated values\n";
      return 2;
    }
    for (int k = 0; k < N; ++k) {
      float v;
      if (!absl::SimpleAtof(parts[k], &v)) {
        err << "error: --label value '" << parts[k] << "' is not a number\n";
        return 2;
      }
      label(0, k) = v;
    }
  } else if (!from_sbu) {
    err << "error: --label is required with --in\n";
    return 2;
  }
  auto spec = gan::NormalizationFor(config, *seq.skeleton);
  if (!spec.ok()) return Fail(err, spec.status());
  const Frames& leader = seq.leader_frames();
  const int T = leader.rows();
  StreamNormalizer norm(*spec);
  if (spec->heading == Heading::kAxis) {  // the recorded follower's start position: SBU input only
    if (!from_sbu || T == 0) {
      return Fail(err, absl::InvalidArgumentError(
                           "the model's heading \"axis\" needs the follower's start position: "
                           "generate it from --sbu, whose sequences have it"));
    }
    norm.SetFollowerStart(seq.follower_frames().row(0).data() + 3 * spec->root_joint);
  }
  std::vector<FrameTransform> tfs;
  Mat x(T, 3 * J);
  for (int t = 0; t < T; ++t) {
    tfs.push_back(norm.Next(leader.row(t).data()));
    NormalizeFrame(tfs.back(), leader.row(t).data(), x.row(t).data(), J);
  }
  if (T > config.discriminator.max_frames) {
    err << "note: " << T << " frames, longer than the training data ("
        << config.discriminator.max_frames << ")\n";
  }
  Mat y;
  gan::GeneratorCache<float> cache;
  const std::vector<int> lengths = {T};
  if (auto s = gan::GeneratorForward(config.generator, g, x, label, lengths, &y, &cache); !s.ok()) {
    return Fail(err, s);
  }
  MotionSequence result = seq;
  result.persons[0] = leader;
  result.persons[1] = Denormalize(y, tfs);
  result.leader = 0;
  if (result.frame_indices.size() != static_cast<size_t>(T)) {
    result.frame_indices.resize(T);
    for (int t = 0; t < T; ++t) result.frame_indices[t] = t;
  }
  const std::string text = MotionToJson(result).Dump() + "\n";
  const std::string path = args->Get("out", "-");
  if (path == "-") {
    out << text;
    return 0;
  }
  if (auto s = WriteFileAtomic(path, text); !s.ok()) return Fail(err, s);
  return 0;
}

}  // namespace mixmatch::tools
