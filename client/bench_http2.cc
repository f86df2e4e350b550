// The load generator's HTTP/2 engine: StreamReaction sessions spoken as gRPC's wire protocol
// (a POST per stream; each message a 5-byte prefix, flag and big-endian length, then the
// protobuf) over nghttp2, one epoll loop per worker thread. Per frame it costs a protobuf
// serialisation into the stream's outgoing buffer, and per wake-up one send() per connection
// that has something to write and one recv() per readable connection: no completion queue,
// no closures, no thread hand-offs. Flow control, HPACK, SETTINGS and PING acknowledgements
// are nghttp2's; windows are opened wide (16 MiB per stream, 64 MiB per connection) so that
// window updates stay rare, as gRPC's own BDP probing would make them.
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <nghttp2/nghttp2.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "client/bench_internal.h"

namespace mixmatch::client::internal {
namespace {

constexpr char kPath[] = "/mixmatch.v1.Reaction/StreamReaction";
constexpr int32_t kStreamWindow = 16 << 20;
constexpr int32_t kConnectionWindow = 64 << 20;

struct H2Conn;

// One session; touched only by its worker's thread.
struct H2Stream {
  explicit H2Stream(int i) : t(i) {}
  StreamTally t;
  H2Conn* conn = nullptr;
  int32_t id = -1;             // HTTP/2 stream id once submitted
  std::string out;             // framed messages nghttp2 has not taken yet
  size_t out_taken = 0;        // of `out`
  std::string in;              // DATA bytes not yet parsed into messages
  bool deferred = false;       // the data source said "nothing now"
  bool writes_closed = false;  // every frame queued: END_STREAM after the last
  bool finished = false;
  int http_status = 0;
  int grpc_status = -1;  // from the trailers (or a trailers-only answer)
  std::string grpc_message;
  // Frames [0, due) are due; `next` is the next to queue (from BenchPlan::FirstFrame).
  int64_t due = 0, next = 0;
};

class H2Worker;

struct H2Conn {
  H2Worker* worker = nullptr;
  int fd = -1;
  nghttp2_session* session = nullptr;
  std::string wbuf;  // bytes nghttp2 produced that the socket has not taken yet
  size_t wtaken = 0;
  bool want_out = false;  // EPOLLOUT armed
  bool dead = false;
  std::vector<H2Stream*> streams;
  ~H2Conn() {
    if (session != nullptr) nghttp2_session_del(session);
    if (fd >= 0) close(fd);
  }
};

nghttp2_nv Header(absl::string_view name, absl::string_view value) {
  nghttp2_nv nv;
  nv.name = reinterpret_cast<uint8_t*>(const_cast<char*>(name.data()));
  nv.namelen = name.size();
  nv.value = reinterpret_cast<uint8_t*>(const_cast<char*>(value.data()));
  nv.valuelen = value.size();
  nv.flags = NGHTTP2_NV_FLAG_NONE;
  return nv;
}

// grpc-message is percent-encoded (gRPC's PROTOCOL-HTTP2.md).
std::string PercentDecode(absl::string_view v) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) {
    int hex = 0;
    if (v[i] == '%' && i + 2 < v.size() && absl::SimpleHexAtoi(v.substr(i + 1, 2), &hex)) {
      out.push_back(static_cast<char>(hex));
      i += 2;
    } else {
      out.push_back(v[i]);
    }
  }
  return out;
}

