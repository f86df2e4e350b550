#include "server/rpc_counter.h"

#include <chrono>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/match.h"

namespace mixmatch::server {
namespace {

class RpcCounter final : public grpc::experimental::Interceptor {
 public:
  RpcCounter(Metrics* metrics, std::string method)
      : metrics_(metrics), method_(std::move(method)), start_(std::chrono::steady_clock::now()) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
      metrics_->RpcDone(method_,
                        absl::StatusCodeToString(
                            static_cast<absl::StatusCode>(methods->GetSendStatus().error_code())),
                        seconds);
    }
    methods->Proceed();
  }

 private:
  Metrics* const metrics_;
  const std::string method_;
  const std::chrono::steady_clock::time_point start_;
};

class RpcCounterFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RpcCounterFactory(Metrics* metrics) : metrics_(metrics) {}

  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    const absl::string_view full = info->method() != nullptr ? info->method() : "";
    // "/mixmatch.v1.Reaction/Generate": the handlers of these two services count themselves.
    if (absl::StartsWith(full, "/mixmatch.v1.Reaction/") ||
        absl::StartsWith(full, "/mixmatch.v1.Admin/")) {
      return nullptr;
    }
    // The method's last name, as the handlers' own counts use ("Check", "WatchJob").
    const size_t slash = full.rfind('/');
    const std::string method(slash == absl::string_view::npos ? full : full.substr(slash + 1));
    return new RpcCounter(metrics_, method.empty() ? "unknown" : method);
  }

 private:
  Metrics* const metrics_;
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> MakeRpcCounter(
    Metrics* metrics) {
  return std::make_unique<RpcCounterFactory>(metrics);
}

}  // namespace mixmatch::server
