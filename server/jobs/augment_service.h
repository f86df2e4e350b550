// mixmatch.v1.Augmentation (proto/mixmatch/v1/augment.proto): the gRPC face of the
// augmentation jobs, and JobSystem, which owns the store, the worker pool and the service.
//
// The service uses gRPC's synchronous API: WatchJob and ReadResults are long server streams
// that wait on job progress or page through SQLite, which the callback API's reactions must
// not do; the synchronous handlers run on gRPC's own sync-server threads, never on the
// streaming step threads, and never generate (the JobRunner's workers do). Unary RPCs only
// validate and touch SQLite.
//
// Thread safety: all methods are thread-safe.
#ifndef MIXMATCH_SERVER_JOBS_AUGMENT_SERVICE_H_
#define MIXMATCH_SERVER_JOBS_AUGMENT_SERVICE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/augment.grpc.pb.h"
#include "prometheus/registry.h"
#include "server/jobs/job_runner.h"
#include "server/jobs/job_spec.h"
#include "server/jobs/job_store.h"
#include "server/jobs/jobs_options.h"
#include "server/model_registry.h"

namespace mixmatch::server::jobs {

inline constexpr char kAugmentationService[] = "mixmatch.v1.Augmentation";

// Who calls: with --tokens-file, the identity of the presented token; without, the one anonymous
// user (identity '', admin: every job is its own).
struct Caller {
  std::string identity;
  bool admin = false;  // sees and cancels every identity's jobs
};

// The caller of an authorised call; else the call's status (UNAUTHENTICATED).
using Authorizer = std::function<absl::StatusOr<Caller>(const grpc::ServerContextBase&)>;

// A change counter that watchers wait on.
class JobEvents {
 public:
  void Notify() ABSL_LOCKS_EXCLUDED(mu_);
  // Waits until the counter passes `seen`, Close() or the timeout; returns the counter.
  int64_t WaitPast(int64_t seen, absl::Duration timeout) ABSL_LOCKS_EXCLUDED(mu_);
  int64_t version() ABSL_LOCKS_EXCLUDED(mu_);
  void Close() ABSL_LOCKS_EXCLUDED(mu_);
  bool closed() ABSL_LOCKS_EXCLUDED(mu_);

 private:
  absl::Mutex mu_;
  int64_t version_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

class JobSystem;

class AugmentService final : public pb::Augmentation::Service {
 public:
  explicit AugmentService(JobSystem* system) : system_(system) {}

  grpc::Status GenerateAugmentedSet(grpc::ServerContext* ctx,
                                    const pb::GenerateAugmentedSetRequest* req,
                                    pb::GenerateAugmentedSetResponse* resp) override;
  grpc::Status GetJob(grpc::ServerContext* ctx, const pb::GetJobRequest* req,
                      pb::Job* resp) override;
  grpc::Status ListJobs(grpc::ServerContext* ctx, const pb::ListJobsRequest* req,
                        pb::ListJobsResponse* resp) override;
  grpc::Status CancelJob(grpc::ServerContext* ctx, const pb::CancelJobRequest* req,
                         pb::Job* resp) override;
  grpc::Status WatchJob(grpc::ServerContext* ctx, const pb::WatchJobRequest* req,
                        grpc::ServerWriter<pb::Job>* writer) override;
  grpc::Status ReadResults(grpc::ServerContext* ctx, const pb::ReadResultsRequest* req,
                           grpc::ServerWriter<pb::AugmentedSample>* writer) override;

 private:
  // OK when the call may proceed (authorised, jobs enabled); sets *caller.
  grpc::Status Admit(const grpc::ServerContext& ctx, Caller* caller);
  JobSystem* const system_;
};

// Store + runner + service. Without a db_path the service exists but answers UNAVAILABLE.
class JobSystem {
 public:
  // Opens the database. `limits` carries the server's frame and coordinate limits; the
  // options' max_sequences and sbu_dir override its fields.
  static absl::StatusOr<std::unique_ptr<JobSystem>> Create(const JobsOptions& options,
                                                           const ModelRegistry* registry,
                                                           prometheus::Registry* metrics,
                                                           Authorizer authorize, JobLimits limits);
  ~JobSystem();  // Shutdown()

  grpc::Service* service() { return &service_; }
  bool enabled() const { return store_ != nullptr; }
  // Starts the worker pool (call once the gRPC server is up).
  void Start();
  // Ends watchers (UNAVAILABLE) and stops the workers (see JobRunner::Stop). Idempotent.
  void Shutdown();

  JobStore* store() { return store_.get(); }
  JobRunner* runner() { return runner_.get(); }

 private:
  friend class AugmentService;
  JobSystem() : service_(this) {}

  JobsOptions options_;
  const ModelRegistry* registry_ = nullptr;
  JobLimits limits_;
  Authorizer authorize_;
  SbuCache sbu_;
  JobEvents events_;
  std::unique_ptr<JobMetrics> metrics_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<JobRunner> runner_;
  AugmentService service_;
};

}  // namespace mixmatch::server::jobs

#endif  // MIXMATCH_SERVER_JOBS_AUGMENT_SERVICE_H_
