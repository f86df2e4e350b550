#include "client/client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "model/util/file.h"
#include "model/util/json.h"

namespace mixmatch::client {

absl::Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

LatencySummary Summarize(std::vector<double> seconds) {
  LatencySummary s;
  if (seconds.empty()) return s;
  std::sort(seconds.begin(), seconds.end());
  s.count = static_cast<int>(seconds.size());
  double sum = 0;
  for (double v : seconds) sum += v;
  s.mean = sum / s.count;
  auto rank = [&](double p) {
    const int i = static_cast<int>(std::ceil(p * s.count)) - 1;
    return seconds[std::clamp(i, 0, s.count - 1)];
  };
  s.p50 = rank(0.50);
  s.p95 = rank(0.95);
  s.p99 = rank(0.99);
  s.max = seconds.back();
  return s;
}

std::string FormatLatency(const LatencySummary& s) {
  return absl::StrFormat("p50 %.3f ms  p95 %.3f ms  p99 %.3f ms  max %.3f ms  (n=%d)", s.p50 * 1e3,
                         s.p95 * 1e3, s.p99 * 1e3, s.max * 1e3, s.count);
}

absl::StatusOr<pb::Label> ParseLabel(const std::string& text) {
  pb::Label label;
  std::vector<std::string> parts = absl::StrSplit(text, ',', absl::SkipWhitespace());
  if (parts.empty()) return absl::InvalidArgumentError("--label: empty");
  bool numeric = true;
  std::vector<float> values;
  for (const std::string& p : parts) {
    float v;
    if (!absl::SimpleAtof(p, &v)) {
      numeric = false;
      break;
    }
    values.push_back(v);
  }
  if (numeric) {
    for (float v : values) label.add_values(v);
  } else {
    for (const std::string& p : parts) label.add_class_names(p);
  }
  return label;
}

absl::StatusOr<LeaderMotion> ReadLeaderJson(const std::string& path) {
  auto text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  auto j = Json::Parse(*text);
  if (!j.ok()) return absl::InvalidArgumentError(absl::StrCat(path, ": ", j.status().message()));
  const Json* leader = j->find("leader");
  if (leader == nullptr || !leader->is_array() || leader->items().empty()) {
    return absl::InvalidArgumentError(path + ": needs a non-empty \"leader\" array");
  }
  LeaderMotion m;
  const size_t cols =
      leader->items()[0].is_array() ? leader->items()[0].items().size() : static_cast<size_t>(0);
  if (cols == 0 || cols % 3 != 0) {
    return absl::InvalidArgumentError(path + ": leader frames must hold 3J numbers");
  }
  m.leader.resize(static_cast<int>(leader->items().size()), static_cast<int>(cols));
  for (size_t t = 0; t < leader->items().size(); ++t) {
    const Json& row = leader->items()[t];
    if (!row.is_array() || row.items().size() != cols) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": leader frame ", t, " must have ", cols, " numbers"));
    }
    for (size_t i = 0; i < cols; ++i) {
      if (!row.items()[i].is_number()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": leader frame ", t, " value ", i, " is not a number"));
      }
      m.leader(static_cast<int>(t), static_cast<int>(i)) =
          static_cast<float>(row.items()[i].as_number());
    }
  }
  if (const Json* fps = j->find("fps");
      fps != nullptr && fps->is_number() && fps->as_number() > 0) {
    m.fps = fps->as_number();
  }
  if (const Json* u = j->find("units"); u != nullptr && u->is_string()) m.units = u->as_string();
  return m;
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const std::string& target,
                                                        const ConnectOptions& options) {
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  if (!options.tls_ca_file.empty()) {
    auto ca = ReadFileToString(options.tls_ca_file);
    if (!ca.ok()) return ca.status();
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = *ca;
    creds = grpc::SslCredentials(ssl);
  }
  return std::make_unique<Client>(grpc::CreateChannel(target, creds), options.token);
}

Client::Client(std::shared_ptr<grpc::Channel> channel, std::string token)
    : channel_(std::move(channel)),
      token_(std::move(token)),
      reaction_(pb::Reaction::NewStub(channel_)),
      health_(grpc::health::v1::Health::NewStub(channel_)) {}

void Client::Prepare(grpc::ClientContext* ctx, absl::Duration timeout) const {
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::microseconds(absl::ToInt64Microseconds(timeout)));
  if (!token_.empty()) ctx->AddMetadata("authorization", "Bearer " + token_);
}

absl::StatusOr<HealthStatus> Client::Health(const std::string& service, absl::Duration timeout) {
  grpc::ClientContext ctx;
  Prepare(&ctx, timeout);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  if (auto s = FromGrpc(health_->Check(&ctx, req, &resp)); !s.ok()) return s;
  return resp.status();
}

