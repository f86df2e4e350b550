#include "server/server.h"

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <map>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/notification.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "model/util/file.h"
#include "model/util/sha256.h"
#include "prometheus/exposer.h"
#include "server/callback_threads.h"
#include "server/convention_proto.h"
#include "server/coordinates.h"
#include "server/jobs/augment_service.h"
#include "server/jobs/job_spec.h"
#include "server/live_page.h"
#include "server/metrics.h"
#include "server/requests.h"
#include "server/rpc_counter.h"
#include "server/session.h"
#include "server/step_batcher.h"
#include "server/work_queue.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server {
namespace {

namespace pb = ::mixmatch::v1;

constexpr char kReactionService[] = "mixmatch.v1.Reaction";
constexpr char kAdminService[] = "mixmatch.v1.Admin";

// Equality in time that depends on the lengths only (not on the first differing byte).
bool ConstantTimeEquals(absl::string_view a, absl::string_view b) {
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

// Hands free heap memory back to the system once there is much of it. gRPC receives a message
// whole before its size check refuses it, and glibc keeps the freed pages of such a burst in
// its (fragmented) heap for good: ten refused 100 MiB messages left the server 140 MB larger.
// mallinfo2 is cheap (it sums the free lists); malloc_trim only runs after such a burst, not in
// the steady state, where little is free.
void TrimFreeHeap() {
  constexpr size_t kTrimAboveBytes = 16 << 20;
  if (mallinfo2().fordblks > kTrimAboveBytes) malloc_trim(0);
}

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// absl and gRPC status codes share the google.rpc.Code numbering.
grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

std::string CodeName(grpc::StatusCode code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

void FillDescription(const LoadedModel& m, const VersionMap& versions,
                     const VersionLoadStatus& load, pb::ModelDescription* d) {
  d->set_checkpoint_sha256(m.checkpoint_sha256);
  d->set_load_ok(load.ok);
  d->set_last_load_error(load.error);
  d->set_last_load_attempt_unix_ms(load.attempt_unix_ms);
  d->set_name(m.name);
  d->set_version(m.version);
  for (const auto& [v, unused] : versions) d->add_versions(v);
  d->set_is_default(!versions.empty() && versions.rbegin()->first == m.version);
  d->set_variant(m.online() ? pb::VARIANT_ONLINE : pb::VARIANT_OFFLINE);
  pb::Skeleton* sk = d->mutable_skeleton();
  sk->set_name(m.skeleton->name());
  for (const std::string& n : m.skeleton->joint_names()) sk->add_joint_names(n);
  for (int p : m.skeleton->parents()) sk->add_parents(p);
  const auto& parts = m.config.generator.parts;
  for (size_t k = 0; k < parts.size(); ++k) {
    pb::BodyPart* part = sk->add_parts();
    part->set_name(k < m.skeleton->parts().size() ? m.skeleton->parts()[k].name
                                                  : absl::StrCat("part", k));
    for (int j : parts[k]) part->add_joints(j);
  }
  for (const std::string& c : m.class_names) d->add_class_names(c);
  d->set_native_fps(m.native_fps);
  d->set_window(m.config.generator.window);
  d->set_lookahead(m.config.generator.lookahead);
  d->set_units(m.units == Units::kSbuRaw ? "sbu_raw" : "metres");
  d->set_card(m.card);
  d->set_checkpoint(m.checkpoint);
  d->set_loaded_unix_ms(m.loaded_unix_ms);
  d->set_streamable(m.streamable());
  // Exact bones need metric units (TrainConfig::Validate), so rest_bones are metres.
  for (float v : m.config.generator.rest_bones) d->add_rest_bone_lengths(v);
}

}  // namespace

class StreamReactor;

// ---------------------------------------------------------------------------------------------

class ReactionServer::Impl {
 public:
  explicit Impl(const ServerOptions& o) : options(o), registry(o.models_dir) {}

  absl::StatusOr<std::vector<LoadResult>> Reload();
  void SetHealth(bool serving);
  // OK without tokens; else the call's "authorization: Bearer TOKEN" must name a known token
  // (an admin one when `admin`).
  absl::Status Authorize(const grpc::ServerContextBase* ctx, bool admin) const;
  // Authorize, and the caller it found: the token's identity (without tokens: the anonymous
  // admin).
  absl::StatusOr<jobs::Caller> Identify(const grpc::ServerContextBase* ctx, bool admin) const;
  // Without tokens: the anonymous admin; else `presented` must be a known token (an admin one
  // when `admin`).
  absl::StatusOr<jobs::Caller> CheckToken(absl::string_view presented, bool admin) const;
  void ReapIdle();

  // Session tracking (cap, idle timeout, drain).
  bool AddSession(uint64_t id, const std::shared_ptr<StreamReactor>& r) ABSL_LOCKS_EXCLUDED(mu);
  void RemoveSession(uint64_t id) ABSL_LOCKS_EXCLUDED(mu);
  int NumSessions() const ABSL_LOCKS_EXCLUDED(mu);
  // The sessions still alive (the reaper's and the drain's snapshot).
  std::vector<std::shared_ptr<StreamReactor>> LiveSessionsLocked() const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu);

  const ServerOptions options;
  Metrics metrics;
  ModelRegistry registry;
  std::unique_ptr<WorkQueue> work;
  std::unique_ptr<StepBatcher> batcher;
  std::unique_ptr<jobs::JobSystem> jobs;  // outlives grpc_server (its service is registered)
  std::unique_ptr<grpc::Server> grpc_server;
  std::unique_ptr<prometheus::Exposer> exposer;
  std::unique_ptr<LivePage> live;  // before grpc_server goes: its calls are this server's
  std::unique_ptr<grpc::Service> reaction_service, admin_service;
  // Bearer tokens; re-read from options.tokens_file on every Reload (a file that fails to
  // parse keeps the previous tokens). Empty = no authentication.
  struct Token {
    std::string secret;
    bool admin = false;
    std::string identity;  // name=NAME, else "token-" and 12 hex digits of its SHA-256
  };
  using Tokens = std::vector<Token>;
  std::shared_ptr<const Tokens> TokensSnapshot() const ABSL_LOCKS_EXCLUDED(tokens_mu);
  void ReloadTokens() ABSL_LOCKS_EXCLUDED(tokens_mu);
  mutable absl::Mutex tokens_mu;
  std::shared_ptr<const Tokens> tokens ABSL_GUARDED_BY(tokens_mu);
  int port = 0, metrics_port = -1, web_port = -1;
  std::atomic<bool> draining{false};
  std::atomic<uint64_t> next_session{1};
  std::atomic<int> generate_queued{0};  // Generate calls submitted and not yet started
  absl::Notification first_load_done, shutdown_done;
  std::thread loader, reaper;
  std::unique_ptr<CallbackThreadParking> parking;  // after grpc_server: destroyed before it

  mutable absl::Mutex mu;
  std::map<uint64_t, std::weak_ptr<StreamReactor>> sessions ABSL_GUARDED_BY(mu);
  bool stop_reaper ABSL_GUARDED_BY(mu) = false;
  bool shutdown_started ABSL_GUARDED_BY(mu) = false;
};

// ---------------------------------------------------------------------------------------------
// One StreamReaction call. Owned by a shared_ptr: gRPC's reference (self_, dropped in OnDone)
// and the batcher's while the stream is queued or stepping. Everything mutable is guarded by
// mu_; gRPC operations are started under mu_ (reactions never run inline in gRPC's callback
// API, as in its route_guide example) and never after Finish.
//
// Its lifecycle is `Phase`; beside it run independent flags: one read and one write at most in
// flight, in_batcher_ while the batcher holds the stream (queued or stepping), point_due_ /
// final_point_requested_ for resume points.
//
//   kConfiguring --valid config---------------------------> kStreaming
//   kConfiguring --client closes---------------------------> kFinished (OK)
//   kStreaming   --client closes---------------------------> kFlushing (lookahead frames queued)
//   kFlushing    --the flush stepped, every frame answered--> kEnding (OK)
//   kStreaming   --final resume point queued (drain)-------> kEnding (UNAVAILABLE)
//   kEnding      --answer queue written--------------------> kFinished (end_status_)
//   any          --error, cancel, idle, drain deadline-----> kFinished (that status)
// Reads are posted only in kConfiguring and kStreaming; Finish is called exactly once, on the
// way into kFinished.

class StreamReactor final : public grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse>,
                            public StepClient,
                            public std::enable_shared_from_this<StreamReactor> {
 public:
  StreamReactor(ReactionServer::Impl* impl, grpc::CallbackServerContext* ctx)
      : impl_(impl), ctx_(ctx), id_(impl->next_session++), start_ns_(NowNs()) {
    last_activity_ns_ = start_ns_;
  }

  void Begin() {
    self_ = shared_from_this();
    absl::MutexLock lock(&mu_);
    if (impl_->draining) {
      return FinishLocked(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is draining"));
    }
    if (auto s = impl_->Authorize(ctx_, false); !s.ok()) return FinishLocked(ToGrpc(s));
    if (!impl_->registry.loaded()) {
      return FinishLocked(grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading"));
    }
    if (!impl_->AddSession(id_, self_)) {
      return FinishLocked(
          grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                       absl::StrCat("sessions: the server's limit of ", impl_->options.max_sessions,
                                    " concurrent streams is reached (--max-sessions)")));
    }
    registered_ = true;
    impl_->metrics.active_sessions().Increment();
    read_in_flight_ = true;
    StartRead(&req_);
  }

  // Finishes the stream when it has been idle longer than the timeout.
  void Expire(int64_t now_ns) {
    const int64_t idle = absl::ToInt64Nanoseconds(impl_->options.idle_timeout);
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished || now_ns - last_activity_ns_ <= idle) return;
    FinishLocked(grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat("session idle for more than ",
                     absl::FormatDuration(impl_->options.idle_timeout), " (--idle-timeout)")));
  }

