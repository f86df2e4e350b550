// stream_echo: gRPC's own per-frame cost in the server, without the model: a Reaction service
// whose StreamReaction answers every leader frame at once with a follower frame (the leader's
// pose, same seq), and whose ListModels names one streamable SBU-skeleton model, so that
// `mixmatch bench` drives it as it drives mixmatch-server. It serves either with gRPC's
// callback API (what mixmatch-server uses; with --callback-threads N, gRPC's other callback
// threads are parked as mixmatch-server's --callback-threads does, server/callback_threads.h)
// or with the completion-queue API on --cq-threads threads polling one queue. No other
// service is registered (no health, no reflection), so no other thread of gRPC's polls.
//
//   stream_echo --api callback|async [--callback-threads N] [--cq-threads 1] [--port 0]
//
// E.g. with a server on port P: mixmatch --server 127.0.0.1:P --json bench --streams 256
// --fps 90 --duration 6 --engine http2 --pace-tick 250us, and the server's CPU time from
// /proc/PID/stat over the run, divided by frames_sent (scripts/bench-echo.sh does all this).
//
// Prints "listening on 127.0.0.1:PORT" and serves until SIGTERM or SIGINT. Figures only.
#include <csignal>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "model/data/skeleton.h"
#include "server/callback_threads.h"

namespace pb = ::mixmatch::v1;

namespace {

void Describe(pb::ListModelsResponse* r) {
  pb::ModelDescription* m = r->add_models();
  m->set_name("echo");
  m->set_version("1");
  m->add_versions("1");
  m->set_is_default(true);
  m->set_variant(pb::VARIANT_ONLINE);
  m->set_streamable(true);
  m->set_native_fps(90);
  for (const std::string& j : mixmatch::Skeleton::Sbu15().joint_names()) {
    m->mutable_skeleton()->add_joint_names(j);
  }
  for (const char* c :
       {"kicking", "pushing", "shaking_hands", "hugging", "exchanging", "punching"}) {
    m->add_class_names(c);
  }
}

// The answer to one request, or false for a request that gets none.
bool Answer(const pb::StreamRequest& req, pb::StreamResponse* resp) {
  resp->Clear();
  if (req.has_config()) {
    resp->mutable_started()->set_session_id("echo");
    resp->mutable_started()->set_model_name("echo");
    resp->mutable_started()->set_native_fps(90);
    return true;
  }
  if (!req.has_frame()) return false;
  pb::FollowerFrame* f = resp->mutable_frame();
  f->set_seq(req.frame().seq());
  f->set_timestamp(req.frame().timestamp());
  *f->mutable_pose() = req.frame().pose();
  return true;
}

// A stream's echo state, the same with either API: answers wait while a write is in flight.
class EchoState {
 public:
  void Read(const pb::StreamRequest& req) {
    pb::StreamResponse r;
    if (Answer(req, &r)) out_.push_back(std::move(r));
  }
  void ReadsDone() { reading_ = false; }
  void WriteDone(bool ok) {
    writing_ = false;
    if (!ok) out_.clear();
  }
  // Moves the next answer to *w when one waits and no write is in flight.
  bool TakeWrite(pb::StreamResponse* w) {
    if (writing_ || out_.empty()) return false;
    writing_ = true;
    *w = std::move(out_.front());
    out_.pop_front();
    return true;
  }
  // True once, when the client is done and every answer written.
  bool TakeFinish() {
    if (reading_ || writing_ || !out_.empty() || finished_) return false;
    finished_ = true;
    return true;
  }

 private:
  std::deque<pb::StreamResponse> out_;
  bool reading_ = true, writing_ = false, finished_ = false;
};

// Callback API ---------------------------------------------------------------------------

class EchoReactor final : public grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse> {
 public:
  EchoReactor() { StartRead(&req_); }

  void OnReadDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (!ok) {
      state_.ReadsDone();
      return Next();
    }
    state_.Read(req_);
    Next();  // the answer before the next read, as mixmatch-server does (server/server.cc)
    StartRead(&req_);
  }
  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mu_);
    state_.WriteDone(ok);
    Next();
  }
  void OnDone() override { delete this; }

 private:
  void Next() {
    if (state_.TakeWrite(&w_)) StartWrite(&w_);
    if (state_.TakeFinish()) Finish(grpc::Status::OK);
  }
  std::mutex mu_;
  pb::StreamRequest req_;
  pb::StreamResponse w_;
  EchoState state_;
};

class CallbackEcho final : public pb::Reaction::CallbackService {
  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* ctx,
                                       const pb::ListModelsRequest*,
                                       pb::ListModelsResponse* resp) override {
    Describe(resp);
    auto* r = ctx->DefaultReactor();
    r->Finish(grpc::Status::OK);
    return r;
  }
  grpc::ServerBidiReactor<pb::StreamRequest, pb::StreamResponse>* StreamReaction(
      grpc::CallbackServerContext*) override {
    return new EchoReactor;
  }
};

// Completion-queue API --------------------------------------------------------------------

// A tag: the call it belongs to and what completed.
struct Call;
struct Tag {
  Call* call;
  enum Kind { kNew, kRead, kWrite, kFinish } kind;
};

struct Call {
  virtual ~Call() = default;
  virtual void Proceed(Tag::Kind kind, bool ok) = 0;
};

