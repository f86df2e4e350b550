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

// A completion queue tag: which stream, which operation.
struct Tag {
  enum Kind { kStart, kWrite, kRead, kWritesDone, kFinish };
  BenchStream* stream;
  Kind kind;
};

// One session; touched only by the thread of the worker that owns it.
struct BenchStream {
  explicit BenchStream(int i)
      : t(i),
        start_tag{this, Tag::kStart},
        write_tag{this, Tag::kWrite},
        read_tag{this, Tag::kRead},
        writes_done_tag{this, Tag::kWritesDone},
        finish_tag{this, Tag::kFinish} {}

  StreamTally t;
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientAsyncReaderWriter<pb::StreamRequest, pb::StreamResponse>> rw;
  pb::StreamRequest config;
  pb::StreamRequest frame;  // reused; written only while no write is in flight
  pb::StreamResponse resp;  // reused; one read in flight
  Tag start_tag, write_tag, read_tag, writes_done_tag, finish_tag;

  bool call_started = false;  // StartCall completed
  bool write_in_flight = false;
  bool read_in_flight = false;
  bool writes_closed = false;  // WritesDone sent, or a write failed
  bool finishing = false;      // Finish requested
  bool finished = false;
  int64_t due = 0;   // frames [0, due) are due
  int64_t next = 0;  // the next frame to write (from BenchPlan::FirstFrame)
  grpc::Status status;
};

// A thread with its own completion queue, connections and streams: it starts their writes at
// their due times and handles every completion itself (no other thread touches its streams,
// so no locks per frame and no hand-off between a pacing thread and gRPC's threads).
class Worker {
 public:
  Worker(const BenchOptions& o, const BenchPlan& plan, int w, BenchShared* shared)
      : o_(o), plan_(plan), pacer_(o, plan, w), shared_(shared) {}

  void AddStream(pb::Reaction::Stub* stub, std::unique_ptr<BenchStream> s) {
    stubs_.push_back(stub);
    streams_.push_back(std::move(s));
  }
  const std::vector<std::unique_ptr<BenchStream>>& streams() const { return streams_; }