  // Ends the stream now with `status` (the drain's deadline); no-op once finished.
  void Cut(const grpc::Status& status) {
    absl::MutexLock lock(&mu_);
    FinishLocked(status);
  }

  // The drain's start: a stream that asked for resume points gets a final one (as soon as no
  // step of it is in flight) and then ends with UNAVAILABLE; one without a frame yet ends at
  // once. Returns false for a stream that did not ask (it runs on to the drain's deadline).
  bool EndWithResumePoint() {
    absl::MutexLock lock(&mu_);
    if (phase_ != Phase::kStreaming || resume_every_ == 0) return false;
    if (session_->frames_in() == 0) {
      FinishLocked(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                "server is draining: start the stream again on another server"));
      return true;
    }
    final_point_requested_ = true;
    MaybeResumePointLocked();
    MaybeWriteLocked();
    return true;
  }

  // gRPC reactions ------------------------------------------------------------------------

  void OnReadDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    read_in_flight_ = false;
    // kEnding after a final resume point: a frame still read is the client's to send again.
    if (phase_ == Phase::kFinished || phase_ == Phase::kEnding) return;
    last_activity_ns_ = NowNs();
    if (!ok) {  // the client closed its side (or went away)
      if (ctx_->IsCancelled()) {
        return FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled"));
      }
      if (phase_ == Phase::kConfiguring) return FinishLocked(grpc::Status::OK);
      phase_ = Phase::kFlushing;
      SubmitLocked();
      return;
    }
    absl::Status s;
    std::vector<Tick> ticks;
    std::vector<Answer> answers;
    switch (req_.kind_case()) {
      case pb::StreamRequest::kConfig:
        s = ConfigureLocked(req_.config());
        break;
      case pb::StreamRequest::kFrame: {
        impl_->metrics.frames_in().Increment();
        if (phase_ == Phase::kConfiguring) {
          s = absl::FailedPreconditionError(
              "frame: received before the session config (send StreamRequest.config first)");
          break;
        }
        const pb::LeaderFrame& f = req_.frame();
        nn::Mat label;
        if (f.has_label()) {
          auto l = LabelFromProto(f.label(), session_->model(), "frame.label");
          if (!l.ok()) {
            s = l.status();
            break;
          }
          label = *std::move(l);
        }
        const auto& pos = f.pose().positions();
        s = session_->AddFrame(f.seq(), f.timestamp(), absl::MakeConstSpan(pos.data(), pos.size()),
                               f.has_label() ? &label : nullptr, last_activity_ns_, &ticks,
                               &answers);
        if (s.ok() && resume_every_ > 0 && session_->frames_in() % resume_every_ == 0) {
          point_due_ = true;  // one point for the frames up to the next quiescent moment
        }
        break;
      }
      default:
        s = absl::InvalidArgumentError("StreamRequest: set one of config or frame");
    }
    if (!s.ok()) return FinishLocked(ToGrpc(s));
    for (Tick& t : ticks) ticks_.push_back(std::move(t));
    if (!ticks_.empty()) SubmitLocked();
    for (Answer& a : answers) EnqueueAnswerLocked(std::move(a));
    MaybeResumePointLocked();
    // Write before the next read: gRPC 1.51 answers a read posted while the window of the
    // message just read is unannounced with a WINDOW_UPDATE in a system call of its own; a
    // write first carries that update (one sendmsg per frame instead of two).
    MaybeWriteLocked();
    MaybeReadLocked();
  }

  void OnWriteDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    write_in_flight_ = false;
    if (phase_ == Phase::kFinished) return;
    if (!ok) return FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "write failed"));
    last_activity_ns_ = NowNs();
    if (writing_.has_frame()) {
      impl_->metrics.frames_out().Increment();
      ++frames_out_;
    }
    MaybeWriteLocked();
    MaybeEndLocked();
  }

  void OnCancel() override {
    absl::MutexLock lock(&mu_);
    FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"));
  }

  // Runs once, after Finish; frees the call. May run before the batcher lets go of us.
  void OnDone() override {
    const double seconds = (NowNs() - start_ns_) * 1e-9;
    impl_->metrics.RpcDone("StreamReaction", CodeName(final_code_), seconds);
    if (registered_) {
      impl_->metrics.active_sessions().Decrement();
      impl_->RemoveSession(id_);
      spdlog::info(
          "session end id=s{} model={}/{} frames_in={} frames_out={} dropped={} status={} "
          "seconds={:.3f}",
          id_, model_name_, model_version_, frames_in_, frames_out_, dropped_,
          CodeName(final_code_), seconds);
    }
    std::shared_ptr<StreamReactor> keep = std::move(self_);
  }

  // StepClient (batcher worker threads) ---------------------------------------------------

  const gan::GeneratorStepper& stepper() const override { return *stepper_; }

  bool TakeStep(float* frame, gan::GeneratorState** state, bool* flush) override {
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished) {
      in_batcher_ = false;
      ticks_.clear();
      return false;
    }
    if (!ticks_.empty()) {
      Tick& t = ticks_.front();
      std::copy(t.frame.begin(), t.frame.end(), frame);
      session_->state()->label = std::move(t.label);
      ticks_.pop_front();
      *state = session_->state();
      *flush = false;
      return true;
    }
    if (phase_ == Phase::kFlushing && !flush_taken_) {
      flush_taken_ = true;
      *state = session_->state();
      *flush = true;
      return true;
    }
    in_batcher_ = false;
    return false;
  }

  bool StepDone(const absl::Status& status, const std::vector<const float*>& followers,
                bool flush) override {
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished) {
      in_batcher_ = false;
      return false;
    }
    if (!status.ok()) {
      spdlog::error("session id=s{}: model step failed: {}", id_, status.ToString());
      in_batcher_ = false;
      FinishLocked(grpc::Status(grpc::StatusCode::INTERNAL,
                                absl::StrCat("model step failed: ", status.message())));
      return false;
    }
    std::vector<Answer> answers;
    for (const float* f : followers) session_->OnFollower(f, &answers);
    if (flush) {
      session_->Finish(NowNs(), &answers);
      phase_ = Phase::kEnding;  // end_status_ is OK
    }
    for (Answer& a : answers) EnqueueAnswerLocked(std::move(a));
    MaybeWriteLocked();
    MaybeReadLocked();
    MaybeEndLocked();
    const bool more = phase_ != Phase::kFinished &&
                      (!ticks_.empty() || (phase_ == Phase::kFlushing && !flush_taken_));
    if (!more) {
      in_batcher_ = false;
      MaybeResumePointLocked();
      MaybeWriteLocked();
    }
    return more;
  }

 private:
  absl::Status ConfigureLocked(const pb::SessionConfig& c) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (phase_ != Phase::kConfiguring) {
      return absl::FailedPreconditionError("config: sent twice (only the first message)");
    }
    if (c.model().name().empty()) return absl::InvalidArgumentError("config.model.name: empty");
    if (impl_->draining) return absl::UnavailableError("server is draining");
    if (c.resume_every() > kMaxResumeEvery) {
      return absl::InvalidArgumentError(absl::StrCat("config.resume_every: ", c.resume_every(),
                                                     " (at most ", kMaxResumeEvery, ")"));
    }
    if (!c.resume().empty()) {
      auto session = ResumeSession(impl_->registry, c, NowNs());
      if (!session.ok()) return session.status();
      session_ = *std::move(session);
      impl_->metrics.sessions_resumed().Increment();
    } else {
      auto model = impl_->registry.Find(c.model().name(), c.model().version());
      if (!model.ok()) {
        return absl::Status(model.status().code(),
                            absl::StrCat("config.", model.status().message()));
      }
      SessionDefaults defaults;
      defaults.label_blend_frames = impl_->options.label_blend_frames;
      defaults.forecast_gain = impl_->options.forecast_gain;
      defaults.max_coordinate = impl_->options.max_coordinate;
      if (impl_->options.spread_tick_phase) defaults.tick_phase = SpreadTickPhase(id_);
      auto session = SessionFromConfig(c, *model, defaults);
      if (!session.ok()) return session.status();
      session_ = *std::move(session);
    }
    resume_every_ = c.resume_every();
    phase_ = Phase::kStreaming;
    stepper_ = session_->model().stepper.get();
    impl_->batcher->Attach();  // the batcher waits for attached sessions only
    attached_ = true;
    model_name_ = session_->model().name;
    model_version_ = session_->model().version;
    pb::StreamResponse r;
    pb::SessionStarted* st = r.mutable_started();
    st->set_session_id(absl::StrCat("s", id_));
    st->set_model_name(model_name_);
    st->set_model_version(model_version_);
    st->set_native_fps(session_->model().native_fps);
    st->set_lookahead(session_->model().config.generator.lookahead);
    for (const std::string& n : session_->model().class_names) st->add_class_names(n);
    st->set_resampling(!session_->direct());
    if (!c.resume().empty()) {
      st->set_resumed(true);
      st->set_resumed_after_seq(session_->last_seq());
    }
    outq_.push_back(std::move(r));
    spdlog::info(
        "session start id=s{} client=\"{}\" peer={} model={}/{} fps={} resampling={}{}", id_,
        c.client_id(), ctx_->peer(), model_name_, model_version_, session_->client_fps(),
        !session_->direct(),
        c.resume().empty() ? "" : absl::StrCat(" resumed_after_seq=", session_->last_seq()));
    return absl::OkStatus();
  }

  void SubmitLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (in_batcher_) return;
    in_batcher_ = true;
    impl_->batcher->Submit(shared_from_this());
  }

  void EnqueueAnswerLocked(Answer a) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    // Policy: at most stream_queue answers wait; when full, the oldest answer is dropped
    // (a late pose is worth less than a fresh one), counted and reported in later frames.
    while (static_cast<int>(outq_.size()) >= std::max(1, impl_->options.stream_queue)) {
      auto it = std::find_if(outq_.begin(), outq_.end(),
                             [](const pb::StreamResponse& r) { return r.has_frame(); });
      if (it == outq_.end()) break;
      outq_.erase(it);
      ++dropped_;
      impl_->metrics.frames_dropped().Increment();
    }
    pb::StreamResponse r;
    pb::FollowerFrame* f = r.mutable_frame();
    f->set_seq(a.seq);
    f->set_timestamp(a.timestamp);
    f->mutable_pose()->mutable_positions()->Add(a.pose.begin(), a.pose.end());
    const double latency = (NowNs() - a.arrival_ns) * 1e-9;
    f->set_server_latency_seconds(latency);
    impl_->metrics.frame_latency().Observe(latency);
    f->set_dropped_total(dropped_);
    f->set_extrapolated(a.extrapolated);
    outq_.push_back(std::move(r));
  }

  // Queues a ResumePoint when one is due (or the drain's final one was asked for) and no tick
  // of this stream waits or steps: the snapshot is then the whole session. After the final
  // point the stream reads no more and ends with UNAVAILABLE once its queue is written.
  void MaybeResumePointLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (phase_ != Phase::kStreaming) return;
    if (!point_due_ && !final_point_requested_) return;
    if (in_batcher_ || !ticks_.empty() || session_->frames_in() == 0) return;
    internal::SessionSnapshot snap;
    session_->Snapshot(&snap);
    pb::StreamResponse r;
    pb::ResumePoint* p = r.mutable_resume_point();
    snap.SerializeToString(p->mutable_token());
    p->set_seq(session_->last_seq());
    point_due_ = false;
    impl_->metrics.resume_points().Increment();
    if (final_point_requested_) {
      p->set_final(true);
      phase_ = Phase::kEnding;
      end_status_ = grpc::Status(
          grpc::StatusCode::UNAVAILABLE,
          "server is draining: resume the stream on another server from its final ResumePoint");
    }
    // The answer queue's policy drops frames only; a newer point supersedes one still queued,
    // so a client that does not read holds at most one token here.
    outq_.erase(std::remove_if(outq_.begin(), outq_.end(),
                               [](const pb::StreamResponse& q) { return q.has_resume_point(); }),
                outq_.end());
    outq_.push_back(std::move(r));
  }

  void MaybeReadLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if ((phase_ != Phase::kConfiguring && phase_ != Phase::kStreaming) || read_in_flight_) return;
    // Backpressure: stop reading while too many ticks wait for the model; HTTP/2 flow control
    // then slows the client down.
    if (static_cast<int>(ticks_.size()) >= std::max(1, impl_->options.max_pending_ticks)) return;
    read_in_flight_ = true;
    StartRead(&req_);
  }

  void MaybeWriteLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (phase_ == Phase::kFinished || write_in_flight_ || outq_.empty()) return;
    writing_ = std::move(outq_.front());
    outq_.pop_front();
    write_in_flight_ = true;
    StartWrite(&writing_);
  }

  void MaybeEndLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (phase_ == Phase::kEnding && outq_.empty() && !write_in_flight_) FinishLocked(end_status_);
  }

  void FinishLocked(const grpc::Status& status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (phase_ == Phase::kFinished) return;
    phase_ = Phase::kFinished;
    if (attached_) {
      attached_ = false;
      impl_->batcher->Detach();
    }
    final_code_ = status.error_code();
    ticks_.clear();
    outq_.clear();
    frames_in_ = session_ != nullptr ? session_->frames_in() : 0;
    if (!status.ok() && status.error_code() != grpc::StatusCode::CANCELLED) {
      spdlog::warn("session id=s{} ends: {} {}", id_, CodeName(status.error_code()),
                   status.error_message());
    }
    Finish(status);
  }

  ReactionServer::Impl* const impl_;
  grpc::CallbackServerContext* const ctx_;
  const uint64_t id_;
  const int64_t start_ns_;
  std::shared_ptr<StreamReactor> self_;  // gRPC's reference, dropped in OnDone
  bool registered_ = false;              // set in Begin before any reaction can run

  // Written before Finish, read in OnDone (which gRPC runs after Finish).
  grpc::StatusCode final_code_ = grpc::StatusCode::OK;
  std::string model_name_, model_version_;
  int64_t frames_in_ = 0;
  std::atomic<int64_t> frames_out_{0};
  std::atomic<uint64_t> dropped_{0};
  const gan::GeneratorStepper* stepper_ = nullptr;  // set with session_, before any Submit

  absl::Mutex mu_;
  pb::StreamRequest req_;       // the read buffer (one read in flight)
  pb::StreamResponse writing_;  // the write buffer (one write in flight)
  std::unique_ptr<ReactionSession> session_ ABSL_GUARDED_BY(mu_);
  std::deque<Tick> ticks_ ABSL_GUARDED_BY(mu_);
  std::deque<pb::StreamResponse> outq_ ABSL_GUARDED_BY(mu_);
  int64_t last_activity_ns_ ABSL_GUARDED_BY(mu_) = 0;
  bool in_batcher_ ABSL_GUARDED_BY(mu_) = false;
  bool attached_ ABSL_GUARDED_BY(mu_) = false;  // counted by the batcher (Attach)
  bool read_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool write_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  enum class Phase { kConfiguring, kStreaming, kFlushing, kEnding, kFinished };
  Phase phase_ ABSL_GUARDED_BY(mu_) = Phase::kConfiguring;  // see the class comment
  bool flush_taken_ ABSL_GUARDED_BY(mu_) = false;           // kFlushing: the batcher has the flush
  grpc::Status end_status_ ABSL_GUARDED_BY(mu_);            // kEnding: how the stream ends (OK)
  // Resume points (SessionConfig.resume_every; 0 = none).
  uint32_t resume_every_ ABSL_GUARDED_BY(mu_) = 0;
  bool point_due_ ABSL_GUARDED_BY(mu_) = false;
  bool final_point_requested_ ABSL_GUARDED_BY(mu_) = false;  // the drain began
};

