// Augmentation job specs (server/jobs/job_spec.h): the input is a mixmatch.v1.AugmentationSpec
// in protobuf wire format (bytes that do not parse are skipped), validated with ResolveSpec
// against a registry of tiny models ("metric", "raw", "offline"; 15 joints, 6 SBU classes) and
// the SBU data set ($MIXMATCH_SBU_DIR, else ../shared/data/sbu; absent: SBU sources fail). A
// spec that validates must generate: its first sample's plan, perturbed leader and output.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz/fuzz_util.h"
#include "mixmatch/v1/augment.pb.h"
#include "server/jobs/job_spec.h"
#include "server/model_registry.h"

namespace {

namespace pb = ::mixmatch::v1;
using mixmatch::server::jobs::JobLimits;

mixmatch::server::ModelRegistry* registry;
mixmatch::server::jobs::SbuCache* sbu;
JobLimits* limits;

bool WriteSpecSeeds(const std::string& dir) {
  pb::AugmentationSpec s;
  s.mutable_model()->set_name("metric");
  s.set_sequences_per_class(1);
  s.mutable_sbu()->set_fold(1);
  s.mutable_sbu()->set_part(pb::SPLIT_PART_TEST);
  bool ok = mixmatch::fuzz::WriteSeed(dir, "sbu", s.SerializeAsString());
  s.clear_sequences_per_class();
  pb::LabelCount* lc = s.add_labels();
  lc->mutable_label()->add_class_names("pushing=0.7");
  lc->mutable_label()->add_class_names("kicking=0.3");
  lc->set_count(2);
  pb::UploadedLeaders* up = s.mutable_uploaded();
  up->mutable_convention()->set_units(pb::LENGTH_UNIT_CENTIMETRES);
  pb::LeaderMotion* m = up->add_motions();
  m->set_name("walk");
  for (int t = 0; t < 4; ++t) {
    pb::Pose* p = m->add_frames();
    for (int j = 0; j < 15; ++j) {
      p->add_positions(10.f * (j % 5) + 2.f * t);
      p->add_positions(10.f * j - 50.f);
      p->add_positions(250.f + 5.f * (j % 3));
    }
  }
  pb::Perturbations* per = s.mutable_perturbations();
  per->set_mirror_probability(0.5f);
  per->set_time_warp(0.2f);
  per->set_joint_noise_metres(0.01f);
  per->set_label_scale_jitter(0.1f);
  s.set_format(pb::OUTPUT_FORMAT_JSON);
  s.set_seed(3);
  ok = ok && mixmatch::fuzz::WriteSeed(dir, "uploaded", s.SerializeAsString());
  s.mutable_model()->set_name("axis");  // faces the follower: the motion says where it stands
  m->mutable_follower_start()->set_x(30.f);
  m->mutable_follower_start()->set_z(150.f);
  ok = ok && mixmatch::fuzz::WriteSeed(dir, "uploaded-axis", s.SerializeAsString());
  m->clear_follower_start();
  s.mutable_model()->set_name("offline");
  s.set_format(pb::OUTPUT_FORMAT_GLB);
  for (int j = 0; j < 15; ++j) s.mutable_rig()->add_bone_lengths(j == 2 ? 0.f : 0.3f);
  return ok && mixmatch::fuzz::WriteSeed(dir, "uploaded-glb-rig", s.SerializeAsString());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  mixmatch::fuzz::QuietProtobufLogs();
  mixmatch::fuzz::MaybeWriteSeeds(WriteSpecSeeds);
  using mixmatch::fuzz::TinyKind;
  const std::string root = mixmatch::fuzz::TempDir("job_spec");
  mixmatch::fuzz::WriteTinyModel(root, "metric", "1", TinyKind::kMetric);
  mixmatch::fuzz::WriteTinyModel(root, "raw", "1", TinyKind::kRaw);
  mixmatch::fuzz::WriteTinyModel(root, "offline", "1", TinyKind::kOffline);
  mixmatch::fuzz::WriteTinyModel(root, "axis", "1", TinyKind::kAxis);
  registry = new mixmatch::server::ModelRegistry(root);
  auto loaded = registry->Reload();
  mixmatch::fuzz::Require(loaded.ok() && registry->num_loaded() == 4, "tiny models");
  sbu = new mixmatch::server::jobs::SbuCache;
  limits = new JobLimits;
  const char* env = std::getenv("MIXMATCH_SBU_DIR");
  limits->default_sbu_dir =
      env != nullptr && *env != '\0' ? env : MIXMATCH_SOURCE_DIR "/../shared/data/sbu";
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  pb::AugmentationSpec spec;
  if (!spec.ParseFromArray(data, static_cast<int>(size))) return 0;
  auto r = mixmatch::server::jobs::ResolveSpec(spec, *registry, *limits, sbu);
  if (!r.ok()) return 0;
  if (r->total <= 0) __builtin_trap();  // a valid spec makes at least one sample
  const mixmatch::server::jobs::SamplePlan plan = mixmatch::server::jobs::PlanSample(*r, 0);
  (void)mixmatch::server::jobs::PerturbedLeader(*r, plan);
  if (!r->leaders->follower_starts.empty()) {
    (void)mixmatch::server::jobs::PerturbedFollowerStart(*r, plan);
  }
  auto samples = mixmatch::server::jobs::GenerateSamples(*r, 0, 1);
  if (!samples.ok()) {  // validation must catch what generation cannot do
    std::fprintf(stderr, "GenerateSamples: %s\n", samples.status().ToString().c_str());
    __builtin_trap();
  }
  return 0;
}
