// ReactionServer: wires the registry, the batcher, the work queue, auth, the services
// (reaction_service.cc, admin_service.cc, the jobs' own), the metrics endpoint and the live page
// together, and runs the life cycle (start, reload, drain, shutdown) and the idle reaper.
#include "server/server.h"

#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/rpc_counter.h"
#include "server/server_impl.h"
#include "spdlog/spdlog.h"

namespace mixmatch::server {
namespace {

// Hands free heap memory back to the system once there is much of it. gRPC receives a message
// whole before its size check refuses it, and glibc keeps the freed pages of such a burst in
// its (fragmented) heap for good: ten refused 100 MiB messages left the server 140 MB larger.
// mallinfo2 is cheap (it sums the free lists); malloc_trim only runs after such a burst, not in
// the steady state, where little is free.
void TrimFreeHeap() {
  constexpr size_t kTrimAboveBytes = 16 << 20;
  if (mallinfo2().fordblks > kTrimAboveBytes) malloc_trim(0);
}

}  // namespace

absl::StatusOr<std::vector<LoadResult>> ReactionServer::Impl::Reload() {
  auth->Reload();
  auto results = registry.Reload();
  if (!results.ok()) {
    spdlog::error("model reload failed: {}", results.status().ToString());
    return results;
  }
  std::vector<std::pair<std::pair<std::string, std::string>, bool>> load_ok;
  for (const LoadResult& r : *results) {
    metrics.load_seconds().Observe(r.seconds);
    load_ok.push_back({{r.name, r.version}, r.status.ok()});
    if (r.status.ok()) {
      auto m = registry.Find(r.name, r.version);
      const bool verified = m.ok() && (*m)->verified;
      spdlog::info("model load name={} version={} ok seconds={:.3f}{}", r.name, r.version,
                   r.seconds,
                   verified ? "" : " (unverified: card.json records no checkpoint_sha256)");
    } else {
      metrics.load_failures().Increment();
      spdlog::error("model load name={} version={} failed{}: {}", r.name, r.version,
                    r.kept_previous ? " (previous copy kept)" : "", r.status.ToString());
    }
  }
  metrics.SetLoadStatus(load_ok);
  const int n = registry.num_loaded();
  metrics.models_loaded().Set(n);
  spdlog::info("models serving: {}", n);
  if (!draining) SetHealth(n > 0);
  return results;
}

void ReactionServer::Impl::SetHealth(bool serving) {
  metrics.serving().Set(serving ? 1 : 0);
  grpc::HealthCheckServiceInterface* h = grpc_server->GetHealthCheckService();
  if (h == nullptr) return;
  h->SetServingStatus("", serving);
  h->SetServingStatus(kReactionService, serving);
  h->SetServingStatus(kAdminService, serving);
  h->SetServingStatus(jobs::kAugmentationService, serving && jobs != nullptr && jobs->enabled());
}

bool ReactionServer::Impl::AddSession(uint64_t id, const std::shared_ptr<StreamControl>& r) {
  absl::MutexLock lock(&mu);
  if (static_cast<int>(sessions.size()) >= options.streams.max_sessions) return false;
  sessions[id] = r;
  return true;
}

void ReactionServer::Impl::RemoveSession(uint64_t id) {
  absl::MutexLock lock(&mu);
  sessions.erase(id);
}

int ReactionServer::Impl::NumSessions() const {
  absl::MutexLock lock(&mu);
  return static_cast<int>(sessions.size());
}

std::vector<std::shared_ptr<StreamControl>> ReactionServer::Impl::LiveSessions() const {
  absl::MutexLock lock(&mu);
  std::vector<std::shared_ptr<StreamControl>> live;
  for (const auto& [id, w] : sessions) {
    if (auto s = w.lock()) live.push_back(std::move(s));
  }
  return live;
}

void ReactionServer::Impl::ReapIdle() {
  constexpr int64_t kTrimEveryNs = 1'000'000'000;
  int64_t last_trim = NowNs();
  const absl::Duration every =
      std::min(absl::Seconds(1), std::max(absl::Milliseconds(5), options.streams.idle_timeout / 4));
  for (;;) {
    {
      absl::MutexLock lock(&mu);
      auto stop = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) { return stop_reaper; };
      mu.AwaitWithTimeout(absl::Condition(&stop), every);
      if (stop_reaper) return;
    }
    const std::vector<std::shared_ptr<StreamControl>> live = LiveSessions();
    const int64_t now = NowNs();
    for (auto& s : live) s->Expire(now);
    if (now - last_trim >= kTrimEveryNs) {
      TrimFreeHeap();
      metrics.SampleGrpcCalls();
      last_trim = now;
    }
  }
}

// ---------------------------------------------------------------------------------------------

ReactionServer::ReactionServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ReactionServer::~ReactionServer() { Shutdown(); }

