// Validation of the Generate RPC's request (mixmatch.v1.GenerateRequest in wire format; bytes
// that do not parse are skipped) and the inference it leads to (server/requests.h RunGenerate,
// what the server runs), on tiny models: the model name "offline" picks the offline one,
// "axis" the one facing the follower (follower_start), anything else the online metric one. A
// request that validates must run: an Internal error (the model failing on a validated input) is a
// finding.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "mixmatch/v1/reaction.pb.h"
#include "server/requests.h"

namespace pb = ::mixmatch::v1;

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
    ok = ok && mixmatch::fuzz::WriteSeed(dir, "offline-cm-z-rig", req.SerializeAsString());
    req.mutable_model()->set_name("axis");
    req.mutable_follower_start()->set_x(30);
    req.mutable_follower_start()->set_y(-250);
    req.mutable_follower_start()->set_z(-50);
    return ok && mixmatch::fuzz::WriteSeed(dir, "axis-cm-z", req.SerializeAsString());
  });
  mixmatch::fuzz::TinyModel(mixmatch::fuzz::TinyKind::kMetric);
  mixmatch::fuzz::TinyModel(mixmatch::fuzz::TinyKind::kOffline);
  mixmatch::fuzz::TinyModel(mixmatch::fuzz::TinyKind::kAxis);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  pb::GenerateRequest req;
  if (!req.ParseFromArray(data, static_cast<int>(size))) return 0;
  using mixmatch::fuzz::TinyKind;
  const auto model = mixmatch::fuzz::TinyModel(req.model().name() == "offline" ? TinyKind::kOffline
                                               : req.model().name() == "axis"  ? TinyKind::kAxis
                                                                               : TinyKind::kMetric);
  pb::GenerateResponse resp;
  const absl::Status s =
      mixmatch::server::RunGenerate(*model, req, {}, &resp, [] { return false; });
  if (s.code() == absl::StatusCode::kInternal) __builtin_trap();
  return 0;
}