// ---------------------------------------------------------------------------------------------

class ReactionServiceImpl final : public pb::Reaction::CallbackService {
 public:
  explicit ReactionServiceImpl(ReactionServer::Impl* impl) : impl_(impl) {}

  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* ctx,
                                       const pb::ListModelsRequest* /*req*/,
                                       pb::ListModelsResponse* resp) override {
    const int64_t start = NowNs();
    grpc::Status status = ToGrpc(impl_->Authorize(ctx, false));
    if (!status.ok()) {
    } else if (!impl_->registry.loaded()) {
      status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading");
    } else {
      const auto set = impl_->registry.Snapshot();
      for (const auto& [name, versions] : *set) {
        for (const auto& [v, m] : versions) {
          FillDescription(*m, versions, impl_->registry.LoadStatus(name, v), resp->add_models());
        }
      }
    }
    return Done(ctx, "ListModels", start, status);
  }

  grpc::ServerUnaryReactor* DescribeModel(grpc::CallbackServerContext* ctx,
                                          const pb::DescribeModelRequest* req,
                                          pb::ModelDescription* resp) override {
    const int64_t start = NowNs();
    grpc::Status status = ToGrpc(impl_->Authorize(ctx, false));
    if (!status.ok()) {
    } else if (!impl_->registry.loaded()) {
      status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading");
    } else if (req->model().name().empty()) {
      status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "model.name: empty");
    } else {
      auto m = impl_->registry.Find(req->model().name(), req->model().version());
      if (!m.ok()) {
        status = ToGrpc(m.status());
      } else {
        const auto set = impl_->registry.Snapshot();
        auto it = set->find((*m)->name);
        FillDescription(**m, it == set->end() ? VersionMap() : it->second,
                        impl_->registry.LoadStatus((*m)->name, (*m)->version), resp);
      }
    }
    return Done(ctx, "DescribeModel", start, status);
  }

  grpc::ServerUnaryReactor* Generate(grpc::CallbackServerContext* ctx,
                                     const pb::GenerateRequest* req,
                                     pb::GenerateResponse* resp) override {
    const int64_t start = NowNs();
    if (auto s = impl_->Authorize(ctx, false); !s.ok()) {
      return Done(ctx, "Generate", start, ToGrpc(s));
    }
    if (impl_->draining) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is draining"));
    }
    if (!impl_->registry.loaded()) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading"));
    }
    if (req->model().name().empty()) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "model.name: empty"));
    }
    auto m = impl_->registry.Find(req->model().name(), req->model().version());
    if (!m.ok()) return Done(ctx, "Generate", start, ToGrpc(m.status()));
    // Bounded: beyond --max-generate-queue waiting calls the server answers at once instead
    // of building a backlog that its clients have long given up on.
    if (impl_->generate_queued.fetch_add(1) >= impl_->options.max_generate_queue) {
      impl_->generate_queued.fetch_sub(1);
      impl_->metrics.generate_rejected().Increment();
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                               absl::StrCat("Generate: ", impl_->options.max_generate_queue,
                                            " calls are already waiting (--max-generate-queue); "
                                            "retry later")));
    }
    impl_->metrics.generate_queued().Increment();
    grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
    auto finish = [this, reactor, resp, start](const grpc::Status& gs) {
      resp->set_server_seconds((NowNs() - start) * 1e-9);
      impl_->metrics.RpcDone("Generate", CodeName(gs.error_code()), (NowNs() - start) * 1e-9);
      reactor->Finish(gs);
    };
    auto dequeued = [this] {
      impl_->generate_queued.fetch_sub(1);
      impl_->metrics.generate_queued().Decrement();
    };
    // Inference runs on the work queue, never in the reaction.
    impl_->work->Submit(
        [ctx, req, resp, finish, dequeued, options = &impl_->options, model = *m] {
          dequeued();
          // A call its client abandoned while it waited is not run (the work would be lost).
          if (ctx->IsCancelled()) {
            return finish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled while queued"));
          }
          if (ctx->deadline() <= std::chrono::system_clock::now()) {
            return finish(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                                       "the deadline passed while the call was queued"));
          }
          if (options->before_generate) options->before_generate();
          finish(ToGrpc(RunGenerate(
              *model, *req, GenerateLimits{options->max_generate_frames, options->max_coordinate},
              resp, [ctx] { return ctx->IsCancelled(); })));
        },
        [finish, dequeued] {
          dequeued();
          finish(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                              "server is shutting down: the Generate call was still queued"));
        });
    return reactor;
  }

  grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse>* StreamReaction(
      grpc::CallbackServerContext* ctx) override {
    auto r = std::make_shared<StreamReactor>(impl_, ctx);
    r->Begin();
    return r.get();
  }

 private:
  grpc::ServerUnaryReactor* Done(grpc::CallbackServerContext* ctx, const char* method,
                                 int64_t start, const grpc::Status& status) {
    impl_->metrics.RpcDone(method, CodeName(status.error_code()), (NowNs() - start) * 1e-9);
    grpc::ServerUnaryReactor* r = ctx->DefaultReactor();
    r->Finish(status);
    return r;
  }

  ReactionServer::Impl* const impl_;
};

