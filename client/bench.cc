#include "client/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "client/bench_internal.h"
#include "grpc/support/time.h"
#include "grpcpp/completion_queue.h"
#include "grpcpp/support/channel_arguments.h"
#include "model/util/file.h"

namespace mixmatch::client {
namespace {

using internal::BenchPlan;
using internal::BenchShared;
using internal::FillConfig;
using internal::FillFrame;
using internal::NowNs;
using internal::Pacer;
using internal::StreamTally;
using internal::TallyResponse;
using internal::TallySend;

constexpr int kLinear = 1024;  // 1 us buckets below 1024 us
constexpr int kSub = 64;       // buckets per doubling above
constexpr int kMaxExp = 34;    // 2^34 us (about 4.8 hours) and above share the last bucket
constexpr int kBuckets = kLinear + (kMaxExp - 10 + 1) * kSub;

int BucketOf(double seconds) {
  const double us_d = seconds * 1e6;
  if (!(us_d > 0)) return 0;
  const uint64_t us = us_d >= 1.7e10 ? (uint64_t{1} << kMaxExp) : static_cast<uint64_t>(us_d);
  if (us < kLinear) return static_cast<int>(us);
  int e = 63 - __builtin_clzll(us);
  if (e > kMaxExp) e = kMaxExp;
  const int sub = static_cast<int>((us >> (e - 6)) & (kSub - 1));
  return kLinear + (e - 10) * kSub + sub;
}

double BucketMid(int b) {
  if (b < kLinear) return (b + 0.5) * 1e-6;
  const int e = (b - kLinear) / kSub + 10, sub = (b - kLinear) % kSub;
  const double low = static_cast<double>(static_cast<uint64_t>(kSub + sub) << (e - 6));
  const double width = static_cast<double>(uint64_t{1} << (e - 6));
  return (low + width / 2) * 1e-6;
}

struct BenchStream;
struct Call;

// A completion queue tag: which stream, which of its calls, which operation.
struct Tag {
  enum Kind { kStart, kWrite, kRead, kWritesDone, kFinish };
  BenchStream* stream;
  Call* call;
  Kind kind;
};

// One StreamReaction call of a stream; a resumed stream makes a new one per resume (a
// ClientContext serves one call). Retired calls stay allocated until the worker ends, since
// the completion queue may still hold their tags.
struct Call {
  Call(BenchStream* s)
      : start_tag{s, this, Tag::kStart},
        write_tag{s, this, Tag::kWrite},
        read_tag{s, this, Tag::kRead},
        writes_done_tag{s, this, Tag::kWritesDone},
        finish_tag{s, this, Tag::kFinish} {}
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientAsyncReaderWriter<pb::StreamRequest, pb::StreamResponse>> rw;
  Tag start_tag, write_tag, read_tag, writes_done_tag, finish_tag;
  bool call_started = false;  // StartCall completed
  bool got_started = false;   // SessionStarted read
  bool write_in_flight = false;
  bool read_in_flight = false;
  bool writes_closed = false;  // WritesDone sent, or a write failed
  bool finishing = false;      // Finish requested
  grpc::Status status;
};

// One session; touched only by the thread of the worker that owns it.
struct BenchStream {
  explicit BenchStream(int i) : t(i) {}

  StreamTally t;
  pb::Reaction::Stub* stub = nullptr;
  std::unique_ptr<Call> call;  // null while a resume waits (restart_at_ns)
  std::vector<std::unique_ptr<Call>> retired;
  pb::StreamRequest config;
  pb::StreamRequest frame;  // reused; written only while no write is in flight
  pb::StreamResponse resp;  // reused; one read in flight
  bool finished = false;
  int64_t due = 0;   // frames [0, due) are due
  int64_t next = 0;  // the next frame to write (from BenchPlan::FirstFrame)
  grpc::Status status;
  // Resuming (BenchOptions::resume_every).
  std::string token;  // the last ResumePoint's
  int64_t point_seq = -1;
  int64_t restart_at_ns = 0;  // > 0: open the next call then
  int failed_attempts = 0;    // resumes in a row that got no SessionStarted
};

// A thread with its own completion queue, connections and streams: it starts their writes at
// their due times and handles every completion itself (no other thread touches its streams,
// so no locks per frame and no hand-off between a pacing thread and gRPC's threads).
class Worker {
 public:
  Worker(const BenchOptions& o, const BenchPlan& plan, int w, BenchShared* shared)
      : o_(o), plan_(plan), pacer_(o, plan, w), shared_(shared) {}

