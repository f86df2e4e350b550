#include "server/live_page.h"

#include <civetweb.h>

#include <algorithm>
#include <atomic>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "mixmatch/v1/reaction.grpc.pb.h"
#include "model/data/joint_map.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "spdlog/spdlog.h"
#include "viz/viewer.h"

namespace mixmatch::server {
namespace {

namespace pb = ::mixmatch::v1;

void Send(mg_connection* c, int status, const char* type, const std::string& body) {
  mg_printf(c,
            "HTTP/1.1 %d %s\r\nContent-Type: %s\r\nContent-Length: %zu\r\n"
            "Cache-Control: no-store\r\nConnection: close\r\n\r\n",
            status, mg_get_response_code_text(c, status), type, body.size());
  mg_write(c, body.data(), body.size());
}
int SendText(mg_connection* c, int status, const std::string& message) {
  Send(c, status, "text/plain; charset=utf-8", message);
  return status;
}
int SendJson(mg_connection* c, const std::string& json) {
  Send(c, 200, "application/json", json);
  return 200;
}

// A query parameter, or "" when absent.
std::string Query(const mg_request_info* ri, const char* name) {
  if (ri->query_string == nullptr) return "";
  std::string buf(4096, '\0');
  const int n =
      mg_get_var(ri->query_string, std::strlen(ri->query_string), name, buf.data(), buf.size());
  return n < 0 ? "" : buf.substr(0, static_cast<size_t>(n));
}

std::string ProtoJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = false;
  std::string s;
  (void)google::protobuf::util::MessageToJsonString(m, &s, o);
  return s;
}

std::string StatusJson(const std::string& code, const std::string& message) {
  Json status = Json::Object();
  status.set("code", code);
  status.set("message", message);
  Json j = Json::Object();
  j.set("status", std::move(status));
  return j.Dump();
}

}  // namespace

// One WebSocket: one StreamReaction call of this server. The civetweb thread of the socket
// writes requests; a reader thread forwards responses. send_mu orders frames to the socket and
// `closed` (set by the close handler, under send_mu) keeps the reader off a freed connection.
struct WebStream {
  mg_connection* conn = nullptr;
  std::string token;
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientReaderWriter<pb::StreamRequest, pb::StreamResponse>> call;
  std::thread reader;
  absl::Notification reader_done;
  absl::Mutex send_mu;
  bool closed ABSL_GUARDED_BY(send_mu) = false;
  absl::Mutex write_mu;
  bool ended ABSL_GUARDED_BY(write_mu) = false;  // the call finished: write no more
  bool writes_done ABSL_GUARDED_BY(write_mu) = false;

  void SendToSocket(const std::string& text, bool close_after) {
    absl::MutexLock lock(&send_mu);
    if (closed) return;
    mg_websocket_write(conn, MG_WEBSOCKET_OPCODE_TEXT, text.data(), text.size());
    if (close_after) mg_websocket_write(conn, MG_WEBSOCKET_OPCODE_CONNECTION_CLOSE, "", 0);
  }
};

class LivePage::Impl {
 public:
  Impl(const LivePageOptions& o, const ModelRegistry* r) : options(o), registry(r) {}

  int HandleHttp(mg_connection* c);
  int HandleModels(mg_connection* c);
  int HandleLeaders(mg_connection* c, const mg_request_info* ri);
  int HandleUpload(mg_connection* c, const mg_request_info* ri);
  bool Authorized(const mg_request_info* ri, std::string* why) const;
  // The SBU leaders (loaded once, on first use).
  absl::Status LoadLeaders() ABSL_LOCKS_EXCLUDED(leaders_mu);

  // WebSocket callbacks.
  int OnConnect(const mg_connection* c);
  int OnData(mg_connection* c, int bits, char* data, size_t len);
  void OnClose(const mg_connection* c);

  const LivePageOptions options;
  const ModelRegistry* registry;
  std::string page;
  mg_context* ctx = nullptr;
  int port = 0;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<pb::Reaction::Stub> stub;
  std::atomic<int> connections{0};

  absl::Mutex leaders_mu;
  bool leaders_loaded ABSL_GUARDED_BY(leaders_mu) = false;
  absl::Status leaders_status ABSL_GUARDED_BY(leaders_mu);
  std::vector<MotionSequence> leaders ABSL_GUARDED_BY(leaders_mu);
};

bool LivePage::Impl::Authorized(const mg_request_info* ri, std::string* why) const {
  if (!options.authorize) return true;
  const absl::Status s = options.authorize(Query(ri, "token"));
  if (!s.ok()) *why = std::string(s.message());
  return s.ok();
}