absl::StatusOr<std::unique_ptr<ReactionServer>> ReactionServer::Start(
    const ServerOptions& options) {
  // Closed by default: an address other than loopback needs authentication or encryption.
  if (auto s = CheckExposure(options); !s.ok()) return s;
  auto impl = std::make_unique<Impl>(options);
  Impl* p = impl.get();
  auto auth = Authenticator::Create(options.security.tokens_file);
  if (!auth.ok()) return auth.status();
  p->auth = *std::move(auth);
  auto creds = MakeServerCredentials(options.security);
  if (!creds.ok()) return creds.status();
  p->work = std::make_unique<WorkQueue>(options.generate.work_threads);
  BatcherOptions bo;
  bo.threads = options.batching.step_threads;
  bo.max_batch = options.batching.max_batch;
  bo.max_wait = options.batching.max_batch_wait;
  bo.realtime = options.batching.step_realtime;
  p->metrics.session_limit().Set(options.streams.max_sessions);
  p->batcher = std::make_unique<StepBatcher>(bo, &p->metrics);
  if (!p->batcher->priority_status().ok()) {
    spdlog::warn("--step-priority realtime: {}; the step workers run at normal priority",
                 std::string(p->batcher->priority_status().message()));
  }
  p->reaction_service = NewReactionService(p);
  p->admin_service = NewAdminService(p);
  jobs::JobLimits job_limits;
  job_limits.max_frames = options.generate.max_generate_frames;
  job_limits.max_coordinate = options.max_coordinate;
  auto job_system = jobs::JobSystem::Create(
      options.jobs, &p->registry, p->metrics.registry().get(),
      [p](const grpc::ServerContextBase& ctx) { return p->auth->Identify(ctx, false); },
      job_limits);
  if (!job_system.ok()) return job_system.status();
  p->jobs = *std::move(job_system);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  {
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> counters;
    counters.push_back(MakeRpcCounter(&p->metrics));
    builder.experimental().SetInterceptorCreators(std::move(counters));
  }
  builder.AddListeningPort(absl::StrCat(options.listen.host, ":", options.listen.port), *creds,
                           &p->port);
  int unix_ok = 0;
  if (!options.listen.unix_socket.empty()) {
    builder.AddListeningPort("unix:" + options.listen.unix_socket, *creds, &unix_ok);
  }
  builder.SetMaxReceiveMessageSize(options.listen.max_message_bytes);
  builder.SetMaxSendMessageSize(options.listen.max_message_bytes);
  builder.RegisterService(p->reaction_service.get());
  builder.RegisterService(p->admin_service.get());
  builder.RegisterService(p->jobs->service());
  p->grpc_server = builder.BuildAndStart();
  const std::string unix_text =
      options.listen.unix_socket.empty()
          ? ""
          : " and on the Unix-domain socket " + options.listen.unix_socket;
  if (p->grpc_server == nullptr || p->port == 0 ||
      (!options.listen.unix_socket.empty() && !unix_ok)) {
    if (p->grpc_server != nullptr) p->grpc_server->Shutdown();
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.listen.host, ":",
                                               options.listen.port, unix_text));
  }
  const int callback_started = GrpcCallbackThreads();
  const int callback_keep = CallbackThreadsToKeep(options.listen.callback_threads);
  p->parking = std::make_unique<CallbackThreadParking>(
      p->grpc_server.get(), callback_started - callback_keep, absl::Seconds(5));
  if (p->parking->parked() != callback_started - callback_keep) {
    spdlog::warn("gRPC callback threads: parked {} of the {} asked for (--callback-threads)",
                 p->parking->parked(), callback_started - callback_keep);
  }
  spdlog::info("gRPC callback threads: {} serving, {} parked (--callback-threads)",
               callback_started - p->parking->parked(), p->parking->parked());
  p->SetHealth(false);  // not ready until the models are loaded
  p->jobs->Start();     // its workers wait for the models too
  spdlog::info("listening on {}:{}{}{}", options.listen.host, p->port,
               options.security.tls_cert_file.empty() ? "" : " (TLS)",
               options.security.tokens_file.empty() ? "" : " (bearer tokens)");
  if (!options.listen.unix_socket.empty())
    spdlog::info("listening on unix:{}", options.listen.unix_socket);

  if (options.listen.metrics_port >= 0) {
    try {
      p->exposer = std::make_unique<prometheus::Exposer>(
          absl::StrCat(options.listen.metrics_host, ":", options.listen.metrics_port));
      p->exposer->RegisterCollectable(p->metrics.registry());
      p->exposer->RegisterCollectable(p->metrics.ready_registry());
      p->exposer->RegisterCollectable(p->metrics.ready_registry(), "/ready");
      const std::vector<int> ports = p->exposer->GetListeningPorts();
      p->metrics_port = ports.empty() ? options.listen.metrics_port : ports[0];
      spdlog::info("metrics on http://{}:{}/metrics", options.listen.metrics_host, p->metrics_port);
    } catch (const std::exception& e) {
      p->grpc_server->Shutdown();
      return absl::UnavailableError(absl::StrCat("cannot serve metrics on ",
                                                 options.listen.metrics_host, ":",
                                                 options.listen.metrics_port, ": ", e.what()));
    }
  }
  if (options.listen.web_port >= 0) {
    LivePageOptions lo;
    lo.host = options.listen.web_host;
    lo.port = options.listen.web_port;
    const bool any = options.listen.host.empty() || options.listen.host == "0.0.0.0" ||
                     options.listen.host == "::" || options.listen.host == "[::]";
    lo.grpc_target = absl::StrCat(any ? "127.0.0.1" : options.listen.host, ":", p->port);
    lo.tls_ca_file = options.security.tls_cert_file;
    jobs::JobLimits sbu_root;  // the leaders: the same SBU root as the jobs'
    sbu_root.default_sbu_dir = options.jobs.sbu_dir;
    lo.sbu_dir = jobs::DefaultSbuDir(sbu_root);
    lo.authorize = [p](const std::string& token) {
      return p->auth->CheckToken(token, false).status();
    };
    auto live = LivePage::Start(lo, &p->registry);
    if (!live.ok()) {
      p->grpc_server->Shutdown();
      return live.status();
    }
    p->live = *std::move(live);
    p->web_port = p->live->port();
  }
  p->reaper = std::thread([p] { p->ReapIdle(); });
  p->loader = std::thread([p] {
    if (p->options.before_first_load) p->options.before_first_load();
    (void)p->Reload();
    p->first_load_done.Notify();
  });
  return std::unique_ptr<ReactionServer>(new ReactionServer(std::move(impl)));
}