  void AddStream(pb::Reaction::Stub* stub, std::unique_ptr<BenchStream> s) {
    s->stub = stub;
    streams_.push_back(std::move(s));
  }
  const std::vector<std::unique_ptr<BenchStream>>& streams() const { return streams_; }

  void Run() {
    run_end_ns_ = NowNs() + absl::ToInt64Nanoseconds(o_.setup_timeout + o_.warmup + o_.duration +
                                                     absl::Seconds(60));
    for (auto& s : streams_) {
      FillConfig(o_, s->t.index, &s->config);
      s->frame.mutable_frame()->mutable_pose()->mutable_positions()->Resize(
          static_cast<int>(o_.leader.cols()), 0.f);
      StartCall(s.get());
    }
    std::vector<BenchStream*> by_index(plan_.streams, nullptr);  // this worker's streams
    for (auto& s : streams_) by_index[s->t.index] = s.get();
    auto cancel_all = [&] {
      if (cancelled_) return;
      cancelled_ = true;
      for (auto& s : streams_) {
        if (s->finished) continue;
        if (s->call != nullptr) {
          s->call->ctx.TryCancel();
        } else {  // a resume waiting: it ends here
          s->restart_at_ns = 0;
          End(s.get(), grpc::Status(grpc::StatusCode::CANCELLED, "bench cancelled"));
        }
      }
    };
    while (finished_ < static_cast<int>(streams_.size())) {
      int64_t now = NowNs();
      bool cancel = false;
      int64_t wake = pacer_.Turn(
          *shared_, now, /*drain_poll_ns=*/100000000, &cancel,
          [&](int i, int64_t due) {
            by_index[i]->due = due;
            TrySend(by_index[i]);
          },
          [&] {  // every frame is due: WritesDone after each stream's last
            for (auto& s : streams_) TrySend(s.get());
          });
      if (cancel) cancel_all();
      for (auto& s : streams_) {  // resumes that are due
        if (s->restart_at_ns == 0) continue;
        if (s->restart_at_ns <= now) {
          s->restart_at_ns = 0;
          StartCall(s.get());
        } else {
          wake = std::min(wake, s->restart_at_ns);
        }
      }
      void* tag;
      bool ok;
      // gRPC's monotonic clock has its own epoch: the deadline goes in relative to it.
      const gpr_timespec deadline =
          gpr_time_add(gpr_now(GPR_CLOCK_MONOTONIC),
                       gpr_time_from_nanos(std::max<int64_t>(0, wake - now), GPR_TIMESPAN));
      for (;;) {  // every completion already queued, then the next timer
        const auto st = cq_.AsyncNext(&tag, &ok, deadline);
        if (st != grpc::CompletionQueue::GOT_EVENT) break;
        Handle(static_cast<Tag*>(tag), ok);
        if (NowNs() >= wake) break;
      }
    }
    cq_.Shutdown();
    void* tag;
    bool ok;
    while (cq_.Next(&tag, &ok)) {
    }
  }

