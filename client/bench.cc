#include "client/bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/support/channel_arguments.h"

namespace mixmatch::client {
namespace {

using Clock = std::chrono::steady_clock;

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

// Counts streams that started and ended; the bench waits on it.
struct Tracker {
  absl::Mutex mu;
  int started ABSL_GUARDED_BY(mu) = 0;
  int done ABSL_GUARDED_BY(mu) = 0;
  std::atomic<int> failed{0};
};

// One session. Callbacks run on gRPC's threads; Due and Close on the pacing thread.
class BenchStream final : public grpc::ClientBidiReactor<pb::StreamRequest, pb::StreamResponse> {
 public:
  BenchStream(const BenchOptions& o, Tracker* tracker, int64_t warm_frames, int64_t measured_frames)
      : o_(o), tracker_(tracker), warm_(warm_frames), measured_(measured_frames) {
    period_ns_ = static_cast<int64_t>(1e9 / o.fps);
  }

  void Start(pb::Reaction::Stub* stub, int index) {
    ctx_.set_deadline(std::chrono::system_clock::now() +
                      std::chrono::microseconds(absl::ToInt64Microseconds(
                          o_.setup_timeout + o_.warmup + o_.duration + absl::Seconds(60))));
    if (!o_.connect.token.empty()) ctx_.AddMetadata("authorization", "Bearer " + o_.connect.token);
    pb::SessionConfig* c = config_.mutable_config();
    c->mutable_model()->set_name(o_.model);
    c->mutable_model()->set_version(o_.version);
    *c->mutable_label() = o_.label;
    c->set_fps(o_.fps);
    c->set_resample(o_.resample);
    c->set_client_id(absl::StrCat("mixmatch-bench-", index));
    pb::LeaderFrame* f = frame_.mutable_frame();
    f->mutable_pose()->mutable_positions()->Resize(static_cast<int>(o_.leader.cols()), 0.f);
    stub->async()->StreamReaction(&ctx_, this);
    AddHold();  // the write side; released when writing ends (see ReleaseWrites)
    {
      absl::MutexLock lock(&mu_);
      in_flight_ = true;
    }
    StartWrite(&config_);
    StartRead(&resp_);
    StartCall();
  }

  // Frame k is due at first_due + k * period. Set before the first Due.
  void SetSchedule(Clock::time_point first_due) {
    first_due_ns_.store(first_due.time_since_epoch().count(), std::memory_order_release);
  }

  // Frames [0, count) are due now.
  void Due(int64_t count) {
    absl::MutexLock lock(&mu_);
    due_ = count;
    TrySendLocked();
  }

  // No more frames: WritesDone after the last one.
  void Close() {
    absl::MutexLock lock(&mu_);
    closing_ = true;
    TrySendLocked();
  }

  void Cancel() { ctx_.TryCancel(); }

  void OnWriteDone(bool ok) override {
    bool release = false;
    {
      absl::MutexLock lock(&mu_);
      in_flight_ = false;
      if (!ok) {
        write_closed_ = true;
        release = true;
      } else {
        TrySendLocked();
      }
    }
    if (release) RemoveHold();
  }

  void OnWritesDoneDone(bool /*ok*/) override {
    {
      absl::MutexLock lock(&mu_);
      write_closed_ = true;
      in_flight_ = false;
    }
    RemoveHold();
  }

  void OnReadDone(bool ok) override {
    if (!ok) return;  // the call is over; OnDone follows
    const int64_t now = Clock::now().time_since_epoch().count();
    if (resp_.has_started()) {
      absl::MutexLock lock(&tracker_->mu);
      ++tracker_->started;
    } else if (resp_.has_frame()) {
      const pb::FollowerFrame& f = resp_.frame();
      ++received_;
      dropped_ = static_cast<int64_t>(f.dropped_total());
      const int64_t seq = static_cast<int64_t>(f.seq());
      if (seq >= warm_ && seq < warm_ + measured_) {
        const int64_t due = first_due_ns_.load(std::memory_order_acquire) + seq * period_ns_;
        e2e_.Add(static_cast<double>(now - due) * 1e-9);
        server_.Add(f.server_latency_seconds());
      }
    }
    StartRead(&resp_);
  }

