#include "server/jobs/job_spec.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <tuple>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "model/data/gltf_writer.h"
#include "model/data/normalize.h"
#include "model/data/splits.h"
#include "model/gan/generator.h"
#include "server/convention_proto.h"
#include "server/coordinates.h"

namespace mixmatch::server::jobs {
namespace {

// SplitMix64: a tiny, portable generator (the same stream on every platform and library).
class SampleRng {
 public:
  SampleRng(uint64_t seed, int64_t index) : state_(seed) {
    state_ ^= Mix(static_cast<uint64_t>(index) + 0x9e3779b97f4a7c15ULL);
    Next();
  }
  uint64_t Next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return Mix(state_);
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Normal() {                                                           // Box-Muller
    const double u1 = std::max(Uniform(), 1e-300), u2 = Uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  static uint64_t Mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  uint64_t state_;
};

// LeaderPool::classes of a leader whose class the model lacks.
constexpr int kNotAModelClass = -2;

// The joint exchanged with each joint by a left-right mirror, from the names (L_/R_ prefixes,
// Left/Right, left_/right_).
std::vector<int> MirrorMap(const Skeleton& sk) {
  std::vector<int> m(sk.num_joints());
  for (int j = 0; j < sk.num_joints(); ++j) {
    m[j] = j;
    const std::string& n = sk.joint_names()[j];
    // Prefixes (SBU's L_HIP, left_hand) or a word anywhere (BVH's LeftUpLeg).
    for (const auto& [a, b, prefix] :
         std::vector<std::tuple<std::string, std::string, bool>>{{"L_", "R_", true},
                                                                 {"R_", "L_", true},
                                                                 {"left_", "right_", true},
                                                                 {"right_", "left_", true},
                                                                 {"Left", "Right", false},
                                                                 {"Right", "Left", false}}) {
      if (prefix ? absl::StartsWith(n, a) : absl::StrContains(n, a)) {
        const int k =
            sk.JointIndex(prefix ? b + n.substr(a.size()) : absl::StrReplaceAll(n, {{a, b}}));
        if (k >= 0) {
          m[j] = k;
          break;
        }
      }
    }
  }
  return m;
}

int ModelClassOf(const std::vector<std::string>& model_classes, const std::string& name) {
  for (size_t k = 0; k < model_classes.size(); ++k) {
    if (absl::EqualsIgnoreCase(model_classes[k], name)) return static_cast<int>(k);
  }
  return -1;
}

absl::Status CheckRange(float v, float lo, float hi, const std::string& field) {
  if (!std::isfinite(v) || v < lo || v > hi) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", v, " is outside [", lo, ", ", hi, "]"));
  }
  return absl::OkStatus();
}

// The data set a spec names, confined to the server's SBU root (DefaultSbuDir): empty is the
// root itself; a relative path is below it; an absolute one must lie inside it once symbolic
// links are resolved. ".." is refused outright. Errors name what the client sent, never the
// server's own paths.
absl::StatusOr<std::string> ConfinedSbuRoot(const std::string& requested, const JobLimits& limits) {
  namespace fs = std::filesystem;
  const fs::path base = DefaultSbuDir(limits);
  std::error_code ec;
  const fs::path canon_base = fs::canonical(base, ec);
  if (ec) return absl::NotFoundError("spec.sbu.path: the server has no SBU data set (--sbu-dir)");
  if (requested.empty()) return canon_base.string();
  const fs::path asked(requested);
  for (const fs::path& part : asked) {
    if (part == "..") {
      return absl::InvalidArgumentError(
          absl::StrCat("spec.sbu.path: \"", requested, "\": \"..\" is not allowed"));
    }
  }
  const fs::path canon = fs::canonical(asked.is_relative() ? canon_base / asked : asked, ec);
  if (ec) {
    return absl::NotFoundError(absl::StrCat("spec.sbu.path: \"", requested,
                                            "\" is not a directory under the server's SBU root"));
  }
  // Inside the root, component by component (so /data/sbu2 is not inside /data/sbu).
  auto b = canon_base.begin(), c = canon.begin();
  for (; b != canon_base.end() && c != canon.end() && *b == *c; ++b, ++c) {
  }
  if (b != canon_base.end()) {
    return absl::PermissionDeniedError(absl::StrCat(
        "spec.sbu.path: \"", requested, "\" is outside the server's SBU root (--sbu-dir)"));
  }
  return canon.string();
}

absl::StatusOr<std::shared_ptr<const LeaderPool>> SbuLeaders(const pb::SbuSource& src,
                                                             const LoadedModel& model,
                                                             const JobLimits& limits,
                                                             SbuCache* sbu) {
  if (model.num_joints() != kSbuNumJoints) {
    return absl::InvalidArgumentError(absl::StrCat("spec.sbu: the model has ", model.num_joints(),
                                                   " joints, SBU leaders have ", kSbuNumJoints));
  }
  auto root = ConfinedSbuRoot(src.path(), limits);
  if (!root.ok()) return root.status();
  auto data = sbu->Get(*root, "spec.sbu.path");
  if (!data.ok()) return data.status();
  const std::vector<MotionSequence>& seqs = (*data)->sequences;
  std::vector<int> chosen;
  if (src.part() == pb::SPLIT_PART_ALL) {
    for (size_t i = 0; i < seqs.size(); ++i) chosen.push_back(static_cast<int>(i));
  } else {
    absl::StatusOr<Split> split;
    if (src.split() == pb::SPLIT_KIND_LOSO) {
      if (src.fold() < 1 || src.fold() > kSbuSubjects) {
        return absl::InvalidArgumentError(
            absl::StrCat("spec.sbu.fold: ", src.fold(), " (leave-one-subject-out needs 1..7)"));
      }
      split = LeaveOneSubjectOut(seqs, src.fold());
    } else if (src.split() == pb::SPLIT_KIND_PAIR_FOLD) {
      if (src.fold() < 1 || src.fold() > 5) {
        return absl::InvalidArgumentError(
            absl::StrCat("spec.sbu.fold: ", src.fold(), " (the pair split needs 1..5)"));
      }
      split = SbuPairFold(seqs, src.fold());
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("spec.sbu.split: unknown value ", src.split()));
    }
    if (!split.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("spec.sbu: ", split.status().message()));
    }
    switch (src.part()) {
      case pb::SPLIT_PART_TRAIN:
        chosen = split->train;
        break;
      case pb::SPLIT_PART_VALIDATION:
        chosen = split->validation;
        break;
      case pb::SPLIT_PART_TEST:
        chosen = split->test;
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("spec.sbu.part: unknown value ", src.part()));
    }
  }
  if (chosen.empty()) return absl::InvalidArgumentError("spec.sbu: the chosen part is empty");
  auto pool = std::make_shared<LeaderPool>();
  for (int i : chosen) {
    const MotionSequence& s = seqs[i];
    if (s.num_frames() > limits.max_frames) continue;
    pool->motions.push_back(s.leader_frames());
    pool->names.push_back(s.id + (s.role_swapped ? "/swapped" : ""));
    const int c = s.class_id >= 1 && s.class_id <= static_cast<int>(SbuClassNames().size())
                      ? ModelClassOf(model.class_names, SbuClassNames()[s.class_id - 1])
                      : -1;
    // A class the model does not have (SBU's approaching, departing for the paper's models):
    // known, but in no class's pool.
    pool->classes.push_back(c < 0 ? kNotAModelClass : c);
    if (model.needs_follower_start()) {  // where the recorded follower stands
      const float* root = s.follower_frames().row(0).data() + 3 * model.spec.root_joint;
      pool->follower_starts.push_back({root[0], root[1], root[2]});
    }
  }
  if (pool->motions.empty()) return absl::InvalidArgumentError("spec.sbu: no usable sequences");
  return std::shared_ptr<const LeaderPool>(std::move(pool));
}