class ListCall final : public Call {
 public:
  ListCall(pb::Reaction::AsyncService* s, grpc::ServerCompletionQueue* cq)
      : s_(s), cq_(cq), writer_(&ctx_) {
    s_->RequestListModels(&ctx_, &req_, &writer_, cq_, cq_, &new_);
  }
  void Proceed(Tag::Kind kind, bool ok) override {
    if (kind == Tag::kNew && ok) {
      new ListCall(s_, cq_);
      Describe(&resp_);
      writer_.Finish(resp_, grpc::Status::OK, &finish_);
      return;
    }
    delete this;
  }

 private:
  pb::Reaction::AsyncService* s_;
  grpc::ServerCompletionQueue* cq_;
  grpc::ServerContext ctx_;
  pb::ListModelsRequest req_;
  pb::ListModelsResponse resp_;
  grpc::ServerAsyncResponseWriter<pb::ListModelsResponse> writer_;
  Tag new_{this, Tag::kNew}, finish_{this, Tag::kFinish};
};

class StreamCall final : public Call {
 public:
  StreamCall(pb::Reaction::AsyncService* s, grpc::ServerCompletionQueue* cq)
      : s_(s), cq_(cq), stream_(&ctx_) {
    s_->RequestStreamReaction(&ctx_, &stream_, cq_, cq_, &new_);
  }
  void Proceed(Tag::Kind kind, bool ok) override {
    std::unique_lock<std::mutex> lock(mu_);
    switch (kind) {
      case Tag::kNew:
        if (!ok) return Delete(&lock);
        new StreamCall(s_, cq_);
        stream_.Read(&req_, &read_);
        return;
      case Tag::kRead:
        if (!ok) {
          state_.ReadsDone();
          return Next();
        }
        state_.Read(req_);
        Next();
        stream_.Read(&req_, &read_);
        return;
      case Tag::kWrite:
        state_.WriteDone(ok);
        return Next();
      case Tag::kFinish:
        return Delete(&lock);
    }
  }

 private:
  void Delete(std::unique_lock<std::mutex>* lock) {
    lock->unlock();
    delete this;
  }
  void Next() {
    if (state_.TakeWrite(&w_)) stream_.Write(w_, &write_);
    if (state_.TakeFinish()) stream_.Finish(grpc::Status::OK, &finish_);
  }
  pb::Reaction::AsyncService* s_;
  grpc::ServerCompletionQueue* cq_;
  grpc::ServerContext ctx_;
  grpc::ServerAsyncReaderWriter<pb::StreamResponse, pb::StreamRequest> stream_;
  std::mutex mu_;
  pb::StreamRequest req_;
  pb::StreamResponse w_;
  EchoState state_;
  Tag new_{this, Tag::kNew}, read_{this, Tag::kRead}, write_{this, Tag::kWrite},
      finish_{this, Tag::kFinish};
};

std::unique_ptr<grpc::Server> g_server;
void OnSignal(int) {}

}  // namespace

int main(int argc, char** argv) {
  std::string api = "callback";
  int port = 0, cq_threads = 1, callback_threads = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--api") {
      api = argv[i + 1];
    } else if (a == "--port") {
      port = std::atoi(argv[i + 1]);
    } else if (a == "--callback-threads") {
      callback_threads = std::atoi(argv[i + 1]);
    } else if (a == "--cq-threads") {
      cq_threads = std::atoi(argv[i + 1]);
    } else {
      std::fprintf(stderr,
                   "usage: stream_echo --api callback|async [--callback-threads N] [--cq-threads "
                   "N] [--port P]\n");
      return 2;
    }
  }
  if ((api != "callback" && api != "async") || cq_threads < 1) {
    std::fprintf(stderr,
                 "usage: stream_echo --api callback|async [--callback-threads N] [--cq-threads N] "
                 "[--port P]\n");
    return 2;
  }
  grpc::EnableDefaultHealthCheckService(false);
  grpc::ServerBuilder b;
  int chosen = 0;
  b.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                     &chosen);
  CallbackEcho callback;
  pb::Reaction::AsyncService async;
  std::unique_ptr<grpc::ServerCompletionQueue> cq;
  if (api == "callback") {
    b.RegisterService(&callback);
  } else {
    b.RegisterService(&async);
    cq = b.AddCompletionQueue();
  }
  g_server = b.BuildAndStart();
  if (g_server == nullptr) return 1;
  std::printf("listening on 127.0.0.1:%d\n", chosen);
  std::fflush(stdout);
  // With the callback API: the threads beyond --callback-threads wait in parked callbacks.
  std::unique_ptr<mixmatch::server::CallbackThreadParking> parking;
  if (api == "callback" && callback_threads > 0) {
    const int park = mixmatch::server::GrpcCallbackThreads() - callback_threads;
    parking = std::make_unique<mixmatch::server::CallbackThreadParking>(g_server.get(), park,
                                                                        absl::Seconds(5));
    std::fprintf(stderr, "parked %d of gRPC's callback threads\n", parking->parked());
  }
  std::vector<std::thread> threads;
  if (cq != nullptr) {
    new ListCall(&async, cq.get());
    new StreamCall(&async, cq.get());
    for (int t = 0; t < cq_threads; ++t) {
      threads.emplace_back([&] {
        void* tag;
        bool ok;
        while (cq->Next(&tag, &ok)) {
          auto* t = static_cast<Tag*>(tag);
          t->call->Proceed(t->kind, ok);
        }
      });
    }
  }
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  sigset_t set;
  sigemptyset(&set);
  sigsuspend(&set);
  if (parking != nullptr) parking->Release();
  g_server->Shutdown();
  if (cq != nullptr) cq->Shutdown();
  for (std::thread& t : threads) t.join();
  return 0;
}
