#include "server/jobs/augment_service.h"

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server::jobs {
namespace {

// absl and gRPC status codes share the google.rpc.Code numbering.
grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

grpc::Status Invalid(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message);
}

absl::Status CheckRequestId(const std::string& id) {
  if (id.size() > 128) {
    return absl::InvalidArgumentError(
        absl::StrCat("request_id: ", id.size(), " characters, at most 128"));
  }
  for (size_t i = 0; i < id.size(); ++i) {
    const char c = id[i];
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != ':' &&
        c != '-') {
      return absl::InvalidArgumentError(
          absl::StrCat("request_id: character ", i, " is not one of [A-Za-z0-9._:-]"));
    }
  }
  return absl::OkStatus();
}

// How long a watcher sleeps between checks when nothing is notified (other processes may
// change the database; a restart's recovery is seen this way too).
constexpr absl::Duration kWatchPoll = absl::Milliseconds(500);
constexpr int kReadPage = 32;

}  // namespace

// ---------------------------------------------------------------------------------------------

void JobEvents::Notify() {
  absl::MutexLock lock(&mu_);
  ++version_;
}

int64_t JobEvents::WaitPast(int64_t seen, absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  auto changed = [this, seen]()
                     ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || version_ > seen; };
  mu_.AwaitWithTimeout(absl::Condition(&changed), timeout);
  return version_;
}

int64_t JobEvents::version() {
  absl::MutexLock lock(&mu_);
  return version_;
}

void JobEvents::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

bool JobEvents::closed() {
  absl::MutexLock lock(&mu_);
  return closed_;
}

// ---------------------------------------------------------------------------------------------

// The jobs `caller` may see and cancel.
static Visibility VisibleTo(const Caller& caller) {
  return caller.admin ? Visibility::All() : Visibility::Of(caller.identity);
}

grpc::Status AugmentService::Admit(const grpc::ServerContext& ctx, Caller* caller) {
  *caller = Caller{"", true};
  if (system_->authorize_) {
    auto who = system_->authorize_(ctx);
    if (!who.ok()) return ToGrpc(who.status());
    *caller = *std::move(who);
  }
  if (!system_->enabled()) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                        "augmentation jobs are off: the server runs without --jobs-db");
  }
  if (system_->events_.closed()) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
  }
  return grpc::Status::OK;
}

grpc::Status AugmentService::GenerateAugmentedSet(grpc::ServerContext* ctx,
                                                  const pb::GenerateAugmentedSetRequest* req,
                                                  pb::GenerateAugmentedSetResponse* resp) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (auto s = CheckRequestId(req->request_id()); !s.ok()) return ToGrpc(s);
  if (!req->has_spec()) return Invalid("spec: required");
  // Everything is validated (model, labels, data, limits) before anything is queued.
  auto resolved = ResolveSpec(req->spec(), *system_->registry_, system_->limits_, &system_->sbu_);
  if (!resolved.ok()) return ToGrpc(resolved.status());
  auto created = system_->store_->Create(caller.identity, req->request_id(), req->spec(),
                                         resolved->total, resolved->model->version);
  if (!created.ok()) return ToGrpc(created.status());
  *resp->mutable_job() = created->first;
  resp->set_created(created->second);
  if (created->second) {
    spdlog::info("job {} queued: {} sequences, model {} {}{}", created->first.id(), resolved->total,
                 resolved->model->name, resolved->model->version,
                 req->request_id().empty() ? "" : " request_id " + req->request_id());
    system_->events_.Notify();
    system_->runner_->Wake();
  }
  return grpc::Status::OK;
}

grpc::Status AugmentService::GetJob(grpc::ServerContext* ctx, const pb::GetJobRequest* req,
                                    pb::Job* resp) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (req->id().empty()) return Invalid("id: empty");
  auto job = system_->store_->Get(req->id(), true, VisibleTo(caller));
  if (!job.ok()) return ToGrpc(job.status());
  *resp = *std::move(job);
  return grpc::Status::OK;
}

grpc::Status AugmentService::ListJobs(grpc::ServerContext* ctx, const pb::ListJobsRequest* req,
                                      pb::ListJobsResponse* resp) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (req->limit() < 0) return Invalid(absl::StrCat("limit: ", req->limit(), " is negative"));
  if (!pb::JobState_IsValid(req->state())) {
    return Invalid(absl::StrCat("state: unknown value ", req->state()));
  }
  const int limit = req->limit() == 0 ? 100 : std::min(req->limit(), 1000);
  auto jobs = system_->store_->List(req->state(), limit, req->before_id(), VisibleTo(caller));
  if (!jobs.ok()) return ToGrpc(jobs.status());
  for (pb::Job& j : *jobs) *resp->add_jobs() = std::move(j);
  return grpc::Status::OK;
}

grpc::Status AugmentService::CancelJob(grpc::ServerContext* ctx, const pb::CancelJobRequest* req,
                                       pb::Job* resp) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (req->id().empty()) return Invalid("id: empty");
  auto job = system_->store_->RequestCancel(req->id(), VisibleTo(caller));
  if (!job.ok()) return ToGrpc(job.status());
  spdlog::info("job {}: cancel requested ({})", req->id(), pb::JobState_Name(job->state()));
  system_->events_.Notify();
  *resp = *std::move(job);
  return grpc::Status::OK;
}