 private:
  // Opens the stream's next call: its first, or a resume from the last point (from the first
  // frame again when no point came yet).
  void StartCall(BenchStream* s) {
    if (s->call != nullptr) s->retired.push_back(std::move(s->call));
    s->call = std::make_unique<Call>(s);
    Call* c = s->call.get();
    c->ctx.set_deadline(std::chrono::system_clock::now() +
                        std::chrono::nanoseconds(std::max<int64_t>(0, run_end_ns_ - NowNs())));
    if (!o_.connect.token.empty()) {
      c->ctx.AddMetadata("authorization", "Bearer " + o_.connect.token);
    }
    if (s->point_seq >= 0) {
      pb::SessionConfig* r = s->config.mutable_config();
      r->Clear();
      r->mutable_model()->set_name(o_.model);
      r->set_resume(s->token);
      r->set_resume_every(static_cast<uint32_t>(o_.resume_every));
      r->set_client_id(absl::StrCat("mixmatch-bench-", s->t.index));
      s->next = s->point_seq + 1;
    } else if (s->t.resumes > 0) {
      s->next = plan_.FirstFrame(s->t.index);
    }
    c->rw = s->stub->PrepareAsyncStreamReaction(&c->ctx, &cq_);
    c->rw->StartCall(&c->start_tag);
  }

  void TrySend(BenchStream* s) {
    Call* c = s->call.get();
    if (c == nullptr || !c->call_started || c->write_in_flight || c->writes_closed ||
        c->finishing) {
      return;
    }
    if (s->next < s->due) {
      FillFrame(o_, s->next, &s->frame);
      TallySend(NowNs(), s->next, pacer_, plan_, &s->t);
      ++s->next;
      c->write_in_flight = true;
      c->rw->Write(s->frame, &c->write_tag);
      Read(s);
    } else if (s->next >= plan_.total()) {
      c->writes_closed = true;
      c->write_in_flight = true;
      c->rw->WritesDone(&c->writes_done_tag);
      Read(s);
    }
  }

  // Posts the stream's read unless one is in flight. Reads are posted after writes, not as
  // soon as the previous read completes: gRPC 1.51 sends a stream WINDOW_UPDATE in a write of
  // its own when a read is posted while the window of the message just read is still
  // unannounced, but folds it into the next data write when the write comes first (one
  // system call less per frame on each side; the server does the same).
  void Read(BenchStream* s) {
    Call* c = s->call.get();
    if (c->read_in_flight) return;
    c->read_in_flight = true;
    c->rw->Read(&s->resp, &c->read_tag);
  }

  void Finish(BenchStream* s) {
    Call* c = s->call.get();
    if (c->finishing) return;
    c->finishing = true;
    c->rw->Finish(&c->status, &c->finish_tag);
  }

  void End(BenchStream* s, const grpc::Status& status) {
    s->finished = true;
    s->status = status;
    ++finished_;
    s->t.status =
        absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
    if (!status.ok()) {
      absl::MutexLock lock(&shared_->mu);
      ++shared_->failed;
    }
  }

  void Handle(Tag* tag, bool ok) {
    BenchStream* s = tag->stream;
    Call* c = tag->call;
    if (c != s->call.get()) return;  // a retired call's last completions
    switch (tag->kind) {
      case Tag::kStart:
        if (!ok) return Finish(s);  // the call failed: Finish has its status
        c->call_started = true;
        c->write_in_flight = true;
        c->rw->Write(s->config, &c->write_tag);
        Read(s);
        return;
      case Tag::kWrite:
        c->write_in_flight = false;
        if (!ok) {  // the stream is broken; the read side sees its end
          c->writes_closed = true;
          return;
        }
        return TrySend(s);
      case Tag::kWritesDone:
        c->write_in_flight = false;
        return;
      case Tag::kRead:
        c->read_in_flight = false;
        if (!ok) return Finish(s);  // the server ended the stream
        if (s->resp.has_resume_point()) {
          s->token.swap(*s->resp.mutable_resume_point()->mutable_token());
          s->t.token_bytes = static_cast<int64_t>(s->token.size());
          s->point_seq = static_cast<int64_t>(s->resp.resume_point().seq());
        } else {
          if (s->resp.has_started()) {
            c->got_started = true;
            s->failed_attempts = 0;
          }
          TallyResponse(s->resp, NowNs(), pacer_, plan_, shared_, &s->t);
        }
        // Answers still owed (frames written and neither answered nor reported dropped), or
        // the end of the stream after WritesDone: read on now; else the next write reads.
        if (s->t.sent > s->t.received + s->t.dropped || c->writes_closed) Read(s);
        return;
      case Tag::kFinish: {
        const grpc::Status st = c->status;
        // A server that drained, died or could not be reached: resume elsewhere, at once
        // after a stream that had started, else after ResumeBackoff.
        if (!st.ok() && o_.resume_every > 0 && Resumable(FromGrpc(st).code()) &&
            s->t.resumes < o_.max_resumes && !cancelled_ && NowNs() < run_end_ns_) {
          ++s->t.resumes;
          s->t.seam_pending = true;
          const int64_t backoff =
              c->got_started ? 0 : absl::ToInt64Nanoseconds(ResumeBackoff(++s->failed_attempts));
          s->retired.push_back(std::move(s->call));
          s->restart_at_ns = NowNs() + std::max<int64_t>(1, backoff);
          return;
        }
        return End(s, st);
      }
    }
  }