absl::StatusOr<pb::ListModelsResponse> Client::ListModels(absl::Duration timeout) {
  grpc::ClientContext ctx;
  Prepare(&ctx, timeout);
  pb::ListModelsResponse resp;
  if (auto s = FromGrpc(reaction_->ListModels(&ctx, {}, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<pb::ModelDescription> Client::Describe(const std::string& name,
                                                      const std::string& version,
                                                      absl::Duration timeout) {
  grpc::ClientContext ctx;
  Prepare(&ctx, timeout);
  pb::DescribeModelRequest req;
  req.mutable_model()->set_name(name);
  req.mutable_model()->set_version(version);
  pb::ModelDescription resp;
  if (auto s = FromGrpc(reaction_->DescribeModel(&ctx, req, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<StreamResult> Client::Stream(const StreamOptions& options, const Frames& leader) {
  using Clock = std::chrono::steady_clock;
  grpc::ClientContext ctx;
  Prepare(&ctx, options.deadline);
  auto rw = reaction_->StreamReaction(&ctx);
  pb::StreamRequest first;
  pb::SessionConfig* c = first.mutable_config();
  c->mutable_model()->set_name(options.model);
  c->mutable_model()->set_version(options.version);
  *c->mutable_label() = options.label;
  c->set_fps(options.fps);
  c->set_client_id(options.client_id);
  StreamResult result;
  const int T = static_cast<int>(leader.rows());
  // Send times per frame, written by the sender before the frame goes out.
  std::vector<Clock::time_point> sent_at(T);
  absl::Mutex mu;
  std::thread sender([&] {
    if (!rw->Write(first)) return;
    const Clock::time_point start = Clock::now();
    for (int t = 0; t < T; ++t) {
      if (options.realtime) {
        std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>(
                                                  1e6 * t / std::max(1e-3, options.fps))));
      }
      pb::StreamRequest r;
      pb::LeaderFrame* f = r.mutable_frame();
      f->set_seq(t);
      f->set_timestamp(t / options.fps);
      f->mutable_pose()->mutable_positions()->Add(leader.row(t).data(),
                                                  leader.row(t).data() + leader.cols());
      {
        absl::MutexLock lock(&mu);
        sent_at[t] = Clock::now();
      }
      if (!rw->Write(r)) return;
      absl::MutexLock lock(&mu);
      result.sent = t + 1;
    }
    rw->WritesDone();
  });
  pb::StreamResponse resp;
  while (rw->Read(&resp)) {
    const Clock::time_point now = Clock::now();
    if (resp.has_started()) {
      result.started = resp.started();
      continue;
    }
    if (!resp.has_frame()) continue;
    const pb::FollowerFrame& f = resp.frame();
    if (f.seq() < static_cast<uint64_t>(T)) {
      absl::MutexLock lock(&mu);
      result.end_to_end_seconds.push_back(
          std::chrono::duration<double>(now - sent_at[f.seq()]).count());
    }
    result.server_seconds.push_back(f.server_latency_seconds());
    result.dropped = f.dropped_total();
    result.frames.push_back(f);
  }
  sender.join();
  if (auto s = FromGrpc(rw->Finish()); !s.ok()) return s;
  return result;
}

absl::Status WriteReactionJson(const std::string& path, const pb::ModelDescription& model,
                               const LeaderMotion& leader, const StreamResult& result) {
  Json j = Json::Object();
  j.set("model", model.name());
  j.set("version", result.started.model_version());
  j.set("fps", leader.fps);
  j.set("units", "metres");
  Json names = Json::Array(), parents = Json::Array(), seqs = Json::Array();
  for (const std::string& n : model.skeleton().joint_names()) names.push_back(n);
  for (int p : model.skeleton().parents()) parents.push_back(p);
  j.set("joints", std::move(names));
  j.set("parents", std::move(parents));
  Json lead = Json::Array(), follow = Json::Array();
  for (Eigen::Index t = 0; t < leader.leader.rows(); ++t) {
    Json row = Json::Array();
    for (Eigen::Index c = 0; c < leader.leader.cols(); ++c) {
      row.push_back(static_cast<double>(leader.leader(t, c)));
    }
    lead.push_back(std::move(row));
  }
  for (const pb::FollowerFrame& f : result.frames) {
    seqs.push_back(static_cast<int64_t>(f.seq()));
    Json row = Json::Array();
    for (float v : f.pose().positions()) row.push_back(static_cast<double>(v));
    follow.push_back(std::move(row));
  }
  j.set("seq", std::move(seqs));
  j.set("leader", std::move(lead));
  j.set("follower", std::move(follow));
  return WriteFileAtomic(path, j.Dump() + "\n");
}

}  // namespace mixmatch::client
