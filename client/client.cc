#include "client/client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "model/util/file.h"

namespace mixmatch::client {
namespace {

thread_local int g_last_attempts = 0;

std::chrono::system_clock::time_point DeadlineAfter(absl::Duration d) {
  return std::chrono::system_clock::now() + std::chrono::microseconds(absl::ToInt64Microseconds(d));
}

}  // namespace

absl::Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

LatencySummary Summarize(std::vector<double> seconds) {
  LatencySummary s;
  if (seconds.empty()) return s;
  std::sort(seconds.begin(), seconds.end());
  s.count = static_cast<int64_t>(seconds.size());
  double sum = 0;
  for (double v : seconds) sum += v;
  s.mean = sum / static_cast<double>(s.count);
  auto rank = [&](double p) {
    const int64_t i = static_cast<int64_t>(std::ceil(p * static_cast<double>(s.count))) - 1;
    return seconds[std::clamp<int64_t>(i, 0, s.count - 1)];
  };
  s.p50 = rank(0.50);
  s.p95 = rank(0.95);
  s.p99 = rank(0.99);
  s.max = seconds.back();
  return s;
}

std::string FormatLatency(const LatencySummary& s) {
  return absl::StrFormat("p50 %.3f ms  p95 %.3f ms  p99 %.3f ms  max %.3f ms  (n=%d)", s.p50 * 1e3,
                         s.p95 * 1e3, s.p99 * 1e3, s.max * 1e3, s.count);
}

absl::StatusOr<pb::Label> ResolveLabel(const std::string& text,
                                       const std::vector<std::string>& class_names) {
  const std::string valid = absl::StrCat("valid names: ", absl::StrJoin(class_names, ", "));
  std::vector<std::string> entries = absl::StrSplit(text, ',', absl::SkipWhitespace());
  if (entries.empty()) return absl::InvalidArgumentError("--label: empty; " + valid);
  std::vector<float> values(class_names.size(), 0.f);
  std::vector<bool> used(class_names.size(), false);
  for (std::string entry : entries) {
    entry = std::string(absl::StripAsciiWhitespace(entry));
    float weight = 1.f;
    if (const size_t eq = entry.find('='); eq != std::string::npos) {
      const std::string w(absl::StripAsciiWhitespace(entry.substr(eq + 1)));
      if (!absl::SimpleAtof(w, &weight) || !std::isfinite(weight)) {
        return absl::InvalidArgumentError(
            absl::StrCat("--label: weight \"", w, "\" of \"", entry, "\" is not a number"));
      }
      entry = std::string(absl::StripAsciiWhitespace(entry.substr(0, eq)));
    }
    const std::string name = absl::AsciiStrToLower(entry);
    if (name.empty()) return absl::InvalidArgumentError("--label: empty class name; " + valid);
    auto find = [&](const std::string& key, bool prefix) {
      std::vector<int> hits;
      for (size_t k = 0; k < class_names.size(); ++k) {
        const std::string c = absl::AsciiStrToLower(class_names[k]);
        if (prefix ? absl::StartsWith(c, key) : c == key) hits.push_back(static_cast<int>(k));
      }
      return hits;
    };
    std::vector<int> hits = find(name, false);
    if (hits.empty()) hits = find(name, true);
    if (hits.empty() && name.size() > 2 && name.back() == 'e') {
      hits = find(name.substr(0, name.size() - 1), true);
    }
    if (hits.size() > 1) {
      std::vector<std::string> names;
      for (int k : hits) names.push_back(class_names[k]);
      return absl::InvalidArgumentError(absl::StrCat("--label: \"", entry, "\" is ambiguous (",
                                                     absl::StrJoin(names, ", "), "); ", valid));
    }
    if (hits.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--label: unknown class \"", entry, "\"; ", valid));
    }
    if (used[hits[0]]) {
      return absl::InvalidArgumentError(
          absl::StrCat("--label: class ", class_names[hits[0]], " given twice"));
    }
    used[hits[0]] = true;
    values[hits[0]] = weight;
  }
  pb::Label label;
  for (float v : values) label.add_values(v);
  return label;
}

