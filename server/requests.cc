#include "server/requests.h"

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "model/data/normalize.h"
#include "model/gan/generator.h"
#include "server/convention_proto.h"
#include "server/coordinates.h"

namespace mixmatch::server {

namespace pb = ::mixmatch::v1;

absl::StatusOr<nn::Mat> LabelFromProto(const pb::Label& label, const LoadedModel& model,
                                       absl::string_view field) {
  std::vector<std::string> names(label.class_names().begin(), label.class_names().end());
  return ResolveLabel(absl::MakeConstSpan(label.values().data(), label.values().size()), names,
                      model.class_names, field);
}

absl::StatusOr<std::unique_ptr<ReactionSession>> SessionFromConfig(
    const pb::SessionConfig& c, std::shared_ptr<const LoadedModel> model,
    const SessionDefaults& defaults) {
  auto label = LabelFromProto(c.label(), *model, "config.label");
  if (!label.ok()) return label.status();
  auto conv = ConventionFromProto(c.convention(), "config.convention");
  if (!conv.ok()) return conv.status();
  SessionOptions so;
  switch (c.resample()) {
    case pb::RESAMPLE_DEFAULT:
    case pb::RESAMPLE_FORECAST:
      so.resample = Resample::kForecast;
      break;
    case pb::RESAMPLE_EXTRAPOLATE:
      so.resample = Resample::kExtrapolate;
      break;
    case pb::RESAMPLE_INTERPOLATE:
      so.resample = Resample::kInterpolate;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("config.resample: unknown value ", c.resample()));
  }
  auto rig = RigFromProto(c.rig(), model->skeleton->parents(), *conv, "config.rig");
  if (!rig.ok()) return rig.status();
  so.rig = *std::move(rig);
  so.client_fps = c.fps();
  so.label_blend_frames =
      c.label_blend_frames() == 0 ? defaults.label_blend_frames : c.label_blend_frames();
  so.convention = *conv;
  so.forecast_gain = defaults.forecast_gain;
  so.max_abs_coordinate = defaults.max_coordinate;
  so.tick_phase = defaults.tick_phase;
  // Checked by Create (for restored sessions too); kept only where used.
  if (model->needs_follower_start()) {
    so.follower_start = FollowerStartFromProto(c.has_follower_start(), c.follower_start());
  }
  return ReactionSession::Create(std::move(model), *label, so);
}

absl::StatusOr<std::unique_ptr<ReactionSession>> ResumeSession(const ModelRegistry& registry,
                                                               const pb::SessionConfig& c,
                                                               int64_t now_ns) {
  const char* set = c.has_label()                 ? "label"
                    : c.fps() != 0                ? "fps"
                    : c.has_convention()          ? "convention"
                    : c.label_blend_frames() != 0 ? "label_blend_frames"
                    : c.resample() != 0           ? "resample"
                    : c.has_rig()                 ? "rig"
                    : c.has_follower_start()      ? "follower_start"
                                                  : nullptr;
  if (set != nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        "config.", set,
        ": must be unset with config.resume (the token holds the session's settings)"));
  }
  internal::SessionSnapshot snap;
  if (!snap.ParseFromString(c.resume())) {
    return absl::InvalidArgumentError("config.resume: not a resume token (unparsable)");
  }
  if (snap.model_name() != c.model().name() ||
      (!c.model().version().empty() && snap.model_version() != c.model().version())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "config.resume: the token is of model ", snap.model_name(), "/", snap.model_version(),
        ", config.model asks for ", c.model().name(), "/", c.model().version()));
  }
  auto model = registry.Find(snap.model_name(), snap.model_version());
  if (!model.ok()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "config.resume: the token is of model ", snap.model_name(), "/", snap.model_version(),
        ", which this server does not hold (", model.status().message(), ")"));
  }
  return ReactionSession::Restore(*std::move(model), snap, now_ns);
}

absl::Status RunGenerate(const LoadedModel& m, const pb::GenerateRequest& req,
                         const GenerateLimits& limits, pb::GenerateResponse* resp,
                         const std::function<bool()>& cancelled) {
  auto label = LabelFromProto(req.label(), m, "label");
  if (!label.ok()) return label.status();
  auto conv = ConventionFromProto(req.convention(), "convention");
  if (!conv.ok()) return conv.status();
  const int T = req.leader_size();
  const int J = m.num_joints();
  if (T == 0) return absl::InvalidArgumentError("leader: needs at least one frame");
  if (T > limits.max_frames) {
    return absl::ResourceExhaustedError(
        absl::StrCat("leader: ", T, " frames, the limit is ", limits.max_frames));
  }
  auto rig = RigFromProto(req.rig(), m.skeleton->parents(), *conv, "rig");
  if (!rig.ok()) return rig.status();
  const float limit = static_cast<float>(limits.max_coordinate / conv->metres_per_unit);
  const std::vector<float> start =
      FollowerStartFromProto(req.has_follower_start(), req.follower_start());
  if (auto s = ValidateFollowerStart(start, m.needs_follower_start(), limit,
                                     absl::StrCat(m.name, "/", m.version), "follower_start");
      !s.ok()) {
    return s;
  }
  const CoordinateMap map(*conv, m.units, J);
  StreamNormalizer norm(m.spec);
  float start_model[3];
  if (m.needs_follower_start()) {
    CoordinateMap(*conv, m.units, 1).ToModel(start.data(), start_model);
    norm.SetFollowerStart(start_model);
  }
  std::vector<FrameTransform> tfs(T);
  nn::Mat x(T, 3 * J);
  std::vector<float> model_frame(3 * J);
  for (int t = 0; t < T; ++t) {
    const auto& pos = req.leader(t).positions();
    if (auto s = ValidatePose(absl::MakeConstSpan(pos.data(), pos.size()), J, limit,
                              absl::StrCat("leader[", t, "].positions"));
        !s.ok()) {
      return s;
    }
    map.ToModel(pos.data(), model_frame.data());
    if (t == 0 && m.needs_follower_start()) {
      if (auto s = CheckFollowerStart(start_model, model_frame.data(), m.spec.root_joint,
                                      "follower_start");
          !s.ok()) {
        return s;
      }
    }
    tfs[t] = norm.Next(model_frame.data());
    NormalizeFrame(tfs[t], model_frame.data(), x.row(t).data(), J);
  }
  if (cancelled()) return absl::CancelledError("cancelled");
  nn::Mat y;
  gan::GeneratorCache<float> cache;
  const std::vector<int> lengths = {T};
  if (auto s = gan::GeneratorForward(m.config.generator, m.params, x, *label, lengths, &y, &cache);
      !s.ok()) {
    return absl::InternalError(absl::StrCat("model: ", s.message()));
  }
  if (cancelled()) return absl::CancelledError("cancelled");
  resp->set_model_version(m.version);
  for (int t = 0; t < T; ++t) {
    DenormalizeFrame(tfs[t], y.row(t).data(), model_frame.data(), J);
    auto* pose = resp->add_follower()->mutable_positions();
    pose->Resize(3 * J, 0.f);
    map.ToClient(model_frame.data(), pose->mutable_data());
    m.ApplyRig(*rig, pose->mutable_data());
  }
  return absl::OkStatus();
}

}  // namespace mixmatch::server
