// How many of gRPC's callback threads serve the server's RPCs (--callback-threads).
//
// gRPC 1.51 runs every callback-API reaction of the process (server and client side) on
// max(2, min(16, cores / 2)) threads of its own that take turns polling epoll: when the one
// polling wakes with work, it hands polling to another, which wakes too. That hand-off costs:
// with bench/stream_echo (a StreamReaction that answers each frame at once, no model) at 256
// streams x 90 fps on a 2-core VM, gRPC's work per frame was ~47 us of CPU with both threads
// and ~28 us with one (scripts/bench-echo.sh). gRPC has no setting for the count, so
// CallbackThreadParking holds the threads that are not wanted: each runs the completion
// callback of an in-process call (to a method no service implements, so no handler, metric
// or log sees it), which waits until Release(). The threads left poll and run every reaction;
// reactions never block (STYLE.md), so none holds them up.
//
// The default keeps them all. With one thread the server needs a third less CPU per frame,
// but every stall of that thread (a step worker or the host taking its core) stalls all
// streams, and it has no second thread to catch up with: on the development VM the end-to-end
// p99 at 256 streams was the same, and worse from 320 streams (server/README.md, Performance).
//
// Thread safety: Release() may be called from any thread, once or more.
#ifndef MIXMATCH_SERVER_CALLBACK_THREADS_H_
#define MIXMATCH_SERVER_CALLBACK_THREADS_H_

#include <memory>
#include <vector>

#include "absl/time/time.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"

namespace mixmatch::server {

// The number of callback threads gRPC 1.51 starts on this machine.
int GrpcCallbackThreads();

// The callback threads to keep for `requested` (--callback-threads): all for 0, otherwise
// min(requested, GrpcCallbackThreads()).
int CallbackThreadsToKeep(int requested);

class CallbackThreadParking {
 public:
  // Parks `count` callback threads (none for count <= 0) with calls over an in-process channel
  // of `server` (started), waiting up to `timeout` for each to be parked.
  CallbackThreadParking(grpc::Server* server, int count, absl::Duration timeout);
  ~CallbackThreadParking();  // Release(), then waits until every parked callback returned

  // How many threads were parked within the timeout.
  int parked() const { return parked_; }
  // Lets the parked threads go (before the server shuts down: gRPC joins them at the end).
  void Release();

 private:
  struct State;
  struct Call;
  std::shared_ptr<State> state_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<grpc::GenericStub> stub_;
  std::vector<std::unique_ptr<Call>> calls_;
  int parked_ = 0;
};

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_CALLBACK_THREADS_H_