absl::StatusOr<pb::Label> LabelFromVector(const std::string& text, int n) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  pb::Label label;
  for (const std::string& p : parts) {
    float v;
    if (!absl::SimpleAtof(absl::StripAsciiWhitespace(p), &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--label-vector: \"", p, "\" is not a number"));
    }
    label.add_values(v);
  }
  if (label.values_size() != n) {
    return absl::InvalidArgumentError(absl::StrCat("--label-vector: ", label.values_size(),
                                                   " values, the model has ", n, " classes"));
  }
  return label;
}

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> MakeCredentials(
    const ConnectOptions& options) {
  if (options.tls_ca_file.empty()) return grpc::InsecureChannelCredentials();
  auto ca = ReadFileToString(options.tls_ca_file);
  if (!ca.ok()) return ca.status();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = *ca;
  return grpc::SslCredentials(ssl);
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& target,
                                                           const ConnectOptions& options,
                                                           grpc::ChannelArguments args) {
  auto creds = MakeCredentials(options);
  if (!creds.ok()) return creds.status();
  if (!options.lb_policy.empty()) {
    // As a default service config (the resolver's own, if any, takes precedence).
    args.SetServiceConfigJSON(
        absl::StrCat(R"({"loadBalancingConfig": [{")", options.lb_policy, R"(": {}}]})"));
  }
  return grpc::CreateCustomChannel(target, *creds, args);
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const std::string& target,
                                                        const ConnectOptions& options) {
  auto channel = MakeChannel(target, options);
  if (!channel.ok()) return channel.status();
  return std::make_unique<Client>(*std::move(channel), options);
}

Client::Client(std::shared_ptr<grpc::Channel> channel, ConnectOptions options)
    : channel_(std::move(channel)),
      options_(std::move(options)),
      reaction_(pb::Reaction::NewStub(channel_)),
      augment_(pb::Augmentation::NewStub(channel_)),
      health_(grpc::health::v1::Health::NewStub(channel_)) {}

int Client::last_attempts() { return g_last_attempts; }

void Client::Prepare(grpc::ClientContext* ctx, absl::Duration timeout) const {
  ctx->set_deadline(DeadlineAfter(timeout));
  if (!options_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + options_.token);
}

void Client::Backoff(int attempt) const {
  const RetryPolicy& r = options_.retry;
  double ms = absl::ToDoubleMilliseconds(r.initial_backoff) * std::pow(r.multiplier, attempt - 1);
  ms = std::min(ms, absl::ToDoubleMilliseconds(r.max_backoff));
  // Full jitter in [ms/2, ms], so many clients do not retry in lockstep.
  thread_local std::mt19937 rng(std::random_device{}());
  ms *= std::uniform_real_distribution<double>(0.5, 1.0)(rng);
  absl::SleepFor(absl::Milliseconds(ms));
}

absl::Status Client::Unary(const std::function<grpc::Status(grpc::ClientContext*)>& call) const {
  for (int attempt = 1;; ++attempt) {
    g_last_attempts = attempt;
    grpc::ClientContext ctx;
    Prepare(&ctx, options_.timeout);
    const grpc::Status s = call(&ctx);
    if (s.ok() || s.error_code() != grpc::StatusCode::UNAVAILABLE ||
        attempt >= options_.retry.max_attempts) {
      return FromGrpc(s);
    }
    Backoff(attempt);
  }
}

absl::StatusOr<HealthStatus> Client::Health(const std::string& service) {
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  // NOT_SERVING is an answer, not a reason to retry.
  if (auto s = Unary([&](grpc::ClientContext* c) { return health_->Check(c, req, &resp); });
      !s.ok()) {
    return s;
  }
  return resp.status();
}

absl::StatusOr<pb::ListModelsResponse> Client::ListModels() {
  pb::ListModelsResponse resp;
  if (auto s = Unary([&](grpc::ClientContext* c) { return reaction_->ListModels(c, {}, &resp); });
      !s.ok()) {
    return s;
  }
  return resp;
}

