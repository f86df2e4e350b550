#include "server/stream_reactor.h"

#include <algorithm>
#include <deque>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "server/requests.h"
#include "server/server_impl.h"
#include "server/session.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server {
namespace {

namespace pb = ::mixmatch::v1;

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
                            public StreamControl,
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
      return FinishLocked(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("sessions: the server's limit of ", impl_->options.streams.max_sessions,
                       " concurrent streams is reached (--max-sessions)")));
    }
    registered_ = true;
    impl_->metrics.active_sessions().Increment();
    read_in_flight_ = true;
    StartRead(&req_);
  }

  // StreamControl (the reaper and the drain) ---------------------------------------------

  void Expire(int64_t now_ns) override {
    const int64_t idle = absl::ToInt64Nanoseconds(impl_->options.streams.idle_timeout);
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished || now_ns - last_activity_ns_ <= idle) return;
    FinishLocked(
        grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                     absl::StrCat("session idle for more than ",
                                  absl::FormatDuration(impl_->options.streams.idle_timeout),
                                  " (--idle-timeout)")));
  }

  void Cut(const grpc::Status& status) override {
    absl::MutexLock lock(&mu_);
    FinishLocked(status);
  }

  bool EndWithResumePoint() override {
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

  // The state pointer stays valid: session_ lives until the reactor goes, and nothing but the
  // batcher touches its state while in_batcher_.
  StepWork TakeStep() override {
    absl::MutexLock lock(&mu_);
    StepWork w;
    if (phase_ == Phase::kFinished) {
      in_batcher_ = false;
      ticks_.clear();
      return w;
    }
    if (!ticks_.empty()) {
      Tick& t = ticks_.front();
      w.kind = StepWork::Kind::kTick;
      w.frame = std::move(t.frame);
      session_->state()->label = std::move(t.label);
      ticks_.pop_front();
      w.state = session_->state();
      return w;
    }
    if (phase_ == Phase::kFlushing && !flush_taken_) {
      flush_taken_ = true;
      w.kind = StepWork::Kind::kFlush;
      w.state = session_->state();
      return w;
    }
    in_batcher_ = false;
    return w;
  }

  bool StepDone(const absl::Status& status, const std::vector<const float*>& followers,
                StepWork::Kind kind) override {
    const bool flush = kind == StepWork::Kind::kFlush;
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
      defaults.label_blend_frames = impl_->options.streams.label_blend_frames;
      defaults.forecast_gain = impl_->options.streams.forecast_gain;
      defaults.max_coordinate = impl_->options.max_coordinate;
      if (impl_->options.streams.spread_tick_phase) defaults.tick_phase = SpreadTickPhase(id_);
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
    while (static_cast<int>(outq_.size()) >= std::max(1, impl_->options.streams.stream_queue)) {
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
    if (static_cast<int>(ticks_.size()) >= std::max(1, impl_->options.streams.max_pending_ticks))
      return;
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

}  // namespace

grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse>* StartStreamReactor(
    ReactionServer::Impl* impl, grpc::CallbackServerContext* ctx) {
  auto r = std::make_shared<StreamReactor>(impl, ctx);
  r->Begin();
  return r.get();
}

}  // namespace mixmatch::server
