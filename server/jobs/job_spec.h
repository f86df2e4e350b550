// Augmentation job specs: validation (everything a submission can get wrong is found here,
// before anything is queued), the per-sample plan derived from the seed, and the batched
// generation of samples.
//
// Determinism: sample i's random choices (leader, label jitter, mirroring, time warp, noise)
// come from a SplitMix64 stream seeded with (seed, i) only, so any subset of samples can be
// regenerated alone: a resumed job writes what an uninterrupted one would. Generation runs in
// fixed, index-aligned batches of kJobBatch samples (the batch composition, hence float
// rounding, is the same however often a job is resumed).
//
// Thread safety: ResolvedSpec is immutable and shareable; SbuCache is thread-safe;
// GenerateSamples may run concurrently on different threads (each call owns its scratch).
#ifndef MIXMATCH_SERVER_JOBS_JOB_SPEC_H_
#define MIXMATCH_SERVER_JOBS_JOB_SPEC_H_

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "mixmatch/v1/augment.pb.h"
#include "model/data/motion.h"
#include "model/data/sbu_reader.h"
#include "server/model_registry.h"

namespace mixmatch::server::jobs {

namespace pb = ::mixmatch::v1;

// Samples per batched GeneratorForward; batches cover [k * kJobBatch, (k + 1) * kJobBatch).
inline constexpr int kJobBatch = 16;

struct JobLimits {
  int64_t max_sequences = 10000;  // default 10000 samples per job (RESOURCE_EXHAUSTED above)
  int max_frames = 10000;         // default 10000 frames per uploaded motion
  float max_coordinate = 100;     // default 100: largest |coordinate| of an upload, metres
  // Default SBU root for SbuSource.path = "" (empty: $MIXMATCH_SBU_DIR, else ../shared/data/sbu).
  std::string default_sbu_dir;
};

// The SBU root: limits.default_sbu_dir, else $MIXMATCH_SBU_DIR, else ../shared/data/sbu.
std::string DefaultSbuDir(const JobLimits& limits);

// SBU data sets read once per root directory and kept for the server's life.
class SbuCache {
 public:
  // NotFound naming `field` when the root is not a readable directory; the reader's error
  // (file and line) for malformed data.
  absl::StatusOr<std::shared_ptr<const SbuDataset>> Get(const std::string& root,
                                                        const std::string& field)
      ABSL_LOCKS_EXCLUDED(mu_);

 private:
  static constexpr size_t kMaxCachedSets = 8;
  absl::Mutex mu_;
  std::map<std::string, std::shared_ptr<const SbuDataset>> sets_ ABSL_GUARDED_BY(mu_);
};

// Leader motions in metres, Y up, with the model's skeleton.
struct LeaderPool {
  std::vector<Frames> motions;     // (T_i, 3J)
  std::vector<std::string> names;  // SBU ids or upload names
  std::vector<int> classes;  // model class per motion; -1 unknown, -2 not a class of the model
  // Per motion, the follower's root at frame 0 (x, y, z): for models that face the follower
  // (LoadedModel::needs_follower_start), else empty.
  std::vector<std::array<float, 3>> follower_starts;
};

// A validated spec, ready to generate.
struct ResolvedSpec {
  pb::AugmentationSpec spec;
  std::shared_ptr<const LoadedModel> model;
  std::vector<std::vector<float>> labels;  // per label entry (N)
  std::vector<int64_t> ends;               // cumulative sample counts per entry
  int64_t total = 0;
  std::shared_ptr<const LeaderPool> leaders;
  // Per model class: the leaders drawn for a label of that class (all leaders when empty).
  std::vector<std::vector<int>> by_class;
  std::vector<int> mirror;   // (J) the joint exchanged with j by mirroring (j itself if none)
  int64_t total_frames = 0;  // sum over samples of the leader's frames before warping (approx.)
  std::vector<float> rig;    // (J) the followers' bone lengths in metres; empty = the model's
};

// Validates `spec` completely. Errors: InvalidArgument naming the field, NotFound for an
// unknown model/version or data path, ResourceExhausted over the limits, Unavailable while the
// registry has not loaded. `version` overrides spec.model.version (a job keeps the version it
// was submitted with).
absl::StatusOr<ResolvedSpec> ResolveSpec(const pb::AugmentationSpec& spec,
                                         const ModelRegistry& registry, const JobLimits& limits,
                                         SbuCache* sbu, const std::string& version = "");

// Sample i's random choices.
struct SamplePlan {
  int64_t index = 0;
  std::vector<float> label;  // (N) after jitter
  int class_index = 0;       // argmax of the unjittered label
  int leader = 0;            // index into LeaderPool
  bool mirrored = false;
  float time_scale = 1;
  uint64_t noise_seed = 0;
};
SamplePlan PlanSample(const ResolvedSpec& r, int64_t index);

// The leader of a plan after its perturbations (metres, Y up).
Frames PerturbedLeader(const ResolvedSpec& r, const SamplePlan& plan);
// Its follower's start position (metres, Y up; mirrored with the leader). REQUIRES: the pool
// has follower_starts.
std::array<float, 3> PerturbedFollowerStart(const ResolvedSpec& r, const SamplePlan& plan);

// Generates samples [first, first + count) with one batched GeneratorForward.
// REQUIRES: 0 <= first, first + count <= r.total.
absl::StatusOr<std::vector<pb::AugmentedSample>> GenerateSamples(const ResolvedSpec& r,
                                                                 int64_t first, int64_t count);

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_JOB_SPEC_H_
