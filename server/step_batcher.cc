#include "server/step_batcher.h"

#include <pthread.h>
#include <sched.h>

#include <chrono>
#include <cstring>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"

namespace mixmatch::server {

StepBatcher::StepBatcher(const BatcherOptions& options, Metrics* metrics)
    : options_(options), metrics_(metrics) {
  for (int i = 0; i < std::max(1, options_.threads); ++i) {
    workers_.emplace_back([this] { Work(); });
    if (options_.realtime && priority_status_.ok()) {
      sched_param param{};
      param.sched_priority = 1;
      const int err = pthread_setschedparam(workers_.back().native_handle(), SCHED_FIFO, &param);
      if (err != 0) {
        priority_status_ = absl::PermissionDeniedError(
            absl::StrCat("SCHED_FIFO for the step workers: ", std::strerror(err),
                         " (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= 1)"));
      }
    }
  }
  if (!priority_status_.ok()) {  // all workers alike: back to normal priority
    sched_param param{};
    for (std::thread& t : workers_) pthread_setschedparam(t.native_handle(), SCHED_OTHER, &param);
  }
}

StepBatcher::~StepBatcher() {
  {
    absl::MutexLock lock(&mu_);
    stop_ = true;
  }
  for (std::thread& t : workers_) t.join();
  absl::MutexLock lock(&mu_);
  ready_.clear();
}

void StepBatcher::Submit(std::shared_ptr<StepClient> client) {
  absl::MutexLock lock(&mu_);
  ready_.push_back(std::move(client));
}

void StepBatcher::Attach() {
  absl::MutexLock lock(&mu_);
  ++attached_;
}

void StepBatcher::Detach() {
  absl::MutexLock lock(&mu_);
  --attached_;
}

int64_t StepBatcher::steps() const {
  absl::MutexLock lock(&mu_);
  return steps_;
}

int64_t StepBatcher::max_batch_seen() const {
  absl::MutexLock lock(&mu_);
  return max_batch_seen_;
}

void StepBatcher::Work() {
  gan::GeneratorScratch scratch;  // this worker's own buffers
  std::vector<std::shared_ptr<StepClient>> batch;
  const size_t max_batch = std::max(1, options_.max_batch);
  for (;;) {
    {
      absl::MutexLock lock(&mu_);
      auto ready_or_stop = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return stop_ || !ready_.empty();
      };
      mu_.Await(absl::Condition(&ready_or_stop));
      if (stop_) return;
      // Bounded wait for the batch to fill, while some attached client could still arrive.
      auto full_or_stop = [this, max_batch]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        const auto queued = static_cast<int64_t>(ready_.size());
        return stop_ || ready_.size() >= max_batch || queued + stepping_ >= attached_;
      };
      if (options_.max_wait > absl::ZeroDuration()) {
        mu_.AwaitWithTimeout(absl::Condition(&full_or_stop), options_.max_wait);
      }
      if (stop_) return;
      while (!ready_.empty() && batch.size() < max_batch) {
        batch.push_back(std::move(ready_.front()));
        ready_.pop_front();
      }
      stepping_ += static_cast<int64_t>(batch.size());
    }
    Run(&batch, &scratch);
    {
      absl::MutexLock lock(&mu_);
      stepping_ -= static_cast<int64_t>(batch.size());
    }
    batch.clear();
  }
}

void StepBatcher::Run(std::vector<std::shared_ptr<StepClient>>* batch,
                      gan::GeneratorScratch* scratch) {
  const auto start = std::chrono::steady_clock::now();
  // Group ticks by model; flushes run alone.
  struct Group {
    std::vector<size_t> clients;  // indices into *batch
    std::vector<gan::GeneratorState*> states;
    nn::Mat frames;  // (n, 3J)
  };
  std::map<const gan::GeneratorStepper*, Group> groups;
  std::vector<std::pair<size_t, gan::GeneratorState*>> flushes;
  std::vector<size_t> again;
  for (size_t b = 0; b < batch->size(); ++b) {
    StepClient* c = (*batch)[b].get();
    const gan::GeneratorStepper& stepper = c->stepper();
    StepWork work = c->TakeStep();
    if (work.kind == StepWork::Kind::kNone) continue;
    if (work.kind == StepWork::Kind::kFlush) {
      flushes.emplace_back(b, work.state);
      continue;
    }
    const int width = 3 * stepper.config().num_joints;
    if (static_cast<int>(work.frame.size()) != width) {  // a client's bug, not a crash
      const absl::Status bad = absl::InternalError(
          absl::StrCat("step: a frame of ", work.frame.size(), " values for a model of ", width));
      if (c->StepDone(bad, {}, StepWork::Kind::kTick)) again.push_back(b);
      continue;
    }
    Group& g = groups[&stepper];
    g.clients.push_back(b);
    g.states.push_back(work.state);
    g.frames.conservativeResize(static_cast<int>(g.clients.size()), width);
    g.frames.row(g.frames.rows() - 1) = Eigen::Map<const nn::Mat>(work.frame.data(), 1, width);
  }
  nn::Mat followers;
  std::vector<uint8_t> ready;
  int64_t stepped = 0;
  for (auto& [stepper, g] : groups) {
    const absl::Status s = stepper->PushBatch(g.frames, g.states, scratch, &followers, &ready);
    stepped += static_cast<int64_t>(g.clients.size());
    for (size_t i = 0; i < g.clients.size(); ++i) {
      std::vector<const float*> out;
      if (s.ok() && ready[i]) out.push_back(followers.row(static_cast<int>(i)).data());
      if ((*batch)[g.clients[i]]->StepDone(s, out, StepWork::Kind::kTick)) {
        again.push_back(g.clients[i]);
      }
    }
  }
  for (auto& [b, state] : flushes) {
    StepClient* client = (*batch)[b].get();
    std::vector<nn::Mat> frames;
    absl::Status status;
    for (;;) {
      nn::Mat f;
      auto more = client->stepper().Flush(state, scratch, &f);
      if (!more.ok()) {
        status = more.status();
        break;
      }
      if (!*more) break;
      frames.push_back(std::move(f));
    }
    std::vector<const float*> out;
    for (const nn::Mat& f : frames) out.push_back(f.data());
    if (client->StepDone(status, out, StepWork::Kind::kFlush)) again.push_back(b);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (metrics_ != nullptr && stepped > 0) {
    metrics_->step_seconds().Observe(seconds);
    metrics_->batch_size().Observe(static_cast<double>(stepped));
  }
  absl::MutexLock lock(&mu_);
  if (stepped > 0) {
    ++steps_;
    max_batch_seen_ = std::max(max_batch_seen_, stepped);
  }
  // Requeue clients with more work (they stay alive: `batch` still holds them).
  for (size_t b : again) ready_.push_back((*batch)[b]);
}

}  // namespace mixmatch::server