int LivePage::Impl::HandleHttp(mg_connection* c) {
  const mg_request_info* ri = mg_get_request_info(c);
  const std::string uri = ri->local_uri != nullptr ? ri->local_uri : "/";
  const std::string method = ri->request_method != nullptr ? ri->request_method : "";
  if (uri == "/" || uri == "/index.html") {
    if (method != "GET") return SendText(c, 405, "GET only");
    Send(c, 200, "text/html; charset=utf-8", page);
    return 200;
  }
  if (uri.rfind("/api/", 0) != 0) return SendText(c, 404, "not found: " + uri);
  std::string why;
  if (!Authorized(ri, &why)) return SendText(c, 401, "unauthenticated: " + why + " (?token=)");
  if (uri == "/api/models" && method == "GET") return HandleModels(c);
  if ((uri == "/api/leaders" || uri == "/api/leader") && method == "GET")
    return HandleLeaders(c, ri);
  if (uri == "/api/upload" && method == "POST") return HandleUpload(c, ri);
  return SendText(c, 404, "not found: " + method + " " + uri);
}

int LivePage::Impl::HandleModels(mg_connection* c) {
  Json list = Json::Array();
  for (const auto& [name, versions] : *registry->Snapshot()) {
    for (const auto& [version, m] : versions) {
      Json j = Json::Object();
      j.set("name", name);
      j.set("version", version);
      j.set("default", version == versions.rbegin()->first);
      j.set("streamable", m->streamable());
      j.set("native_fps", m->native_fps);
      Json classes = Json::Array(), joints = Json::Array(), parents = Json::Array();
      for (const std::string& n : m->class_names) classes.push_back(n);
      for (const std::string& n : m->skeleton->joint_names()) joints.push_back(n);
      for (int p : m->skeleton->parents()) parents.push_back(static_cast<int64_t>(p));
      j.set("class_names", std::move(classes));
      j.set("joint_names", std::move(joints));
      j.set("parents", std::move(parents));
      list.push_back(std::move(j));
    }
  }
  return SendJson(c, list.Dump());
}

absl::Status LivePage::Impl::LoadLeaders() {
  absl::MutexLock lock(&leaders_mu);
  if (leaders_loaded) return leaders_status;
  leaders_loaded = true;
  if (options.sbu_dir.empty()) {
    leaders_status = absl::NotFoundError("the server has no SBU data set (--sbu-dir)");
    return leaders_status;
  }
  SbuOptions o;
  o.units = Units::kMetres;
  o.classes = {3, 4, 5, 6, 7, 8};
  auto ds = ReadSbuDataset(options.sbu_dir, o);
  if (!ds.ok()) {
    spdlog::warn("live page: SBU data set: {}", ds.status().ToString());
    leaders_status = absl::NotFoundError("the server's SBU data set could not be read");
    return leaders_status;
  }
  leaders = std::move(ds->sequences);
  std::sort(leaders.begin(), leaders.end(),
            [](const MotionSequence& a, const MotionSequence& b) { return a.id < b.id; });
  return leaders_status;
}

namespace {

// A motion's JSON text with "follower_start": [x, y, z] added (the page sends it with the
// stream's config; models that do not face the follower ignore it).
absl::StatusOr<std::string> WithFollowerStart(const std::string& motion_json, const float* xyz) {
  auto j = Json::Parse(motion_json);
  if (!j.ok()) return j.status();
  j->set("follower_start", NumberArray({xyz[0], xyz[1], xyz[2]}));
  return j->Dump();
}

}  // namespace

int LivePage::Impl::HandleLeaders(mg_connection* c, const mg_request_info* ri) {
  if (auto s = LoadLeaders(); !s.ok()) return SendText(c, 404, std::string(s.message()));
  absl::MutexLock lock(&leaders_mu);
  const std::string uri = ri->local_uri;
  if (uri == "/api/leaders") {
    Json list = Json::Array();
    for (const MotionSequence& s : leaders) {
      Json j = Json::Object();
      j.set("id", s.id);
      j.set("class", SbuClassNames()[s.class_id - 1]);
      list.push_back(std::move(j));
    }
    return SendJson(c, list.Dump());
  }
  const std::string id = Query(ri, "id");
  for (const MotionSequence& s : leaders) {
    if (s.id != id) continue;
    MotionClip clip;
    clip.joint_names = s.skeleton->joint_names();
    clip.parents = s.skeleton->parents();
    clip.fps = s.fps;
    clip.leader = s.leader_frames();
    clip.follower = s.follower_frames();
    auto text = FormatMotion(clip, MotionFormat::kJson);
    if (!text.ok()) return SendText(c, 500, std::string(text.status().message()));
    // Where the recorded follower stands (its root at the first frame).
    const auto& parents = s.skeleton->parents();
    const int root =
        static_cast<int>(std::find(parents.begin(), parents.end(), -1) - parents.begin());
    if (root < static_cast<int>(parents.size()) && s.num_frames() > 0) {
      text = WithFollowerStart(*text, s.follower_frames().row(0).data() + 3 * root);
      if (!text.ok()) return SendText(c, 500, std::string(text.status().message()));
    }
    return SendJson(c, *text);
  }
  return SendText(c, 404, "no SBU sequence \"" + id + "\" (ids as in /api/leaders)");
}