class AdminServiceImpl final : public pb::Admin::CallbackService {
 public:
  explicit AdminServiceImpl(ReactionServer::Impl* impl) : impl_(impl) {}

  grpc::ServerUnaryReactor* ReloadModels(grpc::CallbackServerContext* ctx,
                                         const pb::ReloadModelsRequest* /*req*/,
                                         pb::ReloadModelsResponse* resp) override {
    const int64_t start = NowNs();
    grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
    if (auto s = impl_->Authorize(ctx, /*admin=*/true); !s.ok()) {
      impl_->metrics.RpcDone("ReloadModels", CodeName(ToGrpc(s).error_code()), 0);
      reactor->Finish(ToGrpc(s));
      return reactor;
    }
    impl_->work->Submit(
        [this, reactor, resp, start] {  // file I/O: off the reaction
          auto results = impl_->Reload();
          grpc::Status status;
          if (!results.ok()) {
            status = ToGrpc(results.status());
          } else {
            for (const LoadResult& r : *results) {
              pb::ModelLoadResult* out = resp->add_results();
              out->set_name(r.name);
              out->set_version(r.version);
              out->set_ok(r.status.ok());
              out->set_error(std::string(r.status.message()));
              out->set_kept_previous(r.kept_previous);
            }
            resp->set_loaded(impl_->registry.num_loaded());
          }
          impl_->metrics.RpcDone("ReloadModels", CodeName(status.error_code()),
                                 (NowNs() - start) * 1e-9);
          reactor->Finish(status);
        },
        [this, reactor, start] {
          const grpc::Status status(grpc::StatusCode::UNAVAILABLE,
                                    "server is shutting down: the reload was still queued");
          impl_->metrics.RpcDone("ReloadModels", CodeName(status.error_code()),
                                 (NowNs() - start) * 1e-9);
          reactor->Finish(status);
        });
    return reactor;
  }

