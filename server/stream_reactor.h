// One StreamReaction call (stream_reactor.cc): reads leader frames, feeds its session's ticks
// to the step batcher, writes follower frames and resume points, and ends with one status. Its
// lifecycle is a named state machine drawn in stream_reactor.cc.
//
// The server keeps a StreamControl handle on each running stream, for the idle reaper and the
// drain; everything else happens in gRPC's reactions and the batcher's callbacks.
#ifndef MIXMATCH_SERVER_STREAM_REACTOR_H_
#define MIXMATCH_SERVER_STREAM_REACTOR_H_

#include <cstdint>

#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "server/server.h"

namespace mixmatch::server {

// Thread-safe; each call takes the stream's lock.
class StreamControl {
 public:
  virtual ~StreamControl() = default;
  // Ends the stream with DEADLINE_EXCEEDED when its last activity is older than the idle
  // timeout (StreamLimits::idle_timeout) at `now_ns` (steady clock).
  virtual void Expire(int64_t now_ns) = 0;
  // Ends the stream now with `status` (the drain's deadline); no-op once it has ended.
  virtual void Cut(const grpc::Status& status) = 0;
  // The drain's start: a stream that asked for resume points gets a final one (as soon as no
  // step of it is in flight) and then ends UNAVAILABLE; one without a frame yet ends at once.
  // False for a stream that did not ask (it runs on to the drain's deadline).
  virtual bool EndWithResumePoint() = 0;
};

// Starts serving one StreamReaction call of `impl`'s server. The reactor owns itself (gRPC
// holds it until OnDone) and registers with impl's sessions when it is admitted.
grpc::ServerBidiReactor<::mixmatch::v1::StreamRequest, ::mixmatch::v1::StreamResponse>*
StartStreamReactor(ReactionServer::Impl* impl, grpc::CallbackServerContext* ctx);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_STREAM_REACTOR_H_