int LivePage::Impl::HandleUpload(mg_connection* c, const mg_request_info* ri) {
  const std::string name = Query(ri, "name");
  auto format = MotionFormatForPath(name);
  if (!format.ok()) return SendText(c, 400, std::string(format.status().message()));
  if (ri->content_length > options.max_upload_bytes) {
    return SendText(c, 413,
                    absl::StrCat(name, ": larger than the page's limit of ",
                                 options.max_upload_bytes, " bytes"));
  }
  std::string body;
  std::vector<char> buf(65536);
  for (int n; (n = mg_read(c, buf.data(), buf.size())) > 0;) {
    body.append(buf.data(), static_cast<size_t>(n));
    if (body.size() > static_cast<size_t>(options.max_upload_bytes)) {
      return SendText(c, 413,
                      absl::StrCat(name, ": larger than the page's limit of ",
                                   options.max_upload_bytes, " bytes"));
    }
  }
  auto model = registry->Find(Query(ri, "model"), Query(ri, "version"));
  if (!model.ok()) return SendText(c, 404, std::string(model.status().message()));
  // Parsing runs on a thread of its own: civetweb's workers have small stacks (about 100 KiB),
  // too small for the parsers under a sanitizer.
  const LoadedModel& lm = **model;
  absl::StatusOr<std::string> text;
  std::thread([&] {
    auto clip = ParseMotion(body, name, *format);
    if (!clip.ok()) {
      text = clip.status();
      return;
    }
    // The model's joints: by name, or through a rig's joint map (model/data/joint_map.h); a
    // BVH file's unit from its rig where known (CMU), else metres.
    auto mapped =
        MapJoints(clip->leader, clip->joint_names, lm.skeleton->joint_names(), nullptr, name);
    if (!mapped.ok()) {
      text = mapped.status();
      return;
    }
    MotionClip out;
    out.joint_names = lm.skeleton->joint_names();
    out.parents = lm.skeleton->parents();
    out.fps = clip->fps > 0 ? clip->fps : lm.native_fps;
    out.leader = std::move(mapped->frames);
    if (*format == MotionFormat::kBvh && mapped->metres_per_unit > 0) {
      out.leader *= static_cast<float>(mapped->metres_per_unit);
    }
    text = FormatMotion(out, MotionFormat::kJson);
    // No follower in an upload: it stands 1 m in front of the leader's first frame.
    auto spec = SpecForSkeleton(*lm.skeleton, Heading::kRobust);
    if (text.ok() && spec.ok() && out.leader.rows() > 0) {
      float start[3];
      PointInFront(*spec, out.leader.row(0).data(), 1.0, start);
      text = WithFollowerStart(*text, start);
    }
  }).join();
  if (!text.ok()) return SendText(c, 400, std::string(text.status().message()));
  return SendJson(c, *text);
}

int LivePage::Impl::OnConnect(const mg_connection* c) {
  const mg_request_info* ri = mg_get_request_info(c);
  std::string why;
  if (!Authorized(ri, &why)) return 1;  // refused: the handshake fails
  if (connections.fetch_add(1) >= options.max_connections) {
    connections.fetch_sub(1);
    return 1;
  }
  auto* ws = new WebStream;
  ws->conn = const_cast<mg_connection*>(c);
  ws->token = Query(ri, "token");
  mg_set_user_connection_data(ws->conn, ws);
  return 0;
}

