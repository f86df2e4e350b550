#include "tools/train/geometry.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "model/data/sbu_reader.h"
#include "model/eval/physical.h"
#include "model/eval/pose_metrics.h"
#include "model/nn/checkpoint.h"

namespace mixmatch::tools {

absl::StatusOr<ModelData> NormalizeForModel(const std::vector<MotionSequence>& metres,
                                            const gan::TrainConfig& config, bool sbu) {
  ModelData d;
  d.units = config.units;
  if (metres.empty()) return d;
  auto spec = gan::NormalizationFor(config, *metres[0].skeleton);
  if (!spec.ok()) return spec.status();
  const bool raw_model = config.units == "sbu_raw";
  for (const MotionSequence& s : metres) {
    MotionSequence in = s;
    if (sbu) ConvertSbuUnits(&in, raw_model ? Units::kSbuRaw : Units::kMetres);
    NormalizedSequence n = Normalize(in, *spec);
    if (n.mirrored) d.mirrored.push_back(s.id);
    if (const std::string why = CheckNormalized(n.motion, *spec); !why.empty()) {
      d.unnormalised.push_back(absl::StrCat(s.id, ": ", why));
    }
    d.seqs.push_back(std::move(n.motion));
    d.transforms.push_back(std::move(n.transforms));
    if (!raw_model && sbu) {
      MotionSequence raw = s;
      ConvertSbuUnits(&raw, Units::kSbuRaw);
      NormalizedSequence r = Normalize(raw, NormalizationSpec{});
      d.paper_maps.push_back(eval::MetricToReferenceRawMaps(d.transforms.back(), r.transforms));
      d.reference.push_back(std::move(r.motion));
      d.reference_transforms.push_back(std::move(r.transforms));
    }
  }
  return d;
}

absl::StatusOr<ModelData> LoadModelData(const std::string& sbu_dir,
                                        const gan::TrainConfig& config) {
  SbuOptions o;
  o.units = config.units == "metres" ? Units::kMetres : Units::kSbuRaw;
  o.classes = config.class_ids;
  auto ds = ReadSbuDataset(sbu_dir, o);
  if (!ds.ok()) return ds.status();
  if (ds->sequences.empty()) return absl::NotFoundError("no sequences in " + sbu_dir);
  return NormalizeForModel(ds->sequences, config);
}

void SetDefaultBones(const ModelData& data, const std::vector<int>& train,
                     gan::TrainConfig* config) {
  if (!config->exact_bones || config->generator.exact_bones() || data.seqs.empty()) return;
  config->generator.bone_parents = data.seqs[0].skeleton->parents();
  config->generator.rest_bones =
      gan::TypicalFollowerBones(data.seqs, train, config->generator.bone_parents);
}

absl::Status AddMirroredCopies(ModelData* data, std::vector<int>* train) {
  if (train->empty()) return absl::OkStatus();
  const std::vector<int> partner = MirrorPartners(*data->seqs[(*train)[0]].skeleton);
  bool pairs = false;
  for (size_t j = 0; j < partner.size(); ++j) pairs |= partner[j] != static_cast<int>(j);
  if (!pairs) {
    return absl::FailedPreconditionError(
        "mirror_copies: the skeleton names no left/right joint pairs (L_/R_, Left/Right)");
  }
  const std::vector<int> originals = *train;
  for (int i : originals) {
    train->push_back(static_cast<int>(data->seqs.size()));
    data->seqs.push_back(MirrorNormalized(data->seqs[i]));
    data->transforms.push_back(data->transforms[i]);
    if (!data->reference.empty()) {
      data->reference.push_back(data->reference[i]);
      data->reference_transforms.push_back(data->reference_transforms[i]);
    }
    if (!data->paper_maps.empty()) {
      Frames m = data->paper_maps[i];  // M P with P = diag(-1, 1, 1): column x negated
      for (int r = 0; r < 3; ++r) m.col(3 * r) *= -1;
      data->paper_maps.push_back(std::move(m));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<const std::vector<Frames>*> L1MapsFor(const gan::TrainConfig& config,
                                                     const ModelData& data) {
  if (config.loss_frame != "paper") return nullptr;
  if (data.paper_maps.size() != data.seqs.size()) {
    return absl::InvalidArgumentError(
        "loss_frame paper needs SBU data in metres (the paper's frame is defined by the SBU "
        "camera's raw units)");
  }
  return &data.paper_maps;
}

gan::Evaluation PaperAfdOfFollowers(const gan::TrainConfig& config, const ModelData& data,
                                    const std::vector<int>& indices,
                                    const std::vector<Frames>& followers) {
  if (data.reference.empty()) return gan::AfdOfFollowers(config, data.seqs, indices, followers);
  std::vector<Frames> mapped;
  mapped.reserve(followers.size());
  for (size_t i = 0; i < indices.size(); ++i) {
    mapped.push_back(eval::MetricNormalizedToReferenceRaw(followers[i], data.transforms[indices[i]],
                                                          data.reference_transforms[indices[i]]));
  }
  return gan::AfdOfFollowers(config, data.reference, indices, mapped);
}

absl::StatusOr<gan::Evaluation> PaperAfd(const gan::TrainConfig& config,
                                         const gan::GeneratorParams<float>& g,
                                         const ModelData& data, const std::vector<int>& indices,
                                         const gan::Mat* label) {
  auto followers = gan::GenerateFollowers(config, g, data.seqs, indices, label);
  if (!followers.ok()) return followers.status();
  return PaperAfdOfFollowers(config, data, indices, *followers);
}

Frames ToCameraMetres(const ModelData& data, int index, const Frames& model_frame) {
  Frames f = Denormalize(model_frame, data.transforms[index]);
  if (data.units == "sbu_raw") SbuRawToMetres(&f);
  return f;
}

absl::StatusOr<MotionQuality> MeasureMotion(const gan::TrainConfig& config,
                                            const gan::GeneratorParams<float>& g,
                                            const ModelData& data,
                                            const std::vector<int>& indices) {
  auto followers = gan::GenerateFollowers(config, g, data.seqs, indices);
  if (!followers.ok()) return followers.status();
  MotionQuality q;
  q.sequences = static_cast<int>(indices.size());
  if (indices.empty()) return q;
  const auto& bones = data.seqs[indices[0]].skeleton->bones();
  std::vector<double> start, real_start, steps, real_steps, change, start_error;
  auto spec = gan::NormalizationFor(config, *data.seqs[indices[0]].skeleton);
  if (!spec.ok()) return spec.status();
  const int r = spec->root_joint;
  const bool exact = config.generator.exact_bones() && data.units == "metres";
  std::vector<double> afd;
  std::vector<int> classes;
  if (exact) q.max_rest_error = 0;
  for (size_t i = 0; i < indices.size(); ++i) {
    const int k = indices[i];
    const Frames pred = ToCameraMetres(data, k, (*followers)[i]);
    const Frames real = ToCameraMetres(data, k, data.seqs[k].follower_frames());
    afd.push_back(eval::SequenceAfd(pred, real));
    if (pred.rows() > 0) {
      start_error.push_back(
          std::hypot(pred(0, 3 * r) - real(0, 3 * r), pred(0, 3 * r + 2) - real(0, 3 * r + 2)));
    }
    classes.push_back(data.seqs[k].class_id);
    const std::vector<double> sp = eval::FrameSteps(pred), sr = eval::FrameSteps(real);
    for (size_t t = 0; t < sp.size(); ++t) (t == 0 ? start : steps).push_back(sp[t]);
    for (size_t t = 0; t < sr.size(); ++t) (t == 0 ? real_start : real_steps).push_back(sr[t]);
    for (double c : eval::BoneChanges(pred, bones)) change.push_back(c);
    const eval::BoneLengthError be = eval::ComputeBoneLengthError(pred, real, bones);
    const eval::BoneLengthError re = eval::ComputeBoneLengthError(real, real, bones);
    q.bone_error += be.mean_abs / indices.size();
    q.bone_jitter += be.mean_std / indices.size();
    q.real_bone_error += re.mean_abs / indices.size();
    q.real_bone_jitter += re.mean_std / indices.size();
    if (exact) {
      q.max_rest_error =
          std::max(q.max_rest_error, eval::MaxBoneError(pred, bones, config.generator.rest_bones));
    }
  }
  const eval::ClassMeans cm = eval::MeanByClass(afd, classes, config.class_ids);
  q.afd_metres = cm.mean;
  q.afd_metres_mean = 0;
  int n = 0;
  for (double v : cm.mean) {
    if (!std::isnan(v)) {
      q.afd_metres_mean += v;
      ++n;
    }
  }
  if (n > 0) q.afd_metres_mean /= n;
  q.start_jump = eval::Summarize(start);
  q.start_error = eval::Summarize(start_error);
  q.real_start = eval::Summarize(real_start);
  q.steps = eval::Summarize(steps);
  q.real_steps = eval::Summarize(real_steps);
  q.bone_change = eval::Summarize(change);
  return q;
}

}  // namespace mixmatch::tools