absl::StatusOr<std::shared_ptr<const LeaderPool>> UploadedLeaders(const pb::UploadedLeaders& up,
                                                                  const LoadedModel& model,
                                                                  const JobLimits& limits) {
  if (up.motions_size() == 0) {
    return absl::InvalidArgumentError("spec.uploaded.motions: needs at least one motion");
  }
  auto conv = ConventionFromProto(up.convention(), "spec.uploaded.convention");
  if (!conv.ok()) return conv.status();
  const int J = model.num_joints();
  const CoordinateMap to_metres(*conv, Units::kMetres, J);
  auto pool = std::make_shared<LeaderPool>();
  for (int i = 0; i < up.motions_size(); ++i) {
    const pb::LeaderMotion& m = up.motions(i);
    const std::string field = absl::StrCat("spec.uploaded.motions[", i, "]");
    if (m.frames_size() == 0) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".frames: needs at least one frame"));
    }
    if (m.frames_size() > limits.max_frames) {
      return absl::ResourceExhaustedError(absl::StrCat(
          field, ".frames: ", m.frames_size(), " frames, the limit is ", limits.max_frames));
    }
    if (m.has_class() && (m.class_index() < 0 || m.class_index() >= model.num_classes())) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".class_index: ", m.class_index(),
                                                     " (the model has ", model.num_classes(),
                                                     " classes)"));
    }
    Frames f(m.frames_size(), 3 * J);
    for (int t = 0; t < m.frames_size(); ++t) {
      const auto& pos = m.frames(t).positions();
      if (auto s = ValidatePose(absl::MakeConstSpan(pos.data(), pos.size()), J,
                                static_cast<float>(limits.max_coordinate / conv->metres_per_unit),
                                absl::StrCat(field, ".frames[", t, "].positions"));
          !s.ok()) {
        return s;
      }
      to_metres.ToModel(pos.data(), f.row(t).data());
    }
    const float limit = static_cast<float>(limits.max_coordinate / conv->metres_per_unit);
    const std::vector<float> start =
        FollowerStartFromProto(m.has_follower_start(), m.follower_start());
    if (auto s = ValidateFollowerStart(start, model.needs_follower_start(), limit,
                                       absl::StrCat(model.name, "/", model.version),
                                       absl::StrCat(field, ".follower_start"));
        !s.ok()) {
      return s;
    }
    if (model.needs_follower_start()) {
      std::array<float, 3> metres;
      CoordinateMap(*conv, Units::kMetres, 1).ToModel(start.data(), metres.data());
      if (auto s = CheckFollowerStart(metres.data(), f.row(0).data(), model.spec.root_joint,
                                      absl::StrCat(field, ".follower_start"));
          !s.ok()) {
        return s;
      }
      pool->follower_starts.push_back(metres);
    }
    pool->motions.push_back(std::move(f));
    pool->names.push_back(m.name().empty() ? absl::StrCat("upload/", i) : m.name());
    pool->classes.push_back(m.has_class() ? m.class_index() : -1);
  }
  return std::shared_ptr<const LeaderPool>(std::move(pool));
}