int ReactionServer::port() const { return impl_->port; }
int ReactionServer::metrics_port() const { return impl_->metrics_port; }
int ReactionServer::web_port() const { return impl_->web_port; }

bool ReactionServer::WaitUntilLoaded(absl::Duration timeout) {
  return impl_->first_load_done.WaitForNotificationWithTimeout(timeout) && impl_->registry.loaded();
}

absl::StatusOr<std::vector<LoadResult>> ReactionServer::Reload() { return impl_->Reload(); }

void ReactionServer::Drain(absl::Duration timeout) {
  impl_->draining = true;
  impl_->SetHealth(false);
  spdlog::info("draining: {} running streams, up to {}", impl_->NumSessions(),
               absl::FormatDuration(timeout));
  const absl::Time deadline = absl::Now() + timeout;
  {
    int resumable = 0;
    for (auto& s : impl_->LiveSessions()) resumable += s->EndWithResumePoint();
    if (resumable > 0) spdlog::info("draining: {} streams end with a resume point", resumable);
  }
  while (impl_->NumSessions() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(5));
  // Streams still running at the deadline end with a status that says why (gRPC's own
  // shutdown would say only "Cancelling all calls").
  const std::vector<std::shared_ptr<StreamControl>> live = impl_->LiveSessions();
  if (live.empty()) return;
  spdlog::info("drain deadline: ending {} streams", live.size());
  const grpc::Status cut(
      grpc::StatusCode::UNAVAILABLE,
      absl::StrCat("server is draining: the stream was still running at the drain deadline (",
                   absl::FormatDuration(timeout), ", --drain-timeout); reconnect"));
  for (auto& s : live) s->Cut(cut);
  // Give their final statuses a moment to reach the clients before Shutdown cancels the calls.
  const absl::Time grace = absl::Now() + absl::Milliseconds(500);
  while (impl_->NumSessions() > 0 && absl::Now() < grace) absl::SleepFor(absl::Milliseconds(5));
}

void ReactionServer::ReloadInBackground() {
  impl_->work->Submit([p = impl_.get()] { (void)p->Reload(); },
                      [] { spdlog::info("reload skipped: the server is shutting down"); });
}

void ReactionServer::Shutdown() {
  Impl* p = impl_.get();
  {
    absl::MutexLock lock(&p->mu);
    if (p->shutdown_started) return;
    p->shutdown_started = true;
  }
  p->draining = true;
  p->work->Close();  // queued Generate calls and reloads end now (UNAVAILABLE)
  if (p->loader.joinable()) p->loader.join();
  p->SetHealth(false);
  p->jobs->Shutdown();    // ends job watchers, stops the job workers after their batch
  p->live.reset();        // closes the page's sockets, cancelling their calls
  p->parking->Release();  // every callback thread, for the reactions of the calls cancelled next
  // Cancels calls still running, waits for every reactor to finish.
  p->grpc_server->Shutdown(std::chrono::system_clock::now());
  p->grpc_server->Wait();
  p->parking.reset();
  {
    absl::MutexLock lock(&p->mu);
    p->stop_reaper = true;
  }
  if (p->reaper.joinable()) p->reaper.join();
  p->exposer.reset();
  p->batcher.reset();
  p->work.reset();
  spdlog::info("server stopped");
  p->shutdown_done.Notify();
}

void ReactionServer::Wait() { impl_->shutdown_done.WaitForNotification(); }

int ReactionServer::active_sessions() const { return impl_->NumSessions(); }
const ModelRegistry& ReactionServer::registry() const { return impl_->registry; }
std::string ReactionServer::MetricsText() const { return impl_->metrics.Serialize(); }

}  // namespace mixmatch::server