absl::StatusOr<pb::ModelDescription> Client::Describe(const std::string& name,
                                                      const std::string& version) {
  pb::DescribeModelRequest req;
  req.mutable_model()->set_name(name);
  req.mutable_model()->set_version(version);
  pb::ModelDescription resp;
  if (auto s =
          Unary([&](grpc::ClientContext* c) { return reaction_->DescribeModel(c, req, &resp); });
      !s.ok()) {
    return s;
  }
  return resp;
}

absl::StatusOr<GenerateResult> Client::Generate(const pb::ModelRef& model, const pb::Label& label,
                                                const PoseFrames& leader, const pb::Rig& rig,
                                                const std::optional<pb::Point>& follower_start) {
  pb::GenerateRequest req;
  *req.mutable_model() = model;
  *req.mutable_label() = label;
  *req.mutable_rig() = rig;
  if (follower_start) *req.mutable_follower_start() = *follower_start;
  for (int t = 0; t < leader.frames(); ++t) {
    req.add_leader()->mutable_positions()->Add(leader.frame(t), leader.frame(t) + leader.width);
  }
  pb::GenerateResponse resp;
  if (auto s = Unary([&](grpc::ClientContext* c) { return reaction_->Generate(c, req, &resp); });
      !s.ok()) {
    return s;
  }
  GenerateResult r;
  r.model_version = resp.model_version();
  r.server_seconds = resp.server_seconds();
  if (resp.follower_size() != leader.frames()) {
    return absl::InternalError(
        absl::StrCat("Generate answered ", resp.follower_size(), " frames for ", leader.frames()));
  }
  r.follower = PoseFrames(leader.frames(), leader.width);
  for (int t = 0; t < resp.follower_size(); ++t) {
    if (resp.follower(t).positions_size() != leader.width) {
      return absl::InternalError(absl::StrCat("Generate answered frame ", t, " with ",
                                              resp.follower(t).positions_size(), " values"));
    }
    std::copy(resp.follower(t).positions().begin(), resp.follower(t).positions().end(),
              r.follower.frame(t));
  }
  return r;
}

bool Resumable(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kUnknown:
    case absl::StatusCode::kInternal:
    case absl::StatusCode::kCancelled:
    case absl::StatusCode::kAborted:
      return true;
    default:
      return false;
  }
}

absl::Duration ResumeBackoff(int failures) {
  if (failures <= 1) return absl::ZeroDuration();
  return std::min(absl::Seconds(1),
                  absl::Milliseconds(5) * (int64_t{1} << std::min(failures - 2, 8)));
}