std::string Num(float v) { return absl::StrFormat("%.6g", v); }

// SBU skeleton_pos.txt: frame number, the leader's 15 joints, the follower's, in raw units.
std::string SbuText(Frames leader, Frames follower) {
  SbuMetresToRaw(&leader);
  SbuMetresToRaw(&follower);
  std::string out;
  for (int t = 0; t < leader.rows(); ++t) {
    absl::StrAppend(&out, t + 1);
    for (int c = 0; c < leader.cols(); ++c) absl::StrAppend(&out, ",", Num(leader(t, c)));
    for (int c = 0; c < follower.cols(); ++c) absl::StrAppend(&out, ",", Num(follower(t, c)));
    out += '\n';
  }
  return out;
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (static_cast<unsigned char>(ch) < 0x20) {
      out += absl::StrFormat("\\u%04x", static_cast<int>(ch));
    } else {
      out += ch;
    }
  }
  return out + "\"";
}

std::string JsonFrames(const Frames& f) {
  std::string out = "[";
  for (int t = 0; t < f.rows(); ++t) {
    out += t == 0 ? "[" : ",[";
    for (int c = 0; c < f.cols(); ++c) absl::StrAppend(&out, c == 0 ? "" : ",", Num(f(t, c)));
    out += "]";
  }
  return out + "]";
}

