// mixmatch.v1.Reaction: ListModels, DescribeModel, Generate (on the work queue) and
// StreamReaction (stream_reactor.cc).
#include <chrono>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "server/requests.h"
#include "server/server_impl.h"
#include "server/stream_reactor.h"

namespace mixmatch::server {
namespace {

namespace pb = ::mixmatch::v1;

void FillDescription(const LoadedModel& m, const VersionMap& versions,
                     const VersionLoadStatus& load, pb::ModelDescription* d) {
  d->set_checkpoint_sha256(m.checkpoint_sha256);
  d->set_load_ok(load.ok);
  d->set_last_load_error(load.error);
  d->set_last_load_attempt_unix_ms(load.attempt_unix_ms);
  d->set_name(m.name);
  d->set_version(m.version);
  for (const auto& [v, unused] : versions) d->add_versions(v);
  d->set_is_default(!versions.empty() && versions.rbegin()->first == m.version);
  d->set_variant(m.online() ? pb::VARIANT_ONLINE : pb::VARIANT_OFFLINE);
  pb::Skeleton* sk = d->mutable_skeleton();
  sk->set_name(m.skeleton->name());
  for (const std::string& n : m.skeleton->joint_names()) sk->add_joint_names(n);
  for (int p : m.skeleton->parents()) sk->add_parents(p);
  const auto& parts = m.config.generator.parts;
  for (size_t k = 0; k < parts.size(); ++k) {
    pb::BodyPart* part = sk->add_parts();
    part->set_name(k < m.skeleton->parts().size() ? m.skeleton->parts()[k].name
                                                  : absl::StrCat("part", k));
    for (int j : parts[k]) part->add_joints(j);
  }
  for (const std::string& c : m.class_names) d->add_class_names(c);
  d->set_native_fps(m.native_fps);
  d->set_window(m.config.generator.window);
  d->set_lookahead(m.config.generator.lookahead);
  d->set_units(m.units == Units::kSbuRaw ? "sbu_raw" : "metres");
  d->set_card(m.card);
  d->set_checkpoint(m.checkpoint);
  d->set_loaded_unix_ms(m.loaded_unix_ms);
  d->set_streamable(m.streamable());
  d->set_heading(HeadingName(m.spec.heading));
  d->set_needs_follower_start(m.needs_follower_start());
  d->set_starts_at_follower_start(m.spec.origin_at_follower_start);
  // Exact bones need metric units (TrainConfig::Validate), so rest_bones are metres.
  for (float v : m.config.generator.rest_bones) d->add_rest_bone_lengths(v);
}

class ReactionServiceImpl final : public pb::Reaction::CallbackService {
 public:
  explicit ReactionServiceImpl(ReactionServer::Impl* impl) : impl_(impl) {}

  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* ctx,
                                       const pb::ListModelsRequest* /*req*/,
                                       pb::ListModelsResponse* resp) override {
    const int64_t start = NowNs();
    grpc::Status status = ToGrpc(impl_->Authorize(ctx, false));
    if (!status.ok()) {
    } else if (!impl_->registry.loaded()) {
      status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading");
    } else {
      const auto set = impl_->registry.Snapshot();
      for (const auto& [name, versions] : *set) {
        for (const auto& [v, m] : versions) {
          FillDescription(*m, versions, impl_->registry.LoadStatus(name, v), resp->add_models());
        }
      }
    }
    return Done(ctx, "ListModels", start, status);
  }

  grpc::ServerUnaryReactor* DescribeModel(grpc::CallbackServerContext* ctx,
                                          const pb::DescribeModelRequest* req,
                                          pb::ModelDescription* resp) override {
    const int64_t start = NowNs();
    grpc::Status status = ToGrpc(impl_->Authorize(ctx, false));
    if (!status.ok()) {
    } else if (!impl_->registry.loaded()) {
      status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading");
    } else if (req->model().name().empty()) {
      status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "model.name: empty");
    } else {
      auto m = impl_->registry.Find(req->model().name(), req->model().version());
      if (!m.ok()) {
        status = ToGrpc(m.status());
      } else {
        const auto set = impl_->registry.Snapshot();
        auto it = set->find((*m)->name);
        FillDescription(**m, it == set->end() ? VersionMap() : it->second,
                        impl_->registry.LoadStatus((*m)->name, (*m)->version), resp);
      }
    }
    return Done(ctx, "DescribeModel", start, status);
  }

