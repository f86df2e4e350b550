// mixmatch.v1.Admin: ReloadModels (an admin token's; the reload runs on the work queue).
#include <memory>
#include <string>

#include "mixmatch/v1/reaction.grpc.pb.h"
#include "server/server_impl.h"

namespace mixmatch::server {
namespace {

namespace pb = ::mixmatch::v1;

class AdminServiceImpl final : public pb::Admin::CallbackService {
 public:
  explicit AdminServiceImpl(ReactionServer::Impl* impl) : impl_(impl) {}

  grpc::ServerUnaryReactor* ReloadModels(grpc::CallbackServerContext* ctx,
                                         const pb::ReloadModelsRequest* /*req*/,
                                         pb::ReloadModelsResponse* resp) override {
    const int64_t start = NowNs();
    grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
    if (auto s = impl_->Authorize(ctx, /*admin=*/true); !s.ok()) {
      impl_->metrics.RpcDone("ReloadModels", CodeName(ToGrpc(s).error_code()), 0);
      reactor->Finish(ToGrpc(s));
      return reactor;
    }
    impl_->work->Submit(
        [this, reactor, resp, start] {  // file I/O: off the reaction
          auto results = impl_->Reload();
          grpc::Status status;
          if (!results.ok()) {
            status = ToGrpc(results.status());
          } else {
            for (const LoadResult& r : *results) {
              pb::ModelLoadResult* out = resp->add_results();
              out->set_name(r.name);
              out->set_version(r.version);
              out->set_ok(r.status.ok());
              out->set_error(std::string(r.status.message()));
              out->set_kept_previous(r.kept_previous);
            }
            resp->set_loaded(impl_->registry.num_loaded());
          }
          impl_->metrics.RpcDone("ReloadModels", CodeName(status.error_code()),
                                 (NowNs() - start) * 1e-9);
          reactor->Finish(status);
        },
        [this, reactor, start] {
          const grpc::Status status(grpc::StatusCode::UNAVAILABLE,
                                    "server is shutting down: the reload was still queued");
          impl_->metrics.RpcDone("ReloadModels", CodeName(status.error_code()),
                                 (NowNs() - start) * 1e-9);
          reactor->Finish(status);
        });
    return reactor;
  }

 private:
  ReactionServer::Impl* const impl_;
};

}  // namespace

std::unique_ptr<grpc::Service> NewAdminService(ReactionServer::Impl* impl) {
  return std::make_unique<AdminServiceImpl>(impl);
}

}  // namespace mixmatch::server