  void OnDone(const grpc::Status& s) override {
    status_ = s;
    if (!s.ok()) tracker_->failed.fetch_add(1);
    absl::MutexLock lock(&tracker_->mu);
    ++tracker_->done;
  }

  // After OnDone only.
  const grpc::Status& status() const { return status_; }
  int64_t sent() {
    absl::MutexLock lock(&mu_);
    return sent_;
  }
  int64_t late() {
    absl::MutexLock lock(&mu_);
    return late_;
  }
  LatencyHistogram send_lag() {
    absl::MutexLock lock(&mu_);
    return send_lag_;
  }
  int64_t received() const { return received_; }
  int64_t dropped() const { return dropped_; }
  const LatencyHistogram& e2e() const { return e2e_; }
  const LatencyHistogram& server() const { return server_; }

 private:
  void TrySendLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (write_closed_ || in_flight_) return;
    if (next_ < due_) {
      const int64_t T = o_.leader.rows();
      const float* row = o_.leader.row(next_ % T).data();
      pb::LeaderFrame* f = frame_.mutable_frame();
      f->set_seq(static_cast<uint64_t>(next_));
      f->set_timestamp(static_cast<double>(next_) / o_.fps);
      std::copy(row, row + o_.leader.cols(),
                f->mutable_pose()->mutable_positions()->mutable_data());
      const int64_t now = Clock::now().time_since_epoch().count();
      const int64_t due = first_due_ns_.load(std::memory_order_acquire) + next_ * period_ns_;
      if (now > due + period_ns_) ++late_;
      if (next_ >= warm_ && next_ < warm_ + measured_) {
        send_lag_.Add(static_cast<double>(std::max<int64_t>(0, now - due)) * 1e-9);
      }
      ++next_;
      ++sent_;
      in_flight_ = true;
      StartWrite(&frame_);
    } else if (closing_) {
      in_flight_ = true;
      StartWritesDone();
    }
  }

  const BenchOptions& o_;
  Tracker* const tracker_;
  const int64_t warm_, measured_;
  int64_t period_ns_ = 0;
  std::atomic<int64_t> first_due_ns_{0};
  grpc::ClientContext ctx_;
  pb::StreamRequest config_;
  pb::StreamRequest frame_;  // reused; written only while no write is in flight
  pb::StreamResponse resp_;  // reused; one read in flight

  absl::Mutex mu_;
  bool in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool write_closed_ ABSL_GUARDED_BY(mu_) = false;
  bool closing_ ABSL_GUARDED_BY(mu_) = false;
  int64_t due_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t next_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t sent_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t late_ ABSL_GUARDED_BY(mu_) = 0;
  LatencyHistogram send_lag_ ABSL_GUARDED_BY(mu_);