grpc::Status AugmentService::WatchJob(grpc::ServerContext* ctx, const pb::WatchJobRequest* req,
                                      grpc::ServerWriter<pb::Job>* writer) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (req->id().empty()) return Invalid("id: empty");
  const Visibility visible = VisibleTo(caller);
  std::string last;
  int64_t seen = system_->events_.version();
  bool first = true;
  for (;;) {
    auto job = system_->store_->Get(req->id(), /*with_spec=*/first, visible);
    if (!job.ok()) return ToGrpc(job.status());  // NOT_FOUND (also when purged meanwhile)
    pb::Job key = *job;
    key.clear_spec();
    std::string bytes;
    key.SerializeToString(&bytes);
    if (bytes != last) {
      if (!writer->Write(*job)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
      last = std::move(bytes);
    }
    first = false;
    if (IsFinished(job->state())) return grpc::Status::OK;
    seen = system_->events_.WaitPast(seen, kWatchPoll);
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    if (system_->events_.closed()) {
      return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                          "the server is shutting down; watch again after it restarts");
    }
  }
}

grpc::Status AugmentService::ReadResults(grpc::ServerContext* ctx,
                                         const pb::ReadResultsRequest* req,
                                         grpc::ServerWriter<pb::AugmentedSample>* writer) {
  Caller caller;
  if (auto s = Admit(*ctx, &caller); !s.ok()) return s;
  if (req->id().empty()) return Invalid("id: empty");
  auto job = system_->store_->Get(req->id(), false, VisibleTo(caller));
  if (!job.ok()) return ToGrpc(job.status());
  if (job->state() != pb::JOB_STATE_SUCCEEDED) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        absl::StrCat("id: job ", req->id(), " is ", pb::JobState_Name(job->state()),
                                     "; results are readable once it SUCCEEDED"));
  }
  if (req->offset() < 0 || req->offset() > job->total_sequences()) {
    return Invalid(
        absl::StrCat("offset: ", req->offset(), " is outside [0, ", job->total_sequences(), "]"));
  }
  if (req->limit() < 0) return Invalid(absl::StrCat("limit: ", req->limit(), " is negative"));
  const int64_t end = req->limit() == 0
                          ? job->total_sequences()
                          : std::min(job->total_sequences(), req->offset() + req->limit());
  for (int64_t at = req->offset(); at < end;) {
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    auto page = system_->store_->ReadSamples(req->id(), at, std::min<int64_t>(kReadPage, end - at));
    if (!page.ok()) return ToGrpc(page.status());
    if (page->empty()) {
      return grpc::Status(grpc::StatusCode::DATA_LOSS,
                          absl::StrCat("job ", req->id(), ": sample ", at, " is missing"));
    }
    for (const pb::AugmentedSample& s : *page) {
      if (!writer->Write(s)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    }
    at += static_cast<int64_t>(page->size());
  }
  return grpc::Status::OK;
}

// ---------------------------------------------------------------------------------------------

absl::StatusOr<std::unique_ptr<JobSystem>> JobSystem::Create(const JobsOptions& options,
                                                             const ModelRegistry* registry,
                                                             prometheus::Registry* metrics,
                                                             Authorizer authorize,
                                                             JobLimits limits) {
  std::unique_ptr<JobSystem> js(new JobSystem());
  js->options_ = options;
  js->registry_ = registry;
  js->authorize_ = std::move(authorize);
  limits.max_sequences = options.max_sequences;
  if (!options.sbu_dir.empty()) limits.default_sbu_dir = options.sbu_dir;
  js->limits_ = limits;
  js->metrics_ = std::make_unique<JobMetrics>(metrics);
  if (options.db_path.empty()) return js;
  JobStoreOptions so;
  so.path = options.db_path;
  so.retention = options.retention;
  so.max_attempts = options.max_attempts;
  so.now_ms = options.now_ms;
  auto store = JobStore::Open(so);
  if (!store.ok()) return store.status();
  js->store_ = *std::move(store);
  RunnerOptions ro;
  ro.workers = options.workers;
  ro.lease = options.lease;
  ro.nice = options.nice;
  ro.poll = options.poll;
  ro.purge_every = options.purge_every;
  ro.after_batch = options.after_batch;
  ro.batch_delay = options.batch_delay;
  JobSystem* p = js.get();
  js->runner_ = std::make_unique<JobRunner>(ro, js->store_.get(), registry, js->limits_, &js->sbu_,
                                            js->metrics_.get(),
                                            [p](const std::string&) { p->events_.Notify(); });
  return js;
}

JobSystem::~JobSystem() { Shutdown(); }

void JobSystem::Start() {
  if (runner_ == nullptr) return;
  runner_->Start();
  spdlog::info("augmentation jobs: {} (workers {}, lease {}, retention {})",
               JobStore::Redacted(options_.db_path), options_.workers,
               absl::FormatDuration(options_.lease), absl::FormatDuration(options_.retention));
}

void JobSystem::Shutdown() {
  events_.Close();
  if (runner_ != nullptr) runner_->Stop();
}

}  // namespace mixmatch::server::jobs