std::string SampleJson(const ResolvedSpec& r, const pb::AugmentedSample& s, const Frames& leader,
                       const Frames& follower) {
  std::string out = absl::StrCat("{\"index\":", s.index(), ",\"source\":", JsonString(s.source()),
                                 ",\"label\":[");
  for (int k = 0; k < s.label_size(); ++k) absl::StrAppend(&out, k ? "," : "", Num(s.label(k)));
  out += "],\"class_names\":[";
  for (size_t k = 0; k < r.model->class_names.size(); ++k) {
    absl::StrAppend(&out, k ? "," : "", JsonString(r.model->class_names[k]));
  }
  absl::StrAppend(&out, "],\"fps\":", r.model->native_fps,
                  ",\"units\":\"metres\",\"joint_names\":[");
  const auto& names = r.model->skeleton->joint_names();
  for (size_t j = 0; j < names.size(); ++j)
    absl::StrAppend(&out, j ? "," : "", JsonString(names[j]));
  absl::StrAppend(&out, "],\"mirrored\":", s.mirrored() ? "true" : "false",
                  ",\"time_scale\":", Num(s.time_scale()), ",\"leader\":", JsonFrames(leader),
                  ",\"follower\":", JsonFrames(follower), "}\n");
  return out;
}

}  // namespace

std::string DefaultSbuDir(const JobLimits& limits) {
  if (!limits.default_sbu_dir.empty()) return limits.default_sbu_dir;
  if (const char* env = std::getenv("MIXMATCH_SBU_DIR"); env != nullptr && *env != 0) return env;
  return "../shared/data/sbu";
}

absl::StatusOr<std::shared_ptr<const SbuDataset>> SbuCache::Get(const std::string& root,
                                                                const std::string& field) {
  absl::MutexLock lock(&mu_);  // held while reading: concurrent submits read a root once
  if (auto it = sets_.find(root); it != sets_.end()) return it->second;
  std::error_code ec;
  if (!std::filesystem::is_directory(root, ec)) {
    return absl::NotFoundError(absl::StrCat(field, ": not a directory"));
  }
  SbuOptions options;
  options.units = Units::kMetres;
  auto data = ReadSbuDataset(root, options);
  if (!data.ok()) {
    // The reader names files by their full path: say them relative to the data set instead.
    return absl::Status(
        data.status().code(),
        absl::StrCat(field, ": ", absl::StrReplaceAll(data.status().message(), {{root, "."}})));
  }
  auto shared = std::make_shared<const SbuDataset>(*std::move(data));
  // Roots are canonical paths under one data root (ConfinedSbuRoot), so a handful at most;
  // bounded all the same: when full, one entry (the first by path) is dropped.
  if (sets_.size() >= kMaxCachedSets) sets_.erase(sets_.begin());
  sets_[root] = shared;
  return shared;
}