int LivePage::Impl::OnData(mg_connection* c, int bits, char* data, size_t len) {
  auto* ws = static_cast<WebStream*>(mg_get_user_connection_data(c));
  if (ws == nullptr) return 0;
  const int opcode = bits & 0xf;
  if (opcode == MG_WEBSOCKET_OPCODE_CONNECTION_CLOSE) {
    absl::MutexLock lock(&ws->write_mu);
    if (ws->call != nullptr && !ws->ended && !ws->writes_done) {
      ws->writes_done = true;
      ws->call->WritesDone();  // the client is done: the stream flushes and ends OK
    }
    return 0;
  }
  if (opcode != MG_WEBSOCKET_OPCODE_TEXT) return 1;  // pings are answered by civetweb
  const std::string text(data, len);
  if (auto j = Json::Parse(text); j.ok() && j->is_object() && j->find("writesDone") != nullptr) {
    absl::MutexLock lock(&ws->write_mu);  // the page is done sending: half-close the call
    if (ws->call != nullptr && !ws->ended && !ws->writes_done) {
      ws->writes_done = true;
      ws->call->WritesDone();
    }
    return 1;
  }
  pb::StreamRequest req;
  const auto parsed = google::protobuf::util::JsonStringToMessage(text, &req);
  if (!parsed.ok()) {
    ws->SendToSocket(StatusJson("INVALID_ARGUMENT",
                                absl::StrCat("websocket message: not a StreamRequest in JSON: ",
                                             parsed.message().ToString())),
                     /*close_after=*/true);
    return 0;
  }
  absl::MutexLock lock(&ws->write_mu);
  if (ws->call == nullptr) {
    if (!ws->token.empty()) ws->ctx.AddMetadata("authorization", "Bearer " + ws->token);
    ws->call = stub->StreamReaction(&ws->ctx);
    ws->reader = std::thread([ws] {
      pb::StreamResponse r;
      while (ws->call->Read(&r)) ws->SendToSocket(ProtoJson(r), false);
      grpc::Status st;
      {
        absl::MutexLock lock(&ws->write_mu);
        ws->ended = true;
        st = ws->call->Finish();
      }
      ws->SendToSocket(
          StatusJson(absl::StatusCodeToString(static_cast<absl::StatusCode>(st.error_code())),
                     st.error_message()),
          /*close_after=*/true);
      ws->reader_done.Notify();
    });
  }
  if (!ws->ended && !ws->writes_done) (void)ws->call->Write(req);
  return 1;
}

void LivePage::Impl::OnClose(const mg_connection* c) {
  auto* ws = static_cast<WebStream*>(mg_get_user_connection_data(c));
  if (ws == nullptr) return;
  {
    absl::MutexLock lock(&ws->send_mu);
    ws->closed = true;
  }
  if (ws->call != nullptr) {
    {
      absl::MutexLock lock(&ws->write_mu);
      if (!ws->ended && !ws->writes_done) {
        ws->writes_done = true;
        ws->call->WritesDone();
      }
    }
    // A stream the client closed flushes its last frames; give it a moment, then cancel.
    if (!ws->reader_done.WaitForNotificationWithTimeout(absl::Seconds(2))) ws->ctx.TryCancel();
    ws->reader.join();
  }
  delete ws;
  connections.fetch_sub(1);
}

absl::StatusOr<std::unique_ptr<LivePage>> LivePage::Start(const LivePageOptions& options,
                                                          const ModelRegistry* registry) {
  auto page = viz::LivePageHtml();
  if (!page.ok()) return page.status();
  auto impl = std::make_unique<Impl>(options, registry);
  impl->page = *std::move(page);
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  if (!options.tls_ca_file.empty()) {
    auto pem = ReadFileToString(options.tls_ca_file);
    if (!pem.ok()) return pem.status();
    grpc::SslCredentialsOptions so;
    so.pem_root_certs = *pem;
    creds = grpc::SslCredentials(so);
    args.SetSslTargetNameOverride("localhost");
  }
  impl->channel = grpc::CreateCustomChannel(options.grpc_target, creds, args);
  impl->stub = pb::Reaction::NewStub(impl->channel);

  mg_init_library(0);
  const std::string listen = absl::StrCat(options.host, ":", options.port);
  const char* opts[] = {"listening_ports",      listen.c_str(), "num_threads", "24",
                        "websocket_timeout_ms", "3600000",      nullptr};
  mg_callbacks callbacks{};
  impl->ctx = mg_start(&callbacks, impl.get(), opts);
  if (impl->ctx == nullptr) {
    mg_exit_library();
    return absl::UnavailableError("live page: cannot listen on " + listen + " (--web-port)");
  }
  Impl* p = impl.get();
  mg_set_request_handler(
      p->ctx, "/", [](mg_connection* c, void* d) { return static_cast<Impl*>(d)->HandleHttp(c); },
      p);
  mg_set_websocket_handler(
      p->ctx, "/ws",
      [](const mg_connection* c, void* d) { return static_cast<Impl*>(d)->OnConnect(c); },
      [](mg_connection*, void*) {},
      [](mg_connection* c, int bits, char* data, size_t len, void* d) {
        return static_cast<Impl*>(d)->OnData(c, bits, data, len);
      },
      [](const mg_connection* c, void* d) { static_cast<Impl*>(d)->OnClose(c); }, p);
  mg_server_port ports[4];
  const int n = mg_get_server_ports(p->ctx, 4, ports);
  p->port = n > 0 ? ports[0].port : options.port;
  spdlog::info("live page on http://{}:{}/", options.host, p->port);
  return std::unique_ptr<LivePage>(new LivePage(std::move(impl)));
}

LivePage::LivePage(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

LivePage::~LivePage() {
  if (impl_->ctx != nullptr) mg_stop(impl_->ctx);
  mg_exit_library();  // balances Start's mg_init_library (reference counted)
}

int LivePage::port() const { return impl_->port; }

}  // namespace mixmatch::server