  const BenchOptions& o_;
  const BenchPlan& plan_;
  Pacer pacer_;
  BenchShared* const shared_;
  grpc::CompletionQueue cq_;
  std::vector<std::unique_ptr<BenchStream>> streams_;
  int finished_ = 0;
  bool cancelled_ = false;
  int64_t run_end_ns_ = 0;  // every call's deadline
};

}  // namespace

LatencyHistogram::LatencyHistogram() : buckets_(kBuckets, 0) {}

void LatencyHistogram::Add(double seconds) {
  ++buckets_[BucketOf(seconds)];
  ++count_;
  sum_ += seconds;
  max_ = std::max(max_, seconds);
}

void LatencyHistogram::Merge(const LatencyHistogram& other) {
  for (int b = 0; b < kBuckets; ++b) buckets_[b] += other.buckets_[b];
  count_ += other.count_;
  sum_ += other.sum_;
  max_ = std::max(max_, other.max_);
}

LatencySummary LatencyHistogram::Summary() const {
  LatencySummary s;
  if (count_ == 0) return s;
  s.count = count_;
  s.mean = sum_ / static_cast<double>(count_);
  s.max = max_;
  auto rank = [&](double p) {
    const int64_t r = std::max<int64_t>(1, static_cast<int64_t>(std::ceil(p * count_)));
    int64_t seen = 0;
    for (int b = 0; b < kBuckets; ++b) {
      seen += buckets_[b];
      if (seen >= r) return std::min(BucketMid(b), max_);
    }
    return max_;
  };
  s.p50 = rank(0.50);
  s.p95 = rank(0.95);
  s.p99 = rank(0.99);
  return s;
}

namespace internal {

absl::StatusOr<BenchPlan> PlanBench(const BenchOptions& o) {
  if (o.streams < 1) return absl::InvalidArgumentError("--streams must be >= 1");
  if (!(o.fps > 0) || o.fps > 10000)
    return absl::InvalidArgumentError("--fps must be in (0, 10000]");
  if (o.duration <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("--duration must be positive");
  }
  if (o.leader.rows() == 0 || o.leader.cols() == 0) {
    return absl::InvalidArgumentError("bench: empty leader motion");
  }
  BenchPlan p;
  p.streams = o.streams;
  const int N = o.streams;
  p.connections = o.connections > 0 ? std::min(o.connections, N) : std::max(1, (N + 15) / 16);
  p.workers = std::max(1, std::min({o.threads, p.connections, N}));
  p.warm = static_cast<int64_t>(std::ceil(absl::ToDoubleSeconds(o.warmup) * o.fps));
  p.measured = std::max<int64_t>(
      1, static_cast<int64_t>(std::llround(absl::ToDoubleSeconds(o.duration) * o.fps)));
  if (o.stagger < absl::ZeroDuration()) {
    return absl::InvalidArgumentError("--stagger must not be negative");
  }
  p.stagger = std::min<int64_t>(
      p.warm, static_cast<int64_t>(std::llround(absl::ToDoubleSeconds(o.stagger) * o.fps)));
  p.trace = !o.trace_path.empty();
  return p;
}

Pacer::Pacer(const BenchOptions& o, const BenchPlan& plan, int worker)
    : streams_(plan.streams), events_(plan.total() * plan.streams), mine_(plan.streams, 0) {
  period_ns_ = static_cast<int64_t>(1e9 / o.fps);
  step_ns_ = std::max<int64_t>(1, static_cast<int64_t>(1e9 / o.fps / plan.streams));
  tick_ns_ = absl::ToInt64Nanoseconds(o.pace_tick);
  for (int i = 0; i < plan.streams; ++i) mine_[i] = plan.WorkerOf(i) == worker;
}

void StartClockWhenSettled(const BenchOptions& o, const BenchPlan& plan, BenchShared* shared) {
  int started_now;
  {
    absl::MutexLock lock(&shared->mu);
    auto all_settled = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(shared->mu) {
      return shared->started + shared->failed >= plan.streams;
    };
    shared->mu.AwaitWithTimeout(absl::Condition(&all_settled), o.setup_timeout);
    started_now = shared->started;
  }
  if (started_now > 0) {
    shared->t0_ns.store(NowNs() + 20000000, std::memory_order_release);
  } else {
    shared->abort.store(true, std::memory_order_release);
  }
}

void FillConfig(const BenchOptions& o, int stream, pb::StreamRequest* config) {
  pb::SessionConfig* c = config->mutable_config();
  c->mutable_model()->set_name(o.model);
  c->mutable_model()->set_version(o.version);
  *c->mutable_label() = o.label;
  c->set_fps(o.fps);
  c->set_resample(o.resample);
  c->set_client_id(absl::StrCat("mixmatch-bench-", stream));
  c->set_resume_every(static_cast<uint32_t>(std::max(0, o.resume_every)));
  if (o.follower_start) *c->mutable_follower_start() = *o.follower_start;
}

void FillFrame(const BenchOptions& o, int64_t k, pb::StreamRequest* frame) {
  const int64_t T = o.leader.rows();
  const float* row = o.leader.row(k % T).data();
  pb::LeaderFrame* f = frame->mutable_frame();
  f->set_seq(static_cast<uint64_t>(k));
  f->set_timestamp(static_cast<double>(k) / o.fps);
  std::copy(row, row + o.leader.cols(), f->mutable_pose()->mutable_positions()->mutable_data());
}

void TallySend(int64_t now_ns, int64_t k, const Pacer& pacer, const BenchPlan& plan,
               StreamTally* t) {
  if (k <= t->max_sent) {  // sent again after a resume: counted once, timed from its due time
    ++t->resent;
    return;
  }
  t->max_sent = k;
  const int64_t due_ns = pacer.DueNs(t->index, k);
  ++t->sent;
  if (now_ns > due_ns + pacer.period_ns()) ++t->late;
  if (k >= plan.warm && k < plan.total()) {
    const int64_t lag_ns = std::max<int64_t>(0, now_ns - due_ns);
    t->send_lag.Add(static_cast<double>(lag_ns) * 1e-9);
    if (plan.trace) {
      if (t->trace_lag_ns.empty()) t->trace_lag_ns.assign(plan.measured, -1);
      t->trace_lag_ns[k - plan.warm] = lag_ns;
    }
  }
}

void TallyResponse(const pb::StreamResponse& resp, int64_t now_ns, const Pacer& pacer,
                   const BenchPlan& plan, BenchShared* shared, StreamTally* t) {
  if (resp.has_started()) {
    if (t->started_once) return;  // a resumed call's
    t->started_once = true;
    absl::MutexLock lock(&shared->mu);
    ++shared->started;
  } else if (resp.has_frame()) {
    const pb::FollowerFrame& f = resp.frame();
    const int64_t seq = static_cast<int64_t>(f.seq());
    if (seq <= t->last_seq) {  // answered before a resume: the same pose again
      ++t->duplicates;
      return;
    }
    ++t->received;
    t->dropped = static_cast<int64_t>(f.dropped_total());
    // The largest joint step from the previous answer: at a resume's seam, and elsewhere.
    const auto& p = f.pose().positions();
    if (t->track_steps && t->last_pose.size() == static_cast<size_t>(p.size()) &&
        seq == t->last_seq + 1) {
      double step = 0;
      for (int j = 0; j + 2 < p.size(); j += 3) {
        const double dx = p[j] - t->last_pose[j], dy = p[j + 1] - t->last_pose[j + 1],
                     dz = p[j + 2] - t->last_pose[j + 2];
        step = std::max(step, dx * dx + dy * dy + dz * dz);
      }
      step = std::sqrt(step);
      if (t->seam_pending) {
        t->seam_jump = std::max(t->seam_jump, step);
        t->seam_step = step;
        t->seam_before = t->last_step;
      } else {
        t->step_max = std::max(t->step_max, step);
        t->steps.Add(step);
        if (t->seam_step >= 0) {  // the step after a seam: how far the seam's exceeds both
          t->seam_excess = std::max(t->seam_excess, t->seam_step - std::max(t->seam_before, step));
          t->seam_step = -1;
        }
      }
      t->last_step = step;
    }
    t->seam_pending = false;
    if (t->track_steps) t->last_pose.assign(p.begin(), p.end());
    t->last_seq = seq;
    if (seq >= plan.warm && seq < plan.total()) {
      if (t->last_answer_ns > 0) {
        t->longest_gap_ns = std::max(t->longest_gap_ns, now_ns - t->last_answer_ns);
      }
      t->last_answer_ns = now_ns;
      const int64_t e2e_ns = now_ns - pacer.DueNs(t->index, seq);
      t->e2e.Add(static_cast<double>(e2e_ns) * 1e-9);
      t->server.Add(f.server_latency_seconds());
      if (plan.trace) {
        t->trace.push_back(
            {seq, e2e_ns, static_cast<int64_t>(std::llround(f.server_latency_seconds() * 1e9))});
      }
    }
  }
}

absl::StatusOr<BenchResult> Summarize(const BenchOptions& o, const BenchPlan& plan,
                                      BenchShared* shared,
                                      const std::vector<const StreamTally*>& tallies) {
  BenchResult r;
  r.streams = plan.streams;
  r.connections = plan.connections;
  r.stagger_frames = plan.stagger;
  r.fps = o.fps;
  r.seconds = static_cast<double>(plan.measured) / o.fps;
  LatencyHistogram e2e, server, send_lag, steps;
  {
    absl::MutexLock lock(&shared->mu);
    r.streams_started = shared->started;
  }
  for (const StreamTally* t : tallies) {
    if (!t->status.ok()) {
      ++r.streams_failed;
      if (r.first_error.empty()) {
        r.first_error =
            absl::StrCat(absl::StatusCodeToString(t->status.code()), ": ", t->status.message());
      }
    }
    r.sent += t->sent;
    r.received += t->received;
    r.dropped += t->dropped;
    r.late_sends += t->late;
    r.resumes += t->resumes;
    r.resent += t->resent;
    r.token_bytes = std::max(r.token_bytes, t->token_bytes);
    r.duplicates += t->duplicates;
    r.longest_gap_seconds = std::max(r.longest_gap_seconds, t->longest_gap_ns * 1e-9);
    r.seam_jump_m = std::max(r.seam_jump_m, t->seam_jump);
    r.seam_excess_m = std::max(r.seam_excess_m, t->seam_excess);
    r.step_max_m = std::max(r.step_max_m, t->step_max);
    steps.Merge(t->steps);
    e2e.Merge(t->e2e);
    server.Merge(t->server);
    send_lag.Merge(t->send_lag);
  }
  r.unanswered = std::max<int64_t>(0, r.sent - r.received - r.dropped);
  if (plan.trace) {
    std::string out = "stream\tseq\tsend_lag_us\te2e_us\tserver_us\n";
    for (const StreamTally* t : tallies) {
      for (const StreamTally::TraceRow& row : t->trace) {
        const int64_t lag = t->trace_lag_ns.empty() ? -1 : t->trace_lag_ns[row.seq - plan.warm];
        absl::StrAppendFormat(&out, "%d\t%d\t%.1f\t%.1f\t%.1f\n", t->index, row.seq,
                              lag < 0 ? -1.0 : lag * 1e-3, row.e2e_ns * 1e-3, row.server_ns * 1e-3);
      }
    }
    // The file was created before the run (RunBench), so this rarely fails; say so if it does.
    if (auto s = WriteFileAtomic(o.trace_path, out); !s.ok()) {
      r.first_error = absl::StrCat("--trace: ", s.message());
    }
  }
  r.measured = e2e.count();
  r.achieved_fps = static_cast<double>(r.measured) / r.seconds / plan.streams;
  r.end_to_end = e2e.Summary();
  r.server = server.Summary();
  r.send_lag = send_lag.Summary();
  r.step_p99_m = steps.Summary().p99;
  if (r.streams_started == 0) {
    if (!r.first_error.empty())
      return absl::UnavailableError("bench: no stream started: " + r.first_error);
    return absl::DeadlineExceededError("bench: no stream started within the setup timeout");
  }
  return r;
}

}  // namespace internal

absl::StatusOr<BenchResult> RunBench(const BenchOptions& o) {
  auto plan_or = internal::PlanBench(o);
  if (!plan_or.ok()) return plan_or.status();
  const BenchPlan& plan = *plan_or;
  if (plan.trace) {  // fail before the run, not after it
    if (auto s = WriteFileAtomic(o.trace_path, ""); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("--trace: ", s.message()));
    }
  }
  if (o.engine == BenchEngine::kHttp2) {
    if (o.resume_every > 0) {
      return absl::InvalidArgumentError("--resume-every needs --engine grpc");
    }
    return internal::RunBenchHttp2(o, plan);
  }
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<pb::Reaction::Stub>> stubs;
  for (int c = 0; c < plan.connections; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection per channel
    auto channel = MakeChannel(o.target, o.connect, args);
    if (!channel.ok()) return channel.status();
    channels.push_back(*std::move(channel));
    stubs.push_back(pb::Reaction::NewStub(channels.back()));
  }
  if (!o.connect.lb_policy.empty()) {
    // Round robin picks among the connections already up, and every stream of the bench
    // starts at once: let each channel connect to all its addresses first (the first up, then
    // 200 ms for the others; loopback and LAN connections take milliseconds). The waits poll
    // the channel, which is what moves its other connections' handshakes on (a plain sleep
    // would leave them pending).
    for (auto& channel : channels) {
      channel->WaitForConnected(
          std::chrono::system_clock::now() +
          std::chrono::milliseconds(absl::ToInt64Milliseconds(o.setup_timeout)));
      channel->WaitForStateChange(
          GRPC_CHANNEL_READY, std::chrono::system_clock::now() + std::chrono::milliseconds(200));
    }
  }
  BenchShared shared;
  std::vector<std::unique_ptr<Worker>> workers;
  for (int w = 0; w < plan.workers; ++w) {
    workers.push_back(std::make_unique<Worker>(o, plan, w, &shared));
  }
  for (int i = 0; i < plan.streams; ++i) {
    auto s = std::make_unique<BenchStream>(i);
    s->next = plan.FirstFrame(i);
    s->t.max_sent = s->next - 1;
    s->t.track_steps = o.resume_every > 0;
    workers[plan.WorkerOf(i)]->AddStream(stubs[i % plan.connections].get(), std::move(s));
  }
  std::vector<std::thread> threads;
  for (auto& w : workers) threads.emplace_back([&w] { w->Run(); });
  internal::StartClockWhenSettled(o, plan, &shared);  // every stream started (or failed)
  for (std::thread& t : threads) t.join();
  std::vector<const StreamTally*> tallies(plan.streams, nullptr);
  for (auto& w : workers) {
    for (auto& s : w->streams()) tallies[s->t.index] = &s->t;
  }
  return internal::Summarize(o, plan, &shared, tallies);
}