absl::StatusOr<ResolvedSpec> ResolveSpec(const pb::AugmentationSpec& spec,
                                         const ModelRegistry& registry, const JobLimits& limits,
                                         SbuCache* sbu, const std::string& version) {
  ResolvedSpec r;
  r.spec = spec;
  if (spec.model().name().empty()) {
    return absl::InvalidArgumentError("spec.model.name: empty");
  }
  if (!registry.loaded()) return absl::UnavailableError("models are loading");
  auto model =
      registry.Find(spec.model().name(), version.empty() ? spec.model().version() : version);
  if (!model.ok()) {
    return absl::Status(model.status().code(),
                        absl::StrCat("spec.model: ", model.status().message()));
  }
  r.model = *std::move(model);
  const LoadedModel& m = *r.model;
  const int N = m.num_classes();
  auto rig = RigFromProto(spec.rig(), m.skeleton->parents(), ClientConvention{}, "spec.rig");
  if (!rig.ok()) return rig.status();
  r.rig = *std::move(rig);

  // Labels.
  if (spec.sequences_per_class() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("spec.sequences_per_class: ", spec.sequences_per_class(), " is negative"));
  }
  if ((spec.sequences_per_class() > 0) == (spec.labels_size() > 0)) {
    return absl::InvalidArgumentError(
        "spec.labels: set exactly one of sequences_per_class and labels");
  }
  std::vector<int64_t> counts;
  if (spec.sequences_per_class() > 0) {
    for (int k = 0; k < N; ++k) {
      std::vector<float> one_hot(N, 0.f);
      one_hot[k] = 1;
      r.labels.push_back(one_hot);
      counts.push_back(spec.sequences_per_class());
    }
  } else {
    for (int i = 0; i < spec.labels_size(); ++i) {
      const pb::LabelCount& lc = spec.labels(i);
      const std::string field = absl::StrCat("spec.labels[", i, "]");
      if (!lc.has_label()) return absl::InvalidArgumentError(field + ".label: required");
      std::vector<std::string> names(lc.label().class_names().begin(),
                                     lc.label().class_names().end());
      auto lab =
          ResolveLabel(absl::MakeConstSpan(lc.label().values().data(), lc.label().values().size()),
                       names, m.class_names, field + ".label");
      if (!lab.ok()) return lab.status();
      std::vector<float> v(lab->data(), lab->data() + N);
      if (std::all_of(v.begin(), v.end(), [](float x) { return x == 0; })) {
        return absl::InvalidArgumentError(field + ".label: every weight is zero");
      }
      if (lc.count() < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(field, ".count: ", lc.count(), " is negative"));
      }
      r.labels.push_back(std::move(v));
      counts.push_back(std::max(1, lc.count()));
    }
  }
  for (int64_t c : counts) {
    r.total += c;
    r.ends.push_back(r.total);
    if (r.total > limits.max_sequences) break;
  }
  if (r.total > limits.max_sequences) {
    return absl::ResourceExhaustedError(
        absl::StrCat("spec: more than ", limits.max_sequences,
                     " sequences requested (the server's --job-max-sequences)"));
  }

  // Perturbations.
  const pb::Perturbations& p = spec.perturbations();
  if (auto s = CheckRange(p.label_scale_jitter(), 0, 1, "spec.perturbations.label_scale_jitter");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckRange(p.mirror_probability(), 0, 1, "spec.perturbations.mirror_probability");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckRange(p.time_warp(), 0, 0.5f, "spec.perturbations.time_warp"); !s.ok()) {
    return s;
  }
  if (auto s = CheckRange(p.joint_noise_metres(), 0, 0.1f, "spec.perturbations.joint_noise_metres");
      !s.ok()) {
    return s;
  }
  // Output.
  if (spec.format() == pb::OUTPUT_FORMAT_SBU_TEXT) {
    if (m.num_joints() != kSbuNumJoints) {
      return absl::InvalidArgumentError(
          absl::StrCat("spec.format: SBU text needs a 15-joint model, this one has ",
                       m.num_joints(), " (use OUTPUT_FORMAT_JSON)"));
    }
  } else if (spec.format() != pb::OUTPUT_FORMAT_JSON && spec.format() != pb::OUTPUT_FORMAT_GLB) {
    return absl::InvalidArgumentError(absl::StrCat("spec.format: unknown value ", spec.format()));
  }

  // Leaders.
  absl::StatusOr<std::shared_ptr<const LeaderPool>> pool;
  bool any_class = false;
  if (spec.has_sbu()) {
    pool = SbuLeaders(spec.sbu(), m, limits, sbu);
    any_class = spec.sbu().any_class();
  } else if (spec.has_uploaded()) {
    pool = UploadedLeaders(spec.uploaded(), m, limits);
    any_class = spec.uploaded().any_class();
  } else {
    return absl::InvalidArgumentError("spec.leaders: set sbu or uploaded");
  }
  if (!pool.ok()) return pool.status();
  r.leaders = *std::move(pool);
  r.by_class.resize(N);
  if (!any_class) {
    for (size_t i = 0; i < r.leaders->motions.size(); ++i) {
      const int c = r.leaders->classes[i];
      for (int k = 0; k < N; ++k) {
        if (c == k || c == -1) r.by_class[k].push_back(static_cast<int>(i));
      }
    }
    // A class with only unknown-class leaders, or none, draws from all.
    for (int k = 0; k < N; ++k) {
      const bool any_known = std::any_of(r.by_class[k].begin(), r.by_class[k].end(),
                                         [&](int i) { return r.leaders->classes[i] == k; });
      if (!any_known) r.by_class[k].clear();
    }
  }
  r.mirror = MirrorMap(*m.skeleton);
  return r;
}