  // Read side: touched only by OnReadDone (one at a time), read after OnDone.
  int64_t received_ = 0, dropped_ = 0;
  LatencyHistogram e2e_, server_;
  grpc::Status status_;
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

absl::StatusOr<BenchResult> RunBench(const BenchOptions& o) {
  if (o.streams < 1) return absl::InvalidArgumentError("--streams must be >= 1");
  if (!(o.fps > 0) || o.fps > 10000)
    return absl::InvalidArgumentError("--fps must be in (0, 10000]");
  if (o.duration <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("--duration must be positive");
  }
  if (o.leader.rows() == 0 || o.leader.cols() == 0) {
    return absl::InvalidArgumentError("bench: empty leader motion");
  }
  auto creds = MakeCredentials(o.connect);
  if (!creds.ok()) return creds.status();
  const int N = o.streams;
  const int C = o.connections > 0 ? std::min(o.connections, N) : std::max(1, (N + 15) / 16);
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<pb::Reaction::Stub>> stubs;
  for (int c = 0; c < C; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection per channel
    channels.push_back(grpc::CreateCustomChannel(o.target, *creds, args));
    stubs.push_back(pb::Reaction::NewStub(channels.back()));
  }
  const int64_t warm = static_cast<int64_t>(std::ceil(absl::ToDoubleSeconds(o.warmup) * o.fps));
  const int64_t measured = std::max<int64_t>(
      1, static_cast<int64_t>(std::llround(absl::ToDoubleSeconds(o.duration) * o.fps)));
  const int64_t total = warm + measured;

  Tracker tracker;
  std::vector<std::unique_ptr<BenchStream>> streams;
  streams.reserve(N);
  for (int i = 0; i < N; ++i) {
    streams.push_back(std::make_unique<BenchStream>(o, &tracker, warm, measured));
    streams.back()->Start(stubs[i % C].get(), i);
  }
  // Every stream started (or failed) before the clock starts.
  {
    absl::MutexLock lock(&tracker.mu);
    auto all_settled = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(tracker.mu) {
      return tracker.started + tracker.failed.load() >= N;
    };
    tracker.mu.AwaitWithTimeout(absl::Condition(&all_settled), o.setup_timeout);
  }
  const std::chrono::nanoseconds step(static_cast<int64_t>(1e9 / o.fps / N));
  const std::chrono::nanoseconds tick(absl::ToInt64Nanoseconds(o.pace_tick));
  const Clock::time_point t0 = Clock::now() + std::chrono::milliseconds(20);
  for (int i = 0; i < N; ++i) streams[i]->SetSchedule(t0 + i * step);

  // Pacing: event j is frame j / N of stream j % N, due at t0 + j * step. Pacer p of P starts
  // the writes of streams s with s % P == p (a write runs the sender's side of the syscall
  // inline, so one thread alone falls behind at a few hundred streams).
  int started_now;
  {
    absl::MutexLock lock(&tracker.mu);
    started_now = tracker.started;
  }
  if (started_now > 0) {
    const int64_t events = total * N;
    const int P = std::max(1, std::min(o.pacers, N));
    auto pace = [&](int p) {
      int64_t j = 0;
      while (j < events && tracker.failed.load() < N) {
        const Clock::time_point now = Clock::now();
        const int64_t jmax = now < t0 ? 0 : std::min<int64_t>(events, (now - t0) / step + 1);
        for (; j < jmax; ++j) {
          if ((j % N) % P == p) streams[j % N]->Due(j / N + 1);
        }
        if (j < events) std::this_thread::sleep_until(std::max(t0 + j * step, now + tick));
      }
    };
    std::vector<std::thread> pacers;
    for (int p = 1; p < P; ++p) pacers.emplace_back(pace, p);
    pace(0);
    for (std::thread& t : pacers) t.join();
  }
  const Clock::time_point paced_end = Clock::now();
  for (auto& s : streams) s->Close();
  {
    absl::MutexLock lock(&tracker.mu);
    auto all_done = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(tracker.mu) { return tracker.done >= N; };
    if (!tracker.mu.AwaitWithTimeout(absl::Condition(&all_done), absl::Seconds(30))) {
      tracker.mu.Unlock();
      for (auto& s : streams) s->Cancel();
      tracker.mu.Lock();
      tracker.mu.Await(absl::Condition(&all_done));
    }
  }
  (void)paced_end;

  BenchResult r;
  r.streams = N;
  r.connections = C;
  r.fps = o.fps;
  r.seconds = static_cast<double>(measured) / o.fps;
  {
    absl::MutexLock lock(&tracker.mu);
    r.streams_started = tracker.started;
  }
  LatencyHistogram e2e, server, send_lag;
  for (auto& s : streams) {
    if (!s->status().ok()) {
      ++r.streams_failed;
      if (r.first_error.empty()) {
        r.first_error = absl::StrCat(
            absl::StatusCodeToString(static_cast<absl::StatusCode>(s->status().error_code())), ": ",
            s->status().error_message());
      }
    }
    r.sent += s->sent();
    r.received += s->received();
    r.dropped += s->dropped();
    r.late_sends += s->late();
    e2e.Merge(s->e2e());
    server.Merge(s->server());
    send_lag.Merge(s->send_lag());
  }
  r.unanswered = std::max<int64_t>(0, r.sent - r.received - r.dropped);
  r.measured = e2e.count();
  r.achieved_fps = static_cast<double>(r.measured) / r.seconds / N;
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
      "streams %d (started %d, failed %d) over %d connections at %g fps for %.1f s\n", r.streams,
      r.streams_started, r.streams_failed, r.connections, r.fps, r.seconds);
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