 private:
  ReactionServer::Impl* const impl_;
};

// ---------------------------------------------------------------------------------------------

absl::StatusOr<std::vector<LoadResult>> ReactionServer::Impl::Reload() {
  ReloadTokens();
  auto results = registry.Reload();
  if (!results.ok()) {
    spdlog::error("model reload failed: {}", results.status().ToString());
    return results;
  }
  std::vector<std::pair<std::pair<std::string, std::string>, bool>> load_ok;
  for (const LoadResult& r : *results) {
    metrics.load_seconds().Observe(r.seconds);
    load_ok.push_back({{r.name, r.version}, r.status.ok()});
    if (r.status.ok()) {
      auto m = registry.Find(r.name, r.version);
      const bool verified = m.ok() && (*m)->verified;
      spdlog::info("model load name={} version={} ok seconds={:.3f}{}", r.name, r.version,
                   r.seconds,
                   verified ? "" : " (unverified: card.json records no checkpoint_sha256)");
    } else {
      metrics.load_failures().Increment();
      spdlog::error("model load name={} version={} failed{}: {}", r.name, r.version,
                    r.kept_previous ? " (previous copy kept)" : "", r.status.ToString());
    }
  }
  metrics.SetLoadStatus(load_ok);
  const int n = registry.num_loaded();
  metrics.models_loaded().Set(n);
  spdlog::info("models serving: {}", n);
  if (!draining) SetHealth(n > 0);
  return results;
}