Json LatencyJson(const LatencySummary& s) {
  Json j = Json::Object();
  j.set("count", s.count);
  j.set("mean", s.mean * 1e3);
  j.set("p50", s.p50 * 1e3);
  j.set("p95", s.p95 * 1e3);
  j.set("p99", s.p99 * 1e3);
  j.set("max", s.max * 1e3);
  return j;
}

Json BenchResultToJson(const BenchResult& r) {
  Json j = Json::Object();
  j.set("streams", r.streams);
  j.set("streams_started", r.streams_started);
  j.set("streams_failed", r.streams_failed);
  if (!r.first_error.empty()) j.set("first_error", r.first_error);
  j.set("connections", r.connections);
  j.set("stagger_frames", r.stagger_frames);
  j.set("fps", r.fps);
  j.set("seconds", r.seconds);
  j.set("frames_sent", r.sent);
  j.set("frames_received", r.received);
  j.set("frames_dropped", r.dropped);
  j.set("frames_unanswered", r.unanswered);
  j.set("frames_measured", r.measured);
  j.set("late_sends", r.late_sends);
  j.set("achieved_fps_per_stream", r.achieved_fps);
  j.set("achieved_fps_total", r.achieved_fps * r.streams);
  j.set("latency_ms", LatencyJson(r.end_to_end));
  j.set("server_latency_ms", LatencyJson(r.server));
  j.set("send_lag_ms", LatencyJson(r.send_lag));
  {
    Json rj = Json::Object();
    rj.set("resumes", r.resumes);
    rj.set("frames_resent", r.resent);
    rj.set("token_bytes", r.token_bytes);
    rj.set("answers_repeated", r.duplicates);
    rj.set("longest_gap_ms", 1e3 * r.longest_gap_seconds);
    rj.set("seam_joint_jump_max_m", r.seam_jump_m);
    rj.set("seam_excess_max_m", r.seam_excess_m);
    rj.set("other_joint_step_max_m", r.step_max_m);
    rj.set("other_joint_step_p99_m", r.step_p99_m);
    j.set("resume", std::move(rj));
  }
  return j;
}