  grpc::ServerUnaryReactor* Generate(grpc::CallbackServerContext* ctx,
                                     const pb::GenerateRequest* req,
                                     pb::GenerateResponse* resp) override {
    const int64_t start = NowNs();
    if (auto s = impl_->Authorize(ctx, false); !s.ok()) {
      return Done(ctx, "Generate", start, ToGrpc(s));
    }
    if (impl_->draining) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is draining"));
    }
    if (!impl_->registry.loaded()) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::UNAVAILABLE, "models are loading"));
    }
    if (req->model().name().empty()) {
      return Done(ctx, "Generate", start,
                  grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "model.name: empty"));
    }
    auto m = impl_->registry.Find(req->model().name(), req->model().version());
    if (!m.ok()) return Done(ctx, "Generate", start, ToGrpc(m.status()));
    // Bounded: beyond --max-generate-queue waiting calls the server answers at once instead
    // of building a backlog that its clients have long given up on.
    if (impl_->generate_queued.fetch_add(1) >= impl_->options.generate.max_generate_queue) {
      impl_->generate_queued.fetch_sub(1);
      impl_->metrics.generate_rejected().Increment();
      return Done(
          ctx, "Generate", start,
          grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                       absl::StrCat("Generate: ", impl_->options.generate.max_generate_queue,
                                    " calls are already waiting (--max-generate-queue); "
                                    "retry later")));
    }
    impl_->metrics.generate_queued().Increment();
    grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
    auto finish = [this, reactor, resp, start](const grpc::Status& gs) {
      resp->set_server_seconds((NowNs() - start) * 1e-9);
      impl_->metrics.RpcDone("Generate", CodeName(gs.error_code()), (NowNs() - start) * 1e-9);
      reactor->Finish(gs);
    };
    auto dequeued = [this] {
      impl_->generate_queued.fetch_sub(1);
      impl_->metrics.generate_queued().Decrement();
    };
    // Inference runs on the work queue, never in the reaction.
    impl_->work->Submit(
        [ctx, req, resp, finish, dequeued, options = &impl_->options, model = *m] {
          dequeued();
          // A call its client abandoned while it waited is not run (the work would be lost).
          if (ctx->IsCancelled()) {
            return finish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled while queued"));
          }
          if (ctx->deadline() <= std::chrono::system_clock::now()) {
            return finish(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                                       "the deadline passed while the call was queued"));
          }
          if (options->before_generate) options->before_generate();
          finish(ToGrpc(RunGenerate(
              *model, *req,
              GenerateLimits{options->generate.max_generate_frames, options->max_coordinate}, resp,
              [ctx] { return ctx->IsCancelled(); })));
        },
        [finish, dequeued] {
          dequeued();
          finish(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                              "server is shutting down: the Generate call was still queued"));
        });
    return reactor;
  }

  grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse>* StreamReaction(
      grpc::CallbackServerContext* ctx) override {
    return StartStreamReactor(impl_, ctx);
  }

 private:
  grpc::ServerUnaryReactor* Done(grpc::CallbackServerContext* ctx, const char* method,
                                 int64_t start, const grpc::Status& status) {
    impl_->metrics.RpcDone(method, CodeName(status.error_code()), (NowNs() - start) * 1e-9);
    grpc::ServerUnaryReactor* r = ctx->DefaultReactor();
    r->Finish(status);
    return r;
  }

  ReactionServer::Impl* const impl_;
};

}  // namespace

std::unique_ptr<grpc::Service> NewReactionService(ReactionServer::Impl* impl) {
  return std::make_unique<ReactionServiceImpl>(impl);
}

}  // namespace mixmatch::server