// Splits "host:port" or "[v6]:port".
bool SplitTarget(absl::string_view target, std::string* host, std::string* port) {
  if (absl::StartsWith(target, "dns:///")) target.remove_prefix(7);
  const size_t colon = target.rfind(':');
  if (colon == absl::string_view::npos || colon + 1 == target.size()) return false;
  absl::string_view h = target.substr(0, colon);
  if (h.size() >= 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  if (h.empty() || h.find('/') != absl::string_view::npos) return false;
  *host = std::string(h);
  *port = std::string(target.substr(colon + 1));
  int p = 0;
  return absl::SimpleAtoi(*port, &p) && p > 0 && p < 65536;
}

// A blocking connect (bounded by `timeout`), then non-blocking with TCP_NODELAY.
absl::StatusOr<int> Connect(const std::string& host, const std::string& port,
                            absl::Duration timeout) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &res);
  if (rc != 0) {
    return absl::UnavailableError(absl::StrCat("resolve ", host, ": ", gai_strerror(rc)));
  }
  std::string error = "no address";
  int fd = -1;
  for (addrinfo* a = res; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    timeval tv{};
    tv.tv_sec = static_cast<time_t>(absl::ToInt64Seconds(timeout));
    tv.tv_usec = static_cast<suseconds_t>(absl::ToInt64Microseconds(timeout) % 1000000);
    setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    if (connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      error = std::strerror(errno);
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(res);
  if (fd < 0)
    return absl::UnavailableError(absl::StrCat("connect to ", host, ":", port, ": ", error));
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
  return fd;
}

// A thread with its own epoll set, connections and streams.
class H2Worker {
 public:
  H2Worker(const BenchOptions& o, const BenchPlan& plan, int w, BenchShared* shared)
      : o_(o), plan_(plan), pacer_(o, plan, w), shared_(shared) {
    frame_.mutable_frame()->mutable_pose()->mutable_positions()->Resize(
        static_cast<int>(o.leader.cols()), 0.f);
  }
  ~H2Worker() {
    if (epfd_ >= 0) close(epfd_);
  }

  void AddConnection() { conns_.push_back(std::make_unique<H2Conn>()); }
  void AddStream(int conn, std::unique_ptr<H2Stream> s) {
    s->conn = conns_[conn].get();
    conns_[conn]->streams.push_back(s.get());
    streams_.push_back(std::move(s));
  }
  const std::vector<std::unique_ptr<H2Stream>>& streams() const { return streams_; }

  void Run(const std::string& host, const std::string& port) {
    epfd_ = epoll_create1(EPOLL_CLOEXEC);
    for (auto& c : conns_) Open(c.get(), host, port);
    std::vector<H2Stream*> by_index(plan_.streams, nullptr);
    for (auto& s : streams_) by_index[s->t.index] = s.get();
    bool cancelled = false;
    // With a pace tick the worker wakes only on its timer, not when an answer arrives: one
    // wake-up per tick for all its sends and reads (answers are read up to a tick late, and
    // that is charged to the end-to-end latency).
    const int64_t tick_ns = absl::ToInt64Nanoseconds(o_.pace_tick);
    const bool ticking = tick_ns > 0;
    epoll_event events[64];
    while (finished_ < static_cast<int>(streams_.size())) {
      int64_t now = NowNs();
      bool cancel = false;
      // Draining: look at the cancel deadline now and then (ticking: read every tick).
      const int64_t wake = pacer_.Turn(
          *shared_, now, ticking ? tick_ns : 100000000, &cancel,
          [&](int i, int64_t due) {
            by_index[i]->due = due;
            Queue(by_index[i]);
          },
          [] {});
      if (cancel && !cancelled) {
        cancelled = true;
        CancelAll();
      }
      FlushAll();
      now = NowNs();
      const int64_t wait = std::max<int64_t>(0, wake - now);
      int n;
      if (ticking) {     // sleep through arrivals; then take whatever has come
        if (wait > 0) {  // steady_clock is CLOCK_MONOTONIC
          const timespec abs{static_cast<time_t>(wake / 1000000000),
                             static_cast<long>(wake % 1000000000)};
          while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &abs, nullptr) == EINTR) {
          }
        }
        n = epoll_wait(epfd_, events, 64, 0);
      } else {
        const timespec ts{static_cast<time_t>(wait / 1000000000),
                          static_cast<long>(wait % 1000000000)};
        n = epoll_pwait2(epfd_, events, 64, &ts, nullptr);
        if (n < 0 && errno == ENOSYS) {  // kernels before 5.11: millisecond timeouts
          n = epoll_wait(epfd_, events, 64, static_cast<int>((wait + 999999) / 1000000));
        }
      }
      for (int e = 0; e < n; ++e) {
        H2Conn* c = static_cast<H2Conn*>(events[e].data.ptr);
        if (events[e].events & (EPOLLIN | EPOLLERR | EPOLLHUP)) Receive(c);
        if (events[e].events & EPOLLOUT) Flush(c);
      }
    }
  }

 private:
  void Open(H2Conn* c, const std::string& host, const std::string& port) {
    c->worker = this;
    auto fd = Connect(host, port, o_.setup_timeout);
    if (!fd.ok()) return Fail(c, fd.status());
    c->fd = *fd;
    nghttp2_session_callbacks* cb;
    nghttp2_session_callbacks_new(&cb);
    nghttp2_session_callbacks_set_on_header_callback(cb, &H2Worker::OnHeader);
    nghttp2_session_callbacks_set_on_data_chunk_recv_callback(cb, &H2Worker::OnData);
    nghttp2_session_callbacks_set_on_stream_close_callback(cb, &H2Worker::OnClose);
    nghttp2_session_client_new(&c->session, cb, c);
    nghttp2_session_callbacks_del(cb);
    const nghttp2_settings_entry settings[] = {
        {NGHTTP2_SETTINGS_ENABLE_PUSH, 0},
        {NGHTTP2_SETTINGS_INITIAL_WINDOW_SIZE, kStreamWindow},
    };
    nghttp2_submit_settings(c->session, NGHTTP2_FLAG_NONE, settings, 2);
    nghttp2_session_set_local_window_size(c->session, NGHTTP2_FLAG_NONE, 0, kConnectionWindow);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.ptr = c;
    epoll_ctl(epfd_, EPOLL_CTL_ADD, c->fd, &ev);

    const std::string authority = absl::StrCat(host, ":", port);
    const std::string timeout = absl::StrCat(
        absl::ToInt64Seconds(o_.setup_timeout + o_.warmup + o_.duration + absl::Seconds(60)), "S");
    const std::string bearer = "Bearer " + o_.connect.token;
    std::vector<nghttp2_nv> hdrs = {
        Header(":method", "POST"),
        Header(":scheme", "http"),
        Header(":path", kPath),
        Header(":authority", authority),
        Header("content-type", "application/grpc"),
        Header("te", "trailers"),
        Header("grpc-timeout", timeout),
        Header("user-agent", "mixmatch-bench-http2"),
    };
    if (!o_.connect.token.empty()) hdrs.push_back(Header("authorization", bearer));
    pb::StreamRequest config;
    for (H2Stream* s : c->streams) {
      nghttp2_data_provider source;
      source.source.ptr = s;
      source.read_callback = &H2Worker::ReadOut;
      s->id = nghttp2_submit_request(c->session, nullptr, hdrs.data(), hdrs.size(), &source, s);
      if (s->id < 0) {
        Finish(s, absl::InternalError(
                      absl::StrCat("nghttp2_submit_request: ", nghttp2_strerror(s->id))));
        continue;
      }
      FillConfig(o_, s->t.index, &config);
      Append(s, config);
    }
    Flush(c);
  }

  // Queues every due frame of `s` (and END_STREAM after the last).
  void Queue(H2Stream* s) {
    if (s->finished || s->writes_closed) return;
    const int64_t now = NowNs();
    for (; s->next < s->due; ++s->next) {
      FillFrame(o_, s->next, &frame_);
      TallySend(now, s->next, pacer_, plan_, &s->t);
      Append(s, frame_);
    }
    if (s->next >= plan_.total()) {
      s->writes_closed = true;
      Resume(s);
    }
  }

  // One length-prefixed gRPC message onto the stream's outgoing bytes.
  void Append(H2Stream* s, const pb::StreamRequest& m) {
    const size_t len = m.ByteSizeLong();
    const size_t at = s->out.size();
    s->out.resize(at + 5 + len);
    uint8_t* p = reinterpret_cast<uint8_t*>(&s->out[at]);
    p[0] = 0;  // not compressed
    p[1] = static_cast<uint8_t>(len >> 24);
    p[2] = static_cast<uint8_t>(len >> 16);
    p[3] = static_cast<uint8_t>(len >> 8);
    p[4] = static_cast<uint8_t>(len);
    m.SerializeWithCachedSizesToArray(p + 5);
    Resume(s);
  }

  void Resume(H2Stream* s) {
    if (!s->deferred || s->conn->dead) return;
    s->deferred = false;
    nghttp2_session_resume_data(s->conn->session, s->id);
  }

  static ssize_t ReadOut(nghttp2_session*, int32_t, uint8_t* buf, size_t length, uint32_t* flags,
                         nghttp2_data_source* source, void*) {
    H2Stream* s = static_cast<H2Stream*>(source->ptr);
    const size_t n = std::min(length, s->out.size() - s->out_taken);
    std::memcpy(buf, s->out.data() + s->out_taken, n);
    s->out_taken += n;
    if (s->out_taken == s->out.size()) {
      s->out.clear();
      s->out_taken = 0;
      if (s->writes_closed) {
        *flags |= NGHTTP2_DATA_FLAG_EOF;
      } else if (n == 0) {
        s->deferred = true;
        return NGHTTP2_ERR_DEFERRED;
      }
    }
    return static_cast<ssize_t>(n);
  }

  static int OnHeader(nghttp2_session* session, const nghttp2_frame* frame, const uint8_t* name,
                      size_t namelen, const uint8_t* value, size_t valuelen, uint8_t, void*) {
    if (frame->hd.type != NGHTTP2_HEADERS) return 0;
    auto* s =
        static_cast<H2Stream*>(nghttp2_session_get_stream_user_data(session, frame->hd.stream_id));
    if (s == nullptr) return 0;
    const absl::string_view n(reinterpret_cast<const char*>(name), namelen);
    const absl::string_view v(reinterpret_cast<const char*>(value), valuelen);
    if (n == ":status") {
      absl::SimpleAtoi(v, &s->http_status);
    } else if (n == "grpc-status") {
      if (!absl::SimpleAtoi(v, &s->grpc_status)) s->grpc_status = 2;  // UNKNOWN
    } else if (n == "grpc-message") {
      s->grpc_message = PercentDecode(v);
    }
    return 0;
  }

  static int OnData(nghttp2_session* session, uint8_t, int32_t stream_id, const uint8_t* data,
                    size_t len, void* user) {
    auto* s = static_cast<H2Stream*>(nghttp2_session_get_stream_user_data(session, stream_id));
    if (s == nullptr || s->finished) return 0;
    s->in.append(reinterpret_cast<const char*>(data), len);
    static_cast<H2Conn*>(user)->worker->Parse(s);
    return 0;
  }

  static int OnClose(nghttp2_session* session, int32_t stream_id, uint32_t error_code, void* user) {
    auto* s = static_cast<H2Stream*>(nghttp2_session_get_stream_user_data(session, stream_id));
    if (s == nullptr || s->finished) return 0;
    absl::Status status;
    if (s->grpc_status >= 0) {
      status = absl::Status(static_cast<absl::StatusCode>(s->grpc_status), s->grpc_message);
    } else if (s->http_status != 0 && s->http_status != 200) {
      status = absl::UnknownError(absl::StrCat("HTTP status ", s->http_status));
    } else if (error_code == NGHTTP2_CANCEL) {
      status = absl::CancelledError("stream cancelled");
    } else if (error_code != NGHTTP2_NO_ERROR) {
      status = absl::UnavailableError(
          absl::StrCat("stream reset: ", nghttp2_http2_strerror(error_code)));
    } else {
      status = absl::InternalError("stream ended without grpc-status");
    }
    static_cast<H2Conn*>(user)->worker->Finish(s, status);
    return 0;
  }

  // Every whole message in the stream's received bytes.
  void Parse(H2Stream* s) {
    const int64_t now = NowNs();
    size_t at = 0;
    while (s->in.size() - at >= 5) {
      const auto* p = reinterpret_cast<const uint8_t*>(s->in.data() + at);
      const size_t len = (size_t{p[1]} << 24) | (size_t{p[2]} << 16) | (size_t{p[3]} << 8) | p[4];
      if (s->in.size() - at - 5 < len) break;
      if (p[0] != 0 || !resp_.ParseFromArray(p + 5, static_cast<int>(len))) {
        nghttp2_submit_rst_stream(s->conn->session, NGHTTP2_FLAG_NONE, s->id,
                                  NGHTTP2_PROTOCOL_ERROR);
        return Finish(s, absl::InternalError(p[0] != 0 ? "compressed answer (not asked for)"
                                                       : "unparseable StreamResponse"));
      }
      TallyResponse(resp_, now, pacer_, plan_, shared_, &s->t);
      at += 5 + len;
    }
    s->in.erase(0, at);
  }

  void Finish(H2Stream* s, absl::Status status) {
    if (s->finished) return;
    s->finished = true;
    ++finished_;
    if (!status.ok()) {
      absl::MutexLock lock(&shared_->mu);
      ++shared_->failed;
    }
    s->t.status = std::move(status);
  }

  // The connection is gone: every stream still on it fails with `why`.
  void Fail(H2Conn* c, const absl::Status& why) {
    if (c->dead) return;
    c->dead = true;
    for (H2Stream* s : c->streams) Finish(s, why);
    if (c->fd >= 0) epoll_ctl(epfd_, EPOLL_CTL_DEL, c->fd, nullptr);
  }

  void CancelAll() {
    for (auto& s : streams_) {
      if (s->finished || s->conn->dead) continue;
      nghttp2_submit_rst_stream(s->conn->session, NGHTTP2_FLAG_NONE, s->id, NGHTTP2_CANCEL);
    }
  }

  void Receive(H2Conn* c) {
    uint8_t buf[65536];
    for (;;) {
      const ssize_t n = recv(c->fd, buf, sizeof buf, 0);
      if (n > 0) {
        const ssize_t used = nghttp2_session_mem_recv(c->session, buf, static_cast<size_t>(n));
        if (used < 0) {
          return Fail(c, absl::InternalError(
                             absl::StrCat("HTTP/2: ", nghttp2_strerror(static_cast<int>(used)))));
        }
        if (static_cast<size_t>(n) < sizeof buf) return;  // level-triggered: no EAGAIN read
        continue;
      }
      if (n == 0) return Fail(c, absl::UnavailableError("connection closed by the server"));
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return;
      return Fail(c, absl::UnavailableError(absl::StrCat("recv: ", std::strerror(errno))));
    }
  }

  void FlushAll() {
    for (auto& c : conns_) Flush(c.get());
  }

  // Everything nghttp2 has to send on `c`, in one send() when the socket takes it.
  void Flush(H2Conn* c) {
    if (c->dead) return;
    for (;;) {
      const uint8_t* data = nullptr;
      const ssize_t n = nghttp2_session_mem_send(c->session, &data);
      if (n < 0) {
        return Fail(c, absl::InternalError(
                           absl::StrCat("HTTP/2: ", nghttp2_strerror(static_cast<int>(n)))));
      }
      if (n == 0) break;
      c->wbuf.append(reinterpret_cast<const char*>(data), static_cast<size_t>(n));
    }
    while (c->wtaken < c->wbuf.size()) {
      const ssize_t n =
          send(c->fd, c->wbuf.data() + c->wtaken, c->wbuf.size() - c->wtaken, MSG_NOSIGNAL);
      if (n >= 0) {
        c->wtaken += static_cast<size_t>(n);
        continue;
      }
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        if (!c->want_out) Arm(c, true);
        return;
      }
      return Fail(c, absl::UnavailableError(absl::StrCat("send: ", std::strerror(errno))));
    }
    c->wbuf.clear();
    c->wtaken = 0;
    if (c->want_out) Arm(c, false);
  }

  void Arm(H2Conn* c, bool out) {
    c->want_out = out;
    epoll_event ev{};
    ev.events = EPOLLIN | (out ? static_cast<uint32_t>(EPOLLOUT) : 0u);
    ev.data.ptr = c;
    epoll_ctl(epfd_, EPOLL_CTL_MOD, c->fd, &ev);
  }

  const BenchOptions& o_;
  const BenchPlan& plan_;
  Pacer pacer_;
  BenchShared* const shared_;
  int epfd_ = -1;
  pb::StreamRequest frame_;  // reused for every frame
  pb::StreamResponse resp_;  // reused for every answer
  std::vector<std::unique_ptr<H2Conn>> conns_;
  std::vector<std::unique_ptr<H2Stream>> streams_;
  int finished_ = 0;
};

}  // namespace

