// Validation of the Generate RPC's request (mixmatch.v1.GenerateRequest in wire format; bytes
// that do not parse are skipped) and the inference it leads to, on tiny models: the model
// name "offline" picks the offline one, anything else the online metric one.
//
// The steps are server.cc's RunGenerate, which sits in that file's anonymous namespace beside
// the gRPC service: the same public validators (ResolveLabel, ConventionFromProto, RigFromProto,
// ValidatePose) in the same order, then the normalisation and GeneratorForward. Keep in step.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "fuzz/fuzz_util.h"
#include "mixmatch/v1/reaction.pb.h"
#include "model/data/normalize.h"
#include "server/convention_proto.h"
#include "server/coordinates.h"

namespace {

namespace pb = ::mixmatch::v1;
using mixmatch::server::LoadedModel;

constexpr int kMaxGenerateFrames = 10000;  // ServerOptions::max_generate_frames' default
constexpr float kMaxCoordinate = 100;      // ServerOptions::max_coordinate's default

absl::Status Generate(const LoadedModel& m, const pb::GenerateRequest& req) {
  using namespace mixmatch::server;  // NOLINT: the fuzz target mirrors server.cc
  namespace nn = mixmatch::nn;
  std::vector<std::string> names(req.label().class_names().begin(),
                                 req.label().class_names().end());
  auto label =
      ResolveLabel(absl::MakeConstSpan(req.label().values().data(), req.label().values().size()),
                   names, m.class_names, "label");
  if (!label.ok()) return label.status();
  auto conv = ConventionFromProto(req.convention(), "convention");
  if (!conv.ok()) return conv.status();
  const int T = req.leader_size();
  const int J = m.num_joints();
  if (T == 0) return absl::InvalidArgumentError("leader: needs at least one frame");
  if (T > kMaxGenerateFrames) return absl::ResourceExhaustedError("leader: frames");
  auto rig = RigFromProto(req.rig(), m.skeleton->parents(), *conv, "rig");
  if (!rig.ok()) return rig.status();
  const CoordinateMap map(*conv, m.units, J);
  mixmatch::StreamNormalizer norm(m.spec);
  std::vector<mixmatch::FrameTransform> tfs(T);
  nn::Mat x(T, 3 * J);
  std::vector<float> model_frame(3 * J);
  for (int t = 0; t < T; ++t) {
    const auto& pos = req.leader(t).positions();
    if (auto s = ValidatePose(absl::MakeConstSpan(pos.data(), pos.size()), J,
                              static_cast<float>(kMaxCoordinate / conv->metres_per_unit),
                              absl::StrCat("leader[", t, "].positions"));
        !s.ok()) {
      return s;
    }
    map.ToModel(pos.data(), model_frame.data());
    tfs[t] = norm.Next(model_frame.data());
    mixmatch::NormalizeFrame(tfs[t], model_frame.data(), x.row(t).data(), J);
  }
  nn::Mat y;
  mixmatch::gan::GeneratorCache<float> cache;
  const std::vector<int> lengths = {T};
  if (auto s = mixmatch::gan::GeneratorForward(m.config.generator, m.params, x, *label, lengths, &y,
                                               &cache);
      !s.ok()) {
    __builtin_trap();  // a validated request must run (server.cc answers INTERNAL)
  }
  pb::GenerateResponse resp;
  for (int t = 0; t < T; ++t) {
    mixmatch::DenormalizeFrame(tfs[t], y.row(t).data(), model_frame.data(), J);
    auto* pose = resp.add_follower()->mutable_positions();
    pose->Resize(3 * J, 0.f);
    map.ToClient(model_frame.data(), pose->mutable_data());
    m.ApplyRig(*rig, pose->mutable_data());
  }
  return absl::OkStatus();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::QuietProtobufLogs();
  mixmatch::fuzz::MaybeWriteSeeds([](const std::string& dir) {
    pb::GenerateRequest req;
    req.mutable_model()->set_name("metric");
    req.mutable_label()->add_values(1);
    for (int k = 1; k < 6; ++k) req.mutable_label()->add_values(0);
    for (int t = 0; t < 3; ++t) {
      pb::Pose* p = req.add_leader();
      for (int j = 0; j < 15; ++j) {
        p->add_positions(0.1f * (j % 5) + 0.02f * t);
        p->add_positions(0.1f * j - 0.5f);
        p->add_positions(2.5f + 0.05f * (j % 3));
      }
    }
    bool ok = mixmatch::fuzz::WriteSeed(dir, "metric", req.SerializeAsString());
    req.mutable_model()->set_name("offline");
    req.mutable_label()->Clear();
    req.mutable_label()->add_class_names("hugging");
    req.mutable_convention()->set_units(pb::LENGTH_UNIT_CENTIMETRES);
    req.mutable_convention()->set_up(pb::UP_AXIS_Z);
    for (int j = 0; j < 15; ++j) req.mutable_rig()->add_bone_lengths(j == 2 ? 0.f : 25.f);
    return ok && mixmatch::fuzz::WriteSeed(dir, "offline-cm-z-rig", req.SerializeAsString());
  });
  mixmatch::fuzz::TinyModel(mixmatch::fuzz::TinyKind::kMetric);
  mixmatch::fuzz::TinyModel(mixmatch::fuzz::TinyKind::kOffline);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  pb::GenerateRequest req;
  if (!req.ParseFromArray(data, static_cast<int>(size))) return 0;
  const auto model = mixmatch::fuzz::TinyModel(req.model().name() == "offline"
                                                   ? mixmatch::fuzz::TinyKind::kOffline
                                                   : mixmatch::fuzz::TinyKind::kMetric);
  (void)Generate(*model, req);
  return 0;
}
