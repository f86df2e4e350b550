// A fixed pool of threads running queued closures: where the service sends work that must not
// run inside a gRPC reaction (Generate's inference, reload's file I/O).
//
// Every item has a `run` and a `drop`: an item still queued when the queue closes is dropped
// (its `drop` runs instead, e.g. to answer the call UNAVAILABLE), so that shutdown waits for
// the items already running only, never for a backlog.
//
// Thread safety: all methods are thread-safe. The destructor closes, then joins.
#ifndef MIXMATCH_SERVER_WORK_QUEUE_H_
#define MIXMATCH_SERVER_WORK_QUEUE_H_

#include <deque>
#include <functional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace mixmatch::server {

class WorkQueue {
 public:
  explicit WorkQueue(int threads) {
    for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { Run(); });
  }
  ~WorkQueue() {
    Close();
    for (std::thread& t : threads_) t.join();
  }
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;

  // Queues `run`; when the queue is closed, `drop` runs at once instead (on this thread).
  void Submit(std::function<void()> run, std::function<void()> drop) ABSL_LOCKS_EXCLUDED(mu_) {
    {
      absl::MutexLock lock(&mu_);
      if (!closed_) {
        queue_.push_back({std::move(run), std::move(drop)});
        return;
      }
    }
    if (drop) drop();
  }

  // Items waiting (not yet running).
  int queued() const ABSL_LOCKS_EXCLUDED(mu_) {
    absl::MutexLock lock(&mu_);
    return static_cast<int>(queue_.size());
  }

  // Drops every queued item (their `drop` runs here) and refuses new ones; running items go
  // on. Idempotent.
  void Close() ABSL_LOCKS_EXCLUDED(mu_) {
    std::deque<Item> dropped;
    {
      absl::MutexLock lock(&mu_);
      closed_ = true;
      dropped.swap(queue_);
    }
    for (Item& item : dropped) {
      if (item.drop) item.drop();
    }
  }

 private:
  struct Item {
    std::function<void()> run, drop;
  };

  void Run() {
    for (;;) {
      Item item;
      {
        absl::MutexLock lock(&mu_);
        auto ready = [this]()
                         ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || !queue_.empty(); };
        mu_.Await(absl::Condition(&ready));
        if (queue_.empty()) return;  // closed, nothing left
        item = std::move(queue_.front());
        queue_.pop_front();
      }
      item.run();
    }
  }

  mutable absl::Mutex mu_;
  std::deque<Item> queue_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_WORK_QUEUE_H_