void ReactionServer::Impl::SetHealth(bool serving) {
  metrics.serving().Set(serving ? 1 : 0);
  grpc::HealthCheckServiceInterface* h = grpc_server->GetHealthCheckService();
  if (h == nullptr) return;
  h->SetServingStatus("", serving);
  h->SetServingStatus(kReactionService, serving);
  h->SetServingStatus(kAdminService, serving);
  h->SetServingStatus(jobs::kAugmentationService, serving && jobs != nullptr && jobs->enabled());
}

absl::Status ReactionServer::Impl::Authorize(const grpc::ServerContextBase* ctx, bool admin) const {
  return Identify(ctx, admin).status();
}

absl::StatusOr<jobs::Caller> ReactionServer::Impl::Identify(const grpc::ServerContextBase* ctx,
                                                            bool admin) const {
  if (options.tokens_file.empty()) return jobs::Caller{"", true};
  const auto& md = ctx->client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) {
    return absl::UnauthenticatedError(
        "authorization: missing (send the metadata \"authorization: Bearer TOKEN\")");
  }
  const absl::string_view value(it->second.data(), it->second.size());
  if (!absl::StartsWith(value, "Bearer ")) {
    return absl::UnauthenticatedError("authorization: not a bearer token");
  }
  return CheckToken(value.substr(7), admin);
}

absl::StatusOr<jobs::Caller> ReactionServer::Impl::CheckToken(absl::string_view presented,
                                                              bool admin) const {
  if (options.tokens_file.empty()) return jobs::Caller{"", true};
  // Every token is compared, each in time that depends on the lengths only, so the answer's
  // timing does not tell how much of a guess was right.
  const Token* match = nullptr;
  const std::shared_ptr<const Tokens> known = TokensSnapshot();
  for (const Token& token : *known) {
    if (ConstantTimeEquals(presented, token.secret)) match = &token;
  }
  if (match == nullptr) return absl::UnauthenticatedError("authorization: unknown token");
  if (admin && !match->admin) {
    return absl::PermissionDeniedError("authorization: this RPC needs an admin token");
  }
  return jobs::Caller{match->identity, match->admin};
}

std::shared_ptr<const ReactionServer::Impl::Tokens> ReactionServer::Impl::TokensSnapshot() const {
  absl::MutexLock lock(&tokens_mu);
  return tokens;
}

static absl::StatusOr<ReactionServer::Impl::Tokens> ReadTokens(const std::string& path) {
  using Token = ReactionServer::Impl::Token;
  std::map<std::string, Token> tokens;  // by secret
  auto text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  constexpr char kForm[] = "expected \"TOKEN [admin] [name=NAME]\"";
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(*text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line.substr(0, line.find('#')));
    if (line.empty()) continue;
    std::vector<std::string> words = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    Token token;
    token.secret = words[0];
    for (size_t i = 1; i < words.size(); ++i) {
      if (words[i] == "admin" && !token.admin) {
        token.admin = true;
      } else if (absl::StartsWith(words[i], "name=") && token.identity.empty() &&
                 words[i].size() > 5) {
        token.identity = words[i].substr(5);
      } else {
        return absl::InvalidArgumentError(absl::StrCat(path, ":", line_no, ": ", kForm));
      }
    }
    // Without a name, the identity derives from the secret (never the secret itself, which
    // would then show in job listings and logs).
    if (token.identity.empty()) token.identity = "token-" + Sha256Hex(token.secret).substr(0, 12);
    if (tokens.count(token.secret) != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", line_no, ": the token of an earlier line again"));
    }
    tokens[token.secret] = std::move(token);
  }
  if (tokens.empty()) return absl::InvalidArgumentError(path + ": no tokens");
  ReactionServer::Impl::Tokens out;
  for (auto& [secret, token] : tokens) out.push_back(std::move(token));
  return out;
}

void ReactionServer::Impl::ReloadTokens() {
  if (options.tokens_file.empty()) return;
  auto read = ReadTokens(options.tokens_file);
  if (!read.ok()) {
    spdlog::error("tokens reload failed (previous tokens kept): {}", read.status().ToString());
    return;
  }
  spdlog::info("tokens loaded: {} from {}", read->size(), options.tokens_file);
  auto fresh = std::make_shared<const Tokens>(*std::move(read));
  absl::MutexLock lock(&tokens_mu);
  tokens = std::move(fresh);
}

static absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeCredentials(
    const ServerOptions& o) {
  if (o.tls_cert_file.empty() && o.tls_key_file.empty()) {
    return grpc::InsecureServerCredentials();
  }
  if (o.tls_cert_file.empty() || o.tls_key_file.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  auto cert = ReadFileToString(o.tls_cert_file);
  if (!cert.ok()) return cert.status();
  auto key = ReadFileToString(o.tls_key_file);
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(ssl);
}

bool ReactionServer::Impl::AddSession(uint64_t id, const std::shared_ptr<StreamReactor>& r) {
  absl::MutexLock lock(&mu);
  if (static_cast<int>(sessions.size()) >= options.max_sessions) return false;
  sessions[id] = r;
  return true;
}

void ReactionServer::Impl::RemoveSession(uint64_t id) {
  absl::MutexLock lock(&mu);
  sessions.erase(id);
}

int ReactionServer::Impl::NumSessions() const {
  absl::MutexLock lock(&mu);
  return static_cast<int>(sessions.size());
}

std::vector<std::shared_ptr<StreamReactor>> ReactionServer::Impl::LiveSessionsLocked() const {
  std::vector<std::shared_ptr<StreamReactor>> live;
  for (const auto& [id, w] : sessions) {
    if (auto s = w.lock()) live.push_back(std::move(s));
  }
  return live;
}

void ReactionServer::Impl::ReapIdle() {
  constexpr int64_t kTrimEveryNs = 1'000'000'000;
  int64_t last_trim = NowNs();
  const absl::Duration every =
      std::min(absl::Seconds(1), std::max(absl::Milliseconds(5), options.idle_timeout / 4));
  for (;;) {
    std::vector<std::shared_ptr<StreamReactor>> live;
    {
      absl::MutexLock lock(&mu);
      auto stop = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) { return stop_reaper; };
      mu.AwaitWithTimeout(absl::Condition(&stop), every);
      if (stop_reaper) return;
      live = LiveSessionsLocked();
    }
    const int64_t now = NowNs();
    for (auto& s : live) s->Expire(now);
    if (now - last_trim >= kTrimEveryNs) {
      TrimFreeHeap();
      metrics.SampleGrpcCalls();
      last_trim = now;
    }
  }
}

// ---------------------------------------------------------------------------------------------

ReactionServer::ReactionServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ReactionServer::~ReactionServer() { Shutdown(); }

absl::StatusOr<std::unique_ptr<ReactionServer>> ReactionServer::Start(
    const ServerOptions& options) {
  // Closed by default: an address other than loopback needs authentication or encryption.
  auto loopback = [](const std::string& h) {
    return h == "localhost" || h == "::1" || h == "[::1]" || absl::StartsWith(h, "127.");
  };
  const bool guarded = !options.tokens_file.empty() || !options.tls_cert_file.empty();
  for (const auto& [flag, h] : {std::pair<const char*, const std::string*>{"--host", &options.host},
                                {"--web-host", &options.web_host}}) {
    if (flag == std::string("--web-host") && options.web_port < 0) continue;
    if (!loopback(*h) && !guarded && !options.allow_insecure) {
      return absl::FailedPreconditionError(absl::StrCat(
          flag, " ", *h,
          ": refusing to serve a non-loopback address without bearer tokens "
          "(--tokens-file) or TLS (--tls-cert, --tls-key); --insecure yes serves it open"));
    }
  }
  auto impl = std::make_unique<Impl>(options);
  Impl* p = impl.get();
  if (!options.tokens_file.empty()) {
    auto tokens = ReadTokens(options.tokens_file);
    if (!tokens.ok()) return tokens.status();
    absl::MutexLock lock(&p->tokens_mu);
    p->tokens = std::make_shared<const Impl::Tokens>(*std::move(tokens));
  }
  auto creds = MakeCredentials(options);
  if (!creds.ok()) return creds.status();
  p->work = std::make_unique<WorkQueue>(options.work_threads);
  BatcherOptions bo;
  bo.threads = options.step_threads;
  bo.max_batch = options.max_batch;
  bo.max_wait = options.max_batch_wait;
  bo.realtime = options.step_realtime;
  p->metrics.session_limit().Set(options.max_sessions);
  p->batcher = std::make_unique<StepBatcher>(bo, &p->metrics);
  if (!p->batcher->priority_status().ok()) {
    spdlog::warn("--step-priority realtime: {}; the step workers run at normal priority",
                 std::string(p->batcher->priority_status().message()));
  }
  p->reaction_service = std::make_unique<ReactionServiceImpl>(p);
  p->admin_service = std::make_unique<AdminServiceImpl>(p);
  jobs::JobLimits job_limits;
  job_limits.max_frames = options.max_generate_frames;
  job_limits.max_coordinate = options.max_coordinate;
  auto job_system = jobs::JobSystem::Create(
      options.jobs, &p->registry, p->metrics.registry().get(),
      [p](const grpc::ServerContextBase& ctx) { return p->Identify(&ctx, false); }, job_limits);
  if (!job_system.ok()) return job_system.status();
  p->jobs = *std::move(job_system);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  {
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> counters;
    counters.push_back(MakeRpcCounter(&p->metrics));
    builder.experimental().SetInterceptorCreators(std::move(counters));
  }
  builder.AddListeningPort(absl::StrCat(options.host, ":", options.port), *creds, &p->port);
  int unix_ok = 0;
  if (!options.unix_socket.empty()) {
    builder.AddListeningPort("unix:" + options.unix_socket, *creds, &unix_ok);
  }
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  builder.RegisterService(p->reaction_service.get());
  builder.RegisterService(p->admin_service.get());
  builder.RegisterService(p->jobs->service());
  p->grpc_server = builder.BuildAndStart();
  const std::string unix_text =
      options.unix_socket.empty() ? "" : " and on the Unix-domain socket " + options.unix_socket;
  if (p->grpc_server == nullptr || p->port == 0 || (!options.unix_socket.empty() && !unix_ok)) {
    if (p->grpc_server != nullptr) p->grpc_server->Shutdown();
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", options.host, ":", options.port, unix_text));
  }
  const int callback_started = GrpcCallbackThreads();
  const int callback_keep = CallbackThreadsToKeep(options.callback_threads);
  p->parking = std::make_unique<CallbackThreadParking>(
      p->grpc_server.get(), callback_started - callback_keep, absl::Seconds(5));
  if (p->parking->parked() != callback_started - callback_keep) {
    spdlog::warn("gRPC callback threads: parked {} of the {} asked for (--callback-threads)",
                 p->parking->parked(), callback_started - callback_keep);
  }
  spdlog::info("gRPC callback threads: {} serving, {} parked (--callback-threads)",
               callback_started - p->parking->parked(), p->parking->parked());
  p->SetHealth(false);  // not ready until the models are loaded
  p->jobs->Start();     // its workers wait for the models too
  spdlog::info("listening on {}:{}{}{}", options.host, p->port,
               options.tls_cert_file.empty() ? "" : " (TLS)",
               options.tokens_file.empty() ? "" : " (bearer tokens)");
  if (!options.unix_socket.empty()) spdlog::info("listening on unix:{}", options.unix_socket);

  if (options.metrics_port >= 0) {
    try {
      p->exposer = std::make_unique<prometheus::Exposer>(
          absl::StrCat(options.metrics_host, ":", options.metrics_port));
      p->exposer->RegisterCollectable(p->metrics.registry());
      p->exposer->RegisterCollectable(p->metrics.ready_registry());
      p->exposer->RegisterCollectable(p->metrics.ready_registry(), "/ready");
      const std::vector<int> ports = p->exposer->GetListeningPorts();
      p->metrics_port = ports.empty() ? options.metrics_port : ports[0];
      spdlog::info("metrics on http://{}:{}/metrics", options.metrics_host, p->metrics_port);
    } catch (const std::exception& e) {
      p->grpc_server->Shutdown();
      return absl::UnavailableError(absl::StrCat("cannot serve metrics on ", options.metrics_host,
                                                 ":", options.metrics_port, ": ", e.what()));
    }
  }
  if (options.web_port >= 0) {
    LivePageOptions lo;
    lo.host = options.web_host;
    lo.port = options.web_port;
    const bool any = options.host.empty() || options.host == "0.0.0.0" || options.host == "::" ||
                     options.host == "[::]";
    lo.grpc_target = absl::StrCat(any ? "127.0.0.1" : options.host, ":", p->port);
    lo.tls_ca_file = options.tls_cert_file;
    jobs::JobLimits sbu_root;  // the leaders: the same SBU root as the jobs'
    sbu_root.default_sbu_dir = options.jobs.sbu_dir;
    lo.sbu_dir = jobs::DefaultSbuDir(sbu_root);
    lo.authorize = [p](const std::string& token) { return p->CheckToken(token, false).status(); };
    auto live = LivePage::Start(lo, &p->registry);
    if (!live.ok()) {
      p->grpc_server->Shutdown();
      return live.status();
    }
    p->live = *std::move(live);
    p->web_port = p->live->port();
  }
  p->reaper = std::thread([p] { p->ReapIdle(); });
  p->loader = std::thread([p] {
    if (p->options.before_first_load) p->options.before_first_load();
    (void)p->Reload();
    p->first_load_done.Notify();
  });
  return std::unique_ptr<ReactionServer>(new ReactionServer(std::move(impl)));
}