absl::StatusOr<StreamResult> Client::Stream(const StreamOptions& options,
                                            const PoseFrames& leader) {
  using Clock = std::chrono::steady_clock;
  const absl::Time deadline = absl::Now() + options.deadline;
  pb::StreamRequest first;
  pb::SessionConfig* c = first.mutable_config();
  c->mutable_model()->set_name(options.model);
  c->mutable_model()->set_version(options.version);
  *c->mutable_label() = options.label;
  c->set_fps(options.fps);
  c->set_resample(options.resample);
  c->set_client_id(options.client_id);
  *c->mutable_rig() = options.rig;
  if (options.follower_start) *c->mutable_follower_start() = *options.follower_start;
  c->set_resume_every(static_cast<uint32_t>(std::max(0, options.resume_every)));
  StreamResult result;
  const int T = leader.frames();
  // First send time per frame (a frame sent again after a resume keeps its first time, so
  // the outage counts in its latency).
  std::vector<Clock::time_point> sent_at(T);
  std::vector<bool> was_sent(T, false);
  const Clock::time_point start = Clock::now();
  int64_t next_new = 0;  // answers with seq < next_new are in result.frames
  Clock::time_point last_new = start;
  pb::ResumePoint point;  // the last one received
  bool have_point = false;
  int failed_attempts = 0;
  bool seam_pending = false, started_once = false;
  for (;;) {
    grpc::ClientContext ctx;
    Prepare(&ctx, std::max(absl::ZeroDuration(), deadline - absl::Now()));
    auto rw = reaction_->StreamReaction(&ctx);
    pb::StreamRequest hello = first;
    int from = 0;
    if (have_point) {  // resume: the token holds the settings
      pb::SessionConfig* r = hello.mutable_config();
      r->Clear();
      r->mutable_model()->set_name(options.model);
      r->set_resume(point.token());
      r->set_resume_every(first.config().resume_every());
      r->set_client_id(options.client_id);
      from = static_cast<int>(point.seq()) + 1;
    }
    absl::Mutex mu;
    std::thread sender([&] {
      if (!rw->Write(hello)) return;
      pb::StreamRequest r;
      pb::LeaderFrame* f = r.mutable_frame();
      f->mutable_pose()->mutable_positions()->Resize(leader.width, 0.f);
      for (int t = from; t < T; ++t) {
        if (options.realtime) {
          std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>(
                                                    1e6 * t / std::max(1e-3, options.fps))));
        }
        f->set_seq(t);
        f->set_timestamp(t / options.fps);
        std::copy(leader.frame(t), leader.frame(t) + leader.width,
                  f->mutable_pose()->mutable_positions()->mutable_data());
        {
          absl::MutexLock lock(&mu);
          if (!was_sent[t]) sent_at[t] = Clock::now();
        }
        if (!rw->Write(r)) return;
        absl::MutexLock lock(&mu);
        if (was_sent[t]) {
          ++result.resent;
        } else {
          was_sent[t] = true;
          result.sent = t + 1;
        }
      }
      rw->WritesDone();
    });
    pb::StreamResponse resp;
    bool started = false;
    while (rw->Read(&resp)) {
      const Clock::time_point now = Clock::now();
      if (resp.has_started()) {
        // The session's first start (an attempt that failed before it does not count).
        if (!started_once) result.started = resp.started();
        started = started_once = true;
        failed_attempts = 0;
        continue;
      }
      if (resp.has_resume_point()) {
        point.Swap(resp.mutable_resume_point());
        have_point = true;
        result.token_bytes = point.token().size();
        continue;
      }
      if (!resp.has_frame()) continue;
      const pb::FollowerFrame& f = resp.frame();
      if (static_cast<int64_t>(f.seq()) < next_new) continue;  // answered before a resume
      if (f.seq() < static_cast<uint64_t>(T)) {
        absl::MutexLock lock(&mu);
        result.end_to_end_seconds.push_back(
            std::chrono::duration<double>(now - sent_at[f.seq()]).count());
      }
      if (seam_pending) {  // the first new answer after a resume
        result.seams.push_back(f.seq());
        seam_pending = false;
      }
      if (!result.frames.empty()) {
        result.longest_gap_seconds = std::max(
            result.longest_gap_seconds, std::chrono::duration<double>(now - last_new).count());
      }
      last_new = now;
      next_new = static_cast<int64_t>(f.seq()) + 1;
      result.server_seconds.push_back(f.server_latency_seconds());
      result.dropped = f.dropped_total();
      result.frames.push_back(f);
    }
    sender.join();
    const absl::Status status = FromGrpc(rw->Finish());
    if (status.ok()) return result;
    // Resume what a server's drain, death or unreachability broke, while time is left.
    if (options.resume_every <= 0 || !Resumable(status.code()) ||
        result.resumes >= options.max_resumes || absl::Now() >= deadline) {
      return status;
    }
    ++result.resumes;
    seam_pending = true;
    if (!started) absl::SleepFor(ResumeBackoff(++failed_attempts));
  }
}

absl::StatusOr<pb::GenerateAugmentedSetResponse> Client::Submit(
    const pb::GenerateAugmentedSetRequest& request) {
  pb::GenerateAugmentedSetResponse resp;
  if (auto s = Unary([&](grpc::ClientContext* c) {
        return augment_->GenerateAugmentedSet(c, request, &resp);
      });
      !s.ok()) {
    return s;
  }
  return resp;
}

absl::StatusOr<pb::Job> Client::GetJob(const std::string& id) {
  pb::GetJobRequest req;
  req.set_id(id);
  pb::Job job;
  if (auto s = Unary([&](grpc::ClientContext* c) { return augment_->GetJob(c, req, &job); });
      !s.ok()) {
    return s;
  }
  return job;
}