SamplePlan PlanSample(const ResolvedSpec& r, int64_t index) {
  SamplePlan plan;
  plan.index = index;
  const size_t entry =
      static_cast<size_t>(std::upper_bound(r.ends.begin(), r.ends.end(), index) - r.ends.begin());
  const std::vector<float>& base = r.labels[std::min(entry, r.labels.size() - 1)];
  plan.class_index = static_cast<int>(std::max_element(base.begin(), base.end()) - base.begin());
  SampleRng rng(r.spec.seed(), index);
  // Fixed draw order: leader, jitter (one per class), mirror, warp, noise seed.
  const std::vector<int>& pool = r.by_class[plan.class_index];
  const uint64_t pick = rng.Next();
  plan.leader =
      pool.empty() ? static_cast<int>(pick % r.leaders->motions.size()) : pool[pick % pool.size()];
  const pb::Perturbations& p = r.spec.perturbations();
  plan.label = base;
  for (float& w : plan.label) {
    const double u = rng.Uniform();
    if (w != 0 && p.label_scale_jitter() > 0) {
      w *= static_cast<float>(1 + p.label_scale_jitter() * (2 * u - 1));
    }
  }
  plan.mirrored = rng.Uniform() < p.mirror_probability();
  const double u = rng.Uniform();
  plan.time_scale = p.time_warp() > 0 ? static_cast<float>(1 + p.time_warp() * (2 * u - 1)) : 1.f;
  plan.noise_seed = rng.Next();
  return plan;
}

std::array<float, 3> PerturbedFollowerStart(const ResolvedSpec& r, const SamplePlan& plan) {
  std::array<float, 3> p = r.leaders->follower_starts[plan.leader];
  if (plan.mirrored) {  // as PerturbedLeader: x -> 2 cx - x about the leader's first root
    p[0] = 2 * r.leaders->motions[plan.leader](0, 3 * r.model->spec.root_joint) - p[0];
  }
  return p;
}

Frames PerturbedLeader(const ResolvedSpec& r, const SamplePlan& plan) {
  const Frames& src = r.leaders->motions[plan.leader];
  const int T = static_cast<int>(src.rows());
  const int C = static_cast<int>(src.cols());
  Frames f;
  if (plan.time_scale != 1.f && T > 1) {
    // Frame k samples the source at time k * speed (linear interpolation).
    const double speed = plan.time_scale;
    const int out_t = std::max(1, static_cast<int>(std::floor((T - 1) / speed)) + 1);
    f.resize(out_t, C);
    for (int k = 0; k < out_t; ++k) {
      const double s = std::min<double>(k * speed, T - 1);
      const int a = static_cast<int>(std::floor(s));
      const int b = std::min(a + 1, T - 1);
      const float w = static_cast<float>(s - a);
      f.row(k) = (1 - w) * src.row(a) + w * src.row(b);
    }
  } else {
    f = src;
  }
  if (plan.mirrored) {
    const int root = r.model->spec.root_joint;
    const float cx = f(0, 3 * root);
    Frames m(f.rows(), C);
    for (int t = 0; t < f.rows(); ++t) {
      for (int j = 0; j < C / 3; ++j) {
        const int k = r.mirror[j];
        m(t, 3 * j) = 2 * cx - f(t, 3 * k);
        m(t, 3 * j + 1) = f(t, 3 * k + 1);
        m(t, 3 * j + 2) = f(t, 3 * k + 2);
      }
    }
    f = std::move(m);
  }
  const float sigma = r.spec.perturbations().joint_noise_metres();
  if (sigma > 0) {
    SampleRng noise(plan.noise_seed, 0);
    for (int t = 0; t < f.rows(); ++t) {
      for (int c = 0; c < C; ++c) f(t, c) += static_cast<float>(sigma * noise.Normal());
    }
  }
  return f;
}

