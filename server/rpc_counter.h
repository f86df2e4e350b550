// Counts the RPCs that no handler of this server counts itself: health checks, reflection,
// the Augmentation service (gRPC's synchronous API) and calls gRPC ends before a handler sees
// them. A server interceptor sees the status each call sends; the Reaction and Admin handlers
// count their own calls (with the session's duration), so their methods are left out here.
// Everything lands in mixmatch_rpcs_total{method, code} and mixmatch_rpc_duration_seconds.
#ifndef MIXMATCH_SERVER_RPC_COUNTER_H_
#define MIXMATCH_SERVER_RPC_COUNTER_H_

#include <memory>

#include "grpcpp/support/server_interceptor.h"
#include "server/metrics.h"

namespace mixmatch::server {

// REQUIRES: `metrics` outlives the server the factory is installed in.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> MakeRpcCounter(
    Metrics* metrics);

}  // namespace mixmatch::server

#endif  // MIXMATCH_SERVER_RPC_COUNTER_H_