absl::StatusOr<pb::ListJobsResponse> Client::ListJobs(const pb::ListJobsRequest& request) {
  pb::ListJobsResponse resp;
  if (auto s = Unary([&](grpc::ClientContext* c) { return augment_->ListJobs(c, request, &resp); });
      !s.ok()) {
    return s;
  }
  return resp;
}

absl::StatusOr<pb::Job> Client::CancelJob(const std::string& id) {
  pb::CancelJobRequest req;
  req.set_id(id);
  pb::Job job;
  if (auto s = Unary([&](grpc::ClientContext* c) { return augment_->CancelJob(c, req, &job); });
      !s.ok()) {
    return s;
  }
  return job;
}

namespace {
bool Finished(pb::JobState s) {
  return s == pb::JOB_STATE_SUCCEEDED || s == pb::JOB_STATE_FAILED || s == pb::JOB_STATE_CANCELLED;
}
}  // namespace

absl::StatusOr<pb::Job> Client::WatchJob(const std::string& id,
                                         const std::function<void(const pb::Job&)>& on_update,
                                         absl::Duration deadline) {
  const absl::Time end = absl::Now() + deadline;
  pb::WatchJobRequest req;
  req.set_id(id);
  pb::Job last;
  bool have = false;
  for (int attempt = 1;; ++attempt) {
    g_last_attempts = attempt;
    grpc::ClientContext ctx;
    Prepare(&ctx, std::max(end - absl::Now(), absl::Milliseconds(1)));
    auto reader = augment_->WatchJob(&ctx, req);
    pb::Job job;
    bool progressed = false;
    while (reader->Read(&job)) {
      last = job;
      have = true;
      progressed = true;
      on_update(job);
    }
    const grpc::Status s = reader->Finish();
    if (s.ok()) {
      if (!have) return absl::InternalError("WatchJob ended without a job");
      if (!Finished(last.state())) {
        return absl::InternalError("WatchJob ended before the job finished");
      }
      return last;
    }
    if (s.error_code() != grpc::StatusCode::UNAVAILABLE || absl::Now() >= end ||
        (!progressed && attempt >= options_.retry.max_attempts)) {
      return FromGrpc(s);
    }
    if (progressed) attempt = 0;  // the stream worked for a while: a fresh retry budget
    Backoff(std::max(attempt, 1));
  }
}

absl::Status Client::ReadResults(
    const std::string& id, int64_t offset,
    const std::function<absl::Status(const pb::AugmentedSample&)>& on_sample,
    absl::Duration deadline) {
  const absl::Time end = absl::Now() + deadline;
  int64_t next = offset;
  for (int attempt = 1;; ++attempt) {
    g_last_attempts = attempt;
    grpc::ClientContext ctx;
    Prepare(&ctx, std::max(end - absl::Now(), absl::Milliseconds(1)));
    pb::ReadResultsRequest req;
    req.set_id(id);
    req.set_offset(next);
    auto reader = augment_->ReadResults(&ctx, req);
    pb::AugmentedSample sample;
    bool progressed = false;
    while (reader->Read(&sample)) {
      if (sample.index() != next) {
        ctx.TryCancel();
        reader->Finish();
        return absl::InternalError(
            absl::StrCat("ReadResults: sample ", sample.index(), " where ", next, " was due"));
      }
      if (absl::Status s = on_sample(sample); !s.ok()) {
        ctx.TryCancel();
        reader->Finish();
        return s;
      }
      ++next;
      progressed = true;
    }
    const grpc::Status s = reader->Finish();
    if (s.ok()) return absl::OkStatus();
    if (s.error_code() != grpc::StatusCode::UNAVAILABLE || absl::Now() >= end ||
        (!progressed && attempt >= options_.retry.max_attempts)) {
      return FromGrpc(s);
    }
    if (progressed) attempt = 0;
    Backoff(std::max(attempt, 1));
  }
}

}  // namespace mixmatch::client