absl::StatusOr<std::vector<pb::AugmentedSample>> GenerateSamples(const ResolvedSpec& r,
                                                                 int64_t first, int64_t count) {
  const LoadedModel& m = *r.model;
  const int J = m.num_joints();
  const int N = m.num_classes();
  const int B = static_cast<int>(count);
  std::vector<SamplePlan> plans;
  std::vector<Frames> leaders;
  std::vector<int> lengths;
  int T = 0;
  for (int b = 0; b < B; ++b) {
    plans.push_back(PlanSample(r, first + b));
    leaders.push_back(PerturbedLeader(r, plans.back()));
    lengths.push_back(static_cast<int>(leaders.back().rows()));
    T = std::max(T, lengths.back());
  }
  // Client side is metres, Y up; the model's own units inside.
  const CoordinateMap map(ClientConvention{}, m.units, J);
  nn::Mat x = nn::Mat::Zero(static_cast<int64_t>(T) * B, 3 * J);  // (T*B, 3J) time-major
  nn::Mat labels(B, N);                                           // (B, N)
  std::vector<std::vector<FrameTransform>> tfs(B);
  std::vector<float> frame(3 * J);
  for (int b = 0; b < B; ++b) {
    StreamNormalizer norm(m.spec);
    if (m.needs_follower_start()) {
      const std::array<float, 3> start = PerturbedFollowerStart(r, plans[b]);
      float start_model[3];
      CoordinateMap(ClientConvention{}, m.units, 1).ToModel(start.data(), start_model);
      norm.SetFollowerStart(start_model);
    }
    for (int t = 0; t < lengths[b]; ++t) {
      map.ToModel(leaders[b].row(t).data(), frame.data());
      tfs[b].push_back(norm.Next(frame.data()));
      NormalizeFrame(tfs[b].back(), frame.data(), x.row(static_cast<int64_t>(t) * B + b).data(), J);
    }
    for (int k = 0; k < N; ++k) labels(b, k) = plans[b].label[k];
  }
  nn::Mat y;
  gan::GeneratorCache<float> cache;
  if (auto s = gan::GeneratorForward(m.config.generator, m.params, x, labels, lengths, &y, &cache);
      !s.ok()) {
    return absl::InternalError(absl::StrCat("model: ", s.message()));
  }
  std::vector<pb::AugmentedSample> out(B);
  for (int b = 0; b < B; ++b) {
    Frames follower(lengths[b], 3 * J);
    for (int t = 0; t < lengths[b]; ++t) {
      DenormalizeFrame(tfs[b][t], y.row(static_cast<int64_t>(t) * B + b).data(), frame.data(), J);
      map.ToClient(frame.data(), follower.row(t).data());
      m.ApplyRig(r.rig, follower.row(t).data());
    }
    pb::AugmentedSample& s = out[b];
    const SamplePlan& p = plans[b];
    s.set_index(p.index);
    s.set_source(r.leaders->names[p.leader]);
    for (float w : p.label) s.add_label(w);
    s.set_class_index(p.class_index);
    s.set_class_name(m.class_names[p.class_index]);
    s.set_mirrored(p.mirrored);
    s.set_time_scale(p.time_scale);
    s.set_frames(lengths[b]);
    s.set_format(r.spec.format());
    const pb::OutputFormat f = r.spec.format();
    s.set_file_name(absl::StrFormat("%06d_%s.%s", p.index, s.class_name(),
                                    f == pb::OUTPUT_FORMAT_SBU_TEXT ? "txt"
                                    : f == pb::OUTPUT_FORMAT_GLB    ? "glb"
                                                                    : "json"));
    if (f == pb::OUTPUT_FORMAT_GLB) {
      const Skeleton& skel = *m.skeleton;
      auto glb = FormatGlbScene({{"leader", skel.joint_names(), skel.parents(), leaders[b], {}},
                                 {"follower", skel.joint_names(), skel.parents(), follower, {}}},
                                m.native_fps);
      if (!glb.ok()) return glb.status();
      s.set_data(*std::move(glb));
    } else {
      s.set_data(f == pb::OUTPUT_FORMAT_SBU_TEXT ? SbuText(leaders[b], follower)
                                                 : SampleJson(r, s, leaders[b], follower));
    }
  }
  return out;
}

}  // namespace mixmatch::server::jobs