  void Run() {
    for (size_t k = 0; k < streams_.size(); ++k) Start(stubs_[k], streams_[k].get());
    std::vector<BenchStream*> by_index(plan_.streams, nullptr);  // this worker's streams
    for (auto& s : streams_) by_index[s->t.index] = s.get();
    bool cancelled = false;
    auto cancel_all = [&] {
      if (cancelled) return;
      cancelled = true;
      for (auto& s : streams_) {
        if (!s->finished) s->ctx.TryCancel();
      }
    };
    while (finished_ < static_cast<int>(streams_.size())) {
      const int64_t now = NowNs();
      bool cancel = false;
      const int64_t wake = pacer_.Turn(
          *shared_, now, /*drain_poll_ns=*/100000000, &cancel,
          [&](int i, int64_t due) {
            by_index[i]->due = due;
            TrySend(by_index[i]);
          },
          [&] {  // every frame is due: WritesDone after each stream's last
            for (auto& s : streams_) TrySend(s.get());
          });
      if (cancel) cancel_all();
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
  void Start(pb::Reaction::Stub* stub, BenchStream* s) {
    s->ctx.set_deadline(std::chrono::system_clock::now() +
                        std::chrono::microseconds(absl::ToInt64Microseconds(
                            o_.setup_timeout + o_.warmup + o_.duration + absl::Seconds(60))));
    if (!o_.connect.token.empty()) {
      s->ctx.AddMetadata("authorization", "Bearer " + o_.connect.token);
    }
    FillConfig(o_, s->t.index, &s->config);
    s->frame.mutable_frame()->mutable_pose()->mutable_positions()->Resize(
        static_cast<int>(o_.leader.cols()), 0.f);
    s->rw = stub->PrepareAsyncStreamReaction(&s->ctx, &cq_);
    s->rw->StartCall(&s->start_tag);
  }

  void TrySend(BenchStream* s) {
    if (!s->call_started || s->write_in_flight || s->writes_closed || s->finishing) return;
    if (s->next < s->due) {
      FillFrame(o_, s->next, &s->frame);
      TallySend(NowNs(), s->next, pacer_, plan_, &s->t);
      ++s->next;
      s->write_in_flight = true;
      s->rw->Write(s->frame, &s->write_tag);
      Read(s);
    } else if (s->next >= plan_.total()) {
      s->writes_closed = true;
      s->write_in_flight = true;
      s->rw->WritesDone(&s->writes_done_tag);
      Read(s);
    }
  }

  // Posts the stream's read unless one is in flight. Reads are posted after writes, not as
  // soon as the previous read completes: gRPC 1.51 sends a stream WINDOW_UPDATE in a write of
  // its own when a read is posted while the window of the message just read is still
  // unannounced, but folds it into the next data write when the write comes first (one
  // system call less per frame on each side; the server does the same).
  void Read(BenchStream* s) {
    if (s->read_in_flight) return;
    s->read_in_flight = true;
    s->rw->Read(&s->resp, &s->read_tag);
  }

  void Finish(BenchStream* s) {
    if (s->finishing) return;
    s->finishing = true;
    s->rw->Finish(&s->status, &s->finish_tag);
  }

  void Handle(Tag* tag, bool ok) {
    BenchStream* s = tag->stream;
    switch (tag->kind) {
      case Tag::kStart:
        if (!ok) return Finish(s);  // the call failed: Finish has its status
        s->call_started = true;
        s->write_in_flight = true;
        s->rw->Write(s->config, &s->write_tag);
        Read(s);
        return;
      case Tag::kWrite:
        s->write_in_flight = false;
        if (!ok) {  // the stream is broken; the read side sees its end
          s->writes_closed = true;
          return;
        }
        return TrySend(s);
      case Tag::kWritesDone:
        s->write_in_flight = false;
        return;
      case Tag::kRead:
        s->read_in_flight = false;
        if (!ok) return Finish(s);  // the server ended the stream
        TallyResponse(s->resp, NowNs(), pacer_, plan_, shared_, &s->t);
        // Answers still owed (frames written and neither answered nor reported dropped), or
        // the end of the stream after WritesDone: read on now; else the next write reads.
        if (s->t.sent > s->t.received + s->t.dropped || s->writes_closed) Read(s);
        return;
      case Tag::kFinish: {
        s->finished = true;
        ++finished_;
        s->t.status = absl::Status(static_cast<absl::StatusCode>(s->status.error_code()),
                                   s->status.error_message());
        if (!s->status.ok()) {
          absl::MutexLock lock(&shared_->mu);
          ++shared_->failed;
        }
        return;
      }
    }
  }

  const BenchOptions& o_;
  const BenchPlan& plan_;
  Pacer pacer_;
  BenchShared* const shared_;
  grpc::CompletionQueue cq_;
  std::vector<pb::Reaction::Stub*> stubs_;  // per stream
  std::vector<std::unique_ptr<BenchStream>> streams_;
  int finished_ = 0;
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
    absl::MutexLock lock(&shared->mu);
    ++shared->started;
  } else if (resp.has_frame()) {
    const pb::FollowerFrame& f = resp.frame();
    ++t->received;
    t->dropped = static_cast<int64_t>(f.dropped_total());
    const int64_t seq = static_cast<int64_t>(f.seq());
    if (seq >= plan.warm && seq < plan.total()) {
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
  LatencyHistogram e2e, server, send_lag;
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
  if (o.engine == BenchEngine::kHttp2) return internal::RunBenchHttp2(o, plan);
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
  if (!r.first_error.empty()) absl::StrAppend(&out, "first error: ", r.first_error, "\n");
  return out;
}

}  // namespace mixmatch::client
