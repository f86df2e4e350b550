#include "server/callback_threads.h"

#include <algorithm>

#include "absl/synchronization/mutex.h"
#include "grpc/support/cpu.h"

namespace mixmatch::server {

// Shared with the callbacks, which may outlive the CallbackThreadParking by a few instructions.
struct CallbackThreadParking::State {
  absl::Mutex mu;
  int waiting ABSL_GUARDED_BY(mu) = 0;   // callbacks parked now
  int returned ABSL_GUARDED_BY(mu) = 0;  // callbacks that let go
  bool release ABSL_GUARDED_BY(mu) = false;
};

struct CallbackThreadParking::Call {
  grpc::ClientContext ctx;
  grpc::ByteBuffer request, response;
};

int GrpcCallbackThreads() { return std::clamp(static_cast<int>(gpr_cpu_num_cores() / 2), 2, 16); }

int CallbackThreadsToKeep(int requested) {
  const int started = GrpcCallbackThreads();
  return requested > 0 ? std::min(requested, started) : started;
}

CallbackThreadParking::CallbackThreadParking(grpc::Server* server, int count,
                                             absl::Duration timeout)
    : state_(std::make_shared<State>()) {
  if (count <= 0) return;
  channel_ = server->InProcessChannel(grpc::ChannelArguments());
  stub_ = std::make_unique<grpc::GenericStub>(channel_);
  for (int i = 0; i < count; ++i) {
    calls_.push_back(std::make_unique<Call>());
    Call* c = calls_.back().get();
    grpc::Slice empty("");
    c->request = grpc::ByteBuffer(&empty, 1);  // a message must be set, even an empty one
    stub_->UnaryCall(&c->ctx, "/mixmatch.internal.CallbackThreadParking/Park", grpc::StubOptions(),
                     &c->request, &c->response, [state = state_](const grpc::Status&) {
                       absl::MutexLock lock(&state->mu);
                       ++state->waiting;
                       state->mu.Await(absl::Condition(&state->release));
                       --state->waiting;
                       ++state->returned;
                     });
    // One at a time: a second call's callback must find this thread busy, not run after it.
    absl::MutexLock lock(&state_->mu);
    const int want = i + 1;
    auto all_parked = [this, want]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(state_->mu) {
      return state_->waiting >= want;
    };
    if (!state_->mu.AwaitWithTimeout(absl::Condition(&all_parked), timeout)) break;
    parked_ = want;
  }
}

CallbackThreadParking::~CallbackThreadParking() {
  Release();
  absl::MutexLock lock(&state_->mu);
  const int n = static_cast<int>(calls_.size());
  auto all_returned = [this, n]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(state_->mu) {
    return state_->returned >= n;
  };
  // Callbacks that have not run yet return at once when gRPC runs them: its callback threads
  // live on until the server object and this channel are gone, even after Shutdown().
  state_->mu.Await(absl::Condition(&all_returned));
}

void CallbackThreadParking::Release() {
  absl::MutexLock lock(&state_->mu);
  state_->release = true;
}

}  // namespace mixmatch::server