absl::StatusOr<BenchResult> RunBenchHttp2(const BenchOptions& o, const BenchPlan& plan) {
  if (!o.connect.tls_ca_file.empty()) {
    return absl::InvalidArgumentError(
        "bench: --engine http2 speaks plaintext only; use --engine grpc with TLS");
  }
  std::string host, port;
  if (!SplitTarget(o.target, &host, &port)) {
    return absl::InvalidArgumentError(
        absl::StrCat("bench: --engine http2 needs a host:port target, not \"", o.target, "\""));
  }
  BenchShared shared;
  std::vector<std::unique_ptr<H2Worker>> workers;
  for (int w = 0; w < plan.workers; ++w) {
    workers.push_back(std::make_unique<H2Worker>(o, plan, w, &shared));
  }
  // Connection c is the (c / W)-th of worker c % W.
  for (int c = 0; c < plan.connections; ++c) workers[c % plan.workers]->AddConnection();
  for (int i = 0; i < plan.streams; ++i) {
    const int c = i % plan.connections;
    auto s = std::make_unique<H2Stream>(i);
    s->next = plan.FirstFrame(i);
    workers[c % plan.workers]->AddStream(c / plan.workers, std::move(s));
  }
  std::vector<std::thread> threads;
  for (auto& w : workers) threads.emplace_back([&w, &host, &port] { w->Run(host, port); });
  StartClockWhenSettled(o, plan, &shared);
  for (std::thread& t : threads) t.join();
  std::vector<const StreamTally*> tallies(plan.streams, nullptr);
  for (auto& w : workers) {
    for (auto& s : w->streams()) tallies[s->t.index] = &s->t;
  }
  return Summarize(o, plan, &shared, tallies);
}

}  // namespace mixmatch::client::internal