std::string FormatBenchResult(const BenchResult& r) {
  std::string out = absl::StrFormat(
      "streams %d (started %d, failed %d) over %d connections at %g fps for %.1f s, started "
      "over %d frames\n",
      r.streams, r.streams_started, r.streams_failed, r.connections, r.fps, r.seconds,
      r.stagger_frames);
  absl::StrAppend(&out, absl::StrFormat("frames sent %d, received %d, dropped %d, unanswered %d, "
                                        "late sends %d\n",
                                        r.sent, r.received, r.dropped, r.unanswered, r.late_sends));
  absl::StrAppend(&out, absl::StrFormat("achieved %.2f fps per stream (%.0f frames/s in all)\n",
                                        r.achieved_fps, r.achieved_fps * r.streams));
  absl::StrAppend(&out, "latency end-to-end: ", FormatLatency(r.end_to_end), "\n");
  absl::StrAppend(&out, "latency in server:  ", FormatLatency(r.server), "\n");
  absl::StrAppend(&out, "send lag (pacing):  ", FormatLatency(r.send_lag), "\n");
  if (r.resumes > 0) {
    absl::StrAppend(&out,
                    absl::StrFormat("resumed %d times (%d frames sent again, %d answers repeated); "
                                    "longest gap between answers %.1f ms; joint step at the seams "
                                    "up to %.2f cm (beyond both neighbouring steps: %.2f cm), "
                                    "elsewhere p99 %.2f / max %.2f cm\n",
                                    r.resumes, r.resent, r.duplicates, 1e3 * r.longest_gap_seconds,
                                    100 * r.seam_jump_m, 100 * r.seam_excess_m, 100 * r.step_p99_m,
                                    100 * r.step_max_m));
  }
  if (!r.first_error.empty()) absl::StrAppend(&out, "first error: ", r.first_error, "\n");
  return out;
}

}  // namespace mixmatch::client