int ReactionServer::port() const { return impl_->port; }
int ReactionServer::metrics_port() const { return impl_->metrics_port; }
int ReactionServer::web_port() const { return impl_->web_port; }

bool ReactionServer::WaitUntilLoaded(absl::Duration timeout) {
  return impl_->first_load_done.WaitForNotificationWithTimeout(timeout) && impl_->registry.loaded();
}

absl::StatusOr<std::vector<LoadResult>> ReactionServer::Reload() { return impl_->Reload(); }

void ReactionServer::Drain(absl::Duration timeout) {
  impl_->draining = true;
  impl_->SetHealth(false);
  spdlog::info("draining: {} running streams, up to {}", impl_->NumSessions(),
               absl::FormatDuration(timeout));
  const absl::Time deadline = absl::Now() + timeout;
  {
    std::vector<std::shared_ptr<StreamReactor>> live;
    {
      absl::MutexLock lock(&impl_->mu);
      live = impl_->LiveSessionsLocked();
    }
    int resumable = 0;
    for (auto& s : live) resumable += s->EndWithResumePoint();
    if (resumable > 0) spdlog::info("draining: {} streams end with a resume point", resumable);
  }
  while (impl_->NumSessions() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(5));
  // Streams still running at the deadline end with a status that says why (gRPC's own
  // shutdown would say only "Cancelling all calls").
  std::vector<std::shared_ptr<StreamReactor>> live;
  {
    absl::MutexLock lock(&impl_->mu);
    live = impl_->LiveSessionsLocked();
  }
  if (live.empty()) return;
  spdlog::info("drain deadline: ending {} streams", live.size());
  const grpc::Status cut(
      grpc::StatusCode::UNAVAILABLE,
      absl::StrCat("server is draining: the stream was still running at the drain deadline (",
                   absl::FormatDuration(timeout), ", --drain-timeout); reconnect"));
  for (auto& s : live) s->Cut(cut);
  // Give their final statuses a moment to reach the clients before Shutdown cancels the calls.
  const absl::Time grace = absl::Now() + absl::Milliseconds(500);
  while (impl_->NumSessions() > 0 && absl::Now() < grace) absl::SleepFor(absl::Milliseconds(5));
}

void ReactionServer::ReloadInBackground() {
  impl_->work->Submit([p = impl_.get()] { (void)p->Reload(); },
                      [] { spdlog::info("reload skipped: the server is shutting down"); });
}

void ReactionServer::Shutdown() {
  Impl* p = impl_.get();
  {
    absl::MutexLock lock(&p->mu);
    if (p->shutdown_started) return;
    p->shutdown_started = true;
  }
  p->draining = true;
  p->work->Close();  // queued Generate calls and reloads end now (UNAVAILABLE)
  if (p->loader.joinable()) p->loader.join();
  p->SetHealth(false);
  p->jobs->Shutdown();    // ends job watchers, stops the job workers after their batch
  p->live.reset();        // closes the page's sockets, cancelling their calls
  p->parking->Release();  // every callback thread, for the reactions of the calls cancelled next
  // Cancels calls still running, waits for every reactor to finish.
  p->grpc_server->Shutdown(std::chrono::system_clock::now());
  p->grpc_server->Wait();
  p->parking.reset();
  {
    absl::MutexLock lock(&p->mu);
    p->stop_reaper = true;
  }
  if (p->reaper.joinable()) p->reaper.join();
  p->exposer.reset();
  p->batcher.reset();
  p->work.reset();
  spdlog::info("server stopped");
  p->shutdown_done.Notify();
}

void ReactionServer::Wait() { impl_->shutdown_done.WaitForNotification(); }

int ReactionServer::active_sessions() const { return impl_->NumSessions(); }
const ModelRegistry& ReactionServer::registry() const { return impl_->registry; }
std::string ReactionServer::MetricsText() const { return impl_->metrics.Serialize(); }

}  // namespace mixmatch::server
