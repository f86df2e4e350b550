// The live page's bridge (server/live_page.h) in an in-process server: off by default; the
// page and its API over HTTP (a raw socket client), errors named; the WebSocket bridge (the
// civetweb client) as one StreamReaction call of the server, with the server's own validation;
// bearer tokens on the API and the socket.
#include <arpa/inet.h>
#include <civetweb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "gtest/gtest.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "tests/server/server_test_util.h"
#include "viz/viewer.h"

namespace mixmatch::testing {
namespace {

struct HttpReply {
  int status = 0;
  std::string body;
};

// One HTTP/1.1 request over a fresh loopback connection; the server closes it after replying.
HttpReply Http(int port, const std::string& method, const std::string& target,
               const std::string& body = "") {
  HttpReply r;
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    close(fd);
    return r;
  }
  const std::string req =
      absl::StrCat(method, " ", target, " HTTP/1.1\r\nHost: 127.0.0.1\r\n",
                   "Content-Length: ", body.size(), "\r\nConnection: close\r\n\r\n", body);
  (void)!write(fd, req.data(), req.size());
  std::string all;
  char buf[65536];
  for (ssize_t n; (n = read(fd, buf, sizeof(buf))) > 0;) all.append(buf, static_cast<size_t>(n));
  close(fd);
  if (all.size() > 12) r.status = std::atoi(all.substr(9, 3).c_str());
  if (const size_t at = all.find("\r\n\r\n"); at != std::string::npos) r.body = all.substr(at + 4);
  return r;
}

// A WebSocket client that collects the bridge's messages until it closes.
struct Socket {
  absl::Mutex mu;
  std::vector<std::string> messages ABSL_GUARDED_BY(mu);
  bool closed ABSL_GUARDED_BY(mu) = false;
  mg_connection* conn = nullptr;

  bool Open(int port, const std::string& path) {
    char err[256] = {};
    conn = mg_connect_websocket_client(
        "127.0.0.1", port, 0, err, sizeof(err), path.c_str(), nullptr,
        [](mg_connection*, int bits, char* data, size_t len, void* user) {
          auto* s = static_cast<Socket*>(user);
          if ((bits & 0xf) == MG_WEBSOCKET_OPCODE_TEXT) {
            absl::MutexLock lock(&s->mu);
            s->messages.emplace_back(data, len);
          }
          return 1;
        },
        [](const mg_connection*, void* user) {
          auto* s = static_cast<Socket*>(user);
          absl::MutexLock lock(&s->mu);
          s->closed = true;
        },
        this);
    return conn != nullptr;
  }
  void Send(const std::string& text) {
    mg_websocket_client_write(conn, MG_WEBSOCKET_OPCODE_TEXT, text.data(), text.size());
  }
  // The messages once the bridge closed the socket (or after 10 s).
  std::vector<std::string> WaitClosed() {
    absl::MutexLock lock(&mu);
    mu.AwaitWithTimeout(absl::Condition(
                            +[](bool* c) { return *c; }, &closed),
                        absl::Seconds(10));
    return messages;
  }
  ~Socket() {
    if (conn != nullptr) mg_close_connection(conn);
  }
};

std::string FrameJson(int seq, const Frames& f) {
  std::string s = absl::StrCat("{\"frame\":{\"seq\":", seq, ",\"pose\":{\"positions\":[");
  for (int i = 0; i < f.cols(); ++i) absl::StrAppend(&s, i ? "," : "", f(seq, i));
  return s + "]}}}";
}

class LivePage : public ServerFixture {
 protected:
  void SetUp() override {
    ServerFixture::SetUp();
    if (!viz::ViewerAvailable()) GTEST_SKIP() << "this build has no page scripts (viz/web)";
    WriteTinyModel(root_, "tiny", "1", 4, true, 0);
    options_.listen.web_port = 0;
    options_.jobs.sbu_dir = root_ + "/no-sbu-here";
  }
};

TEST_F(ServerFixture, LivePageIsOffByDefault) {
  WriteTinyModel(root_, "tiny", "1", 4, true, 0);
  StartServer();
  EXPECT_EQ(server_->web_port(), -1);
}

TEST_F(LivePage, ServesThePageAndItsApiWithNamedErrors) {
  StartServer();
  const int port = server_->web_port();
  ASSERT_GT(port, 0);
  HttpReply r = Http(port, "GET", "/");
  EXPECT_EQ(r.status, 200);
  EXPECT_NE(r.body.find("mixmatchLive"), std::string::npos);
  r = Http(port, "GET", "/api/models");
  ASSERT_EQ(r.status, 200) << r.body;
  auto models = Json::Parse(r.body);
  ASSERT_TRUE(models.ok()) << r.body;
  EXPECT_EQ(models->items()[0].find("name")->as_string(), "tiny");
  EXPECT_TRUE(models->items()[0].find("streamable")->as_bool());
  EXPECT_EQ(models->items()[0].find("joint_names")->items().size(), 15u);
  r = Http(port, "GET", "/api/leaders");
  EXPECT_EQ(r.status, 404);
  EXPECT_NE(r.body.find("SBU data set could not be read"), std::string::npos) << r.body;
  EXPECT_EQ(r.body.find(root_), std::string::npos) << "no server path in the answer";
  // Uploads: a good JSON leader comes back in the model's joints; errors name file and line.
  MotionClip clip;
  clip.joint_names = Skeleton::Sbu15().joint_names();
  clip.fps = 30;
  clip.leader = SyntheticLeader(6);
  auto text = FormatMotion(clip, MotionFormat::kJson);
  ASSERT_TRUE(text.ok());
  r = Http(port, "POST", "/api/upload?name=lead.json&model=tiny", *text);
  ASSERT_EQ(r.status, 200) << r.body;
  auto back = ParseMotion(r.body, "reply", MotionFormat::kJson);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->num_frames(), 6);
  EXPECT_EQ(back->fps, 30);
  {  // No follower in an upload: the page's follower start is 1 m in front of the leader.
    auto j = Json::Parse(r.body);
    ASSERT_TRUE(j.ok());
    const Json* fs = j->find("follower_start");
    ASSERT_NE(fs, nullptr) << r.body.substr(0, 300);
    ASSERT_EQ(fs->items().size(), 3u);
    float want[3];
    PointInFront(*SpecForSkeleton(Skeleton::Sbu15(), Heading::kRobust), clip.leader.row(0).data(),
                 1.0, want);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(fs->items()[a].as_number(), want[a], 1e-5) << a;
  }
  r = Http(port, "POST", "/api/upload?name=bad.bvh&model=tiny",
           "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n");
  EXPECT_EQ(r.status, 400);
  EXPECT_TRUE(absl::StartsWith(r.body, "bad.bvh:4: ")) << r.body;
  // A CMU mocap BVH: mapped by the cmu rig, in metres from the rig's unit.
  if (auto cmu = ReadFileToString("/usr/share/assimp/models/BVH/01_01.bvh"); cmu.ok()) {
    r = Http(port, "POST", "/api/upload?name=01_01.bvh&model=tiny", *cmu);
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
    auto lead = ParseMotion(r.body, "reply", MotionFormat::kJson);
    ASSERT_TRUE(lead.ok()) << lead.status();
    EXPECT_EQ(lead->num_joints(), 15);
    EXPECT_GT(lead->leader(0, 1), 1.2f);  // HEAD's height, metres
    EXPECT_LT(lead->leader(0, 1), 2.0f);
  }
  r = Http(port, "POST", "/api/upload?name=notes.doc&model=tiny", "x");
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.body.find("notes.doc"), std::string::npos) << r.body;
  r = Http(port, "POST", "/api/upload?name=lead.json&model=nope", *text);
  EXPECT_EQ(r.status, 404);
  r = Http(port, "GET", "/elsewhere");
  EXPECT_EQ(r.status, 404);
}

TEST_F(LivePage, WebSocketIsAStreamReactionCallOfTheServer) {
  StartServer();
  const int port = server_->web_port();
  const Frames leader = SyntheticLeader(5);
  {
    Socket s;
    ASSERT_TRUE(s.Open(port, "/ws"));
    s.Send(
        "{\"config\":{\"model\":{\"name\":\"tiny\"},\"label\":{\"classNames\":[\"kicking\"]},"
        "\"fps\":15,\"clientId\":\"test\"}}");
    for (int t = 0; t < 5; ++t) s.Send(FrameJson(t, leader));
    s.Send("{\"writesDone\":true}");
    const std::vector<std::string> m = s.WaitClosed();
    ASSERT_EQ(m.size(), 7u) << absl::StrJoin(m, "\n");  // started, 5 frames, status
    EXPECT_NE(m[0].find("\"started\""), std::string::npos) << m[0];
    for (int t = 0; t < 5; ++t) {
      auto j = Json::Parse(m[1 + t]);
      ASSERT_TRUE(j.ok()) << m[1 + t];
      const Json* f = j->find("frame");
      ASSERT_NE(f, nullptr) << m[1 + t];
      EXPECT_EQ(f->find("pose")->find("positions")->items().size(), 45u);
    }
    EXPECT_NE(m[6].find("\"code\":\"OK\""), std::string::npos) << m[6];
  }
  {  // The server's own validation answers, as for any gRPC client.
    Socket s;
    ASSERT_TRUE(s.Open(port, "/ws"));
    s.Send(FrameJson(0, leader));
    const std::vector<std::string> m = s.WaitClosed();
    ASSERT_EQ(m.size(), 1u);
    EXPECT_NE(m[0].find("FAILED_PRECONDITION"), std::string::npos) << m[0];
    EXPECT_NE(m[0].find("received before the session config"), std::string::npos) << m[0];
  }
  {
    Socket s;
    ASSERT_TRUE(s.Open(port, "/ws"));
    s.Send("not json");
    const std::vector<std::string> m = s.WaitClosed();
    ASSERT_EQ(m.size(), 1u);
    EXPECT_NE(m[0].find("INVALID_ARGUMENT"), std::string::npos) << m[0];
    EXPECT_NE(m[0].find("websocket message: not a StreamRequest"), std::string::npos) << m[0];
  }
  EXPECT_EQ(ActiveSessionsSettled(), 0);
}

TEST_F(LivePage, TokensGuardTheApiAndTheSocket) {
  const std::string tokens = root_ + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "user-token\n").ok());
  options_.security.tokens_file = tokens;
  StartServer();
  const int port = server_->web_port();
  EXPECT_EQ(Http(port, "GET", "/").status, 200);  // the page itself asks for the token
  HttpReply r = Http(port, "GET", "/api/models");
  EXPECT_EQ(r.status, 401);
  EXPECT_NE(r.body.find("unauthenticated"), std::string::npos) << r.body;
  EXPECT_EQ(Http(port, "GET", "/api/models?token=wrong").status, 401);
  EXPECT_EQ(Http(port, "GET", "/api/models?token=user-token").status, 200);
  Socket refused;
  EXPECT_FALSE(refused.Open(port, "/ws"));
  Socket s;
  ASSERT_TRUE(s.Open(port, "/ws?token=user-token"));
  s.Send(
      "{\"config\":{\"model\":{\"name\":\"tiny\"},\"label\":{\"values\":[1,0,0,0,0,0]},\"fps\":15}"
      "}");
  s.Send("{\"writesDone\":true}");
  const std::vector<std::string> m = s.WaitClosed();
  ASSERT_EQ(m.size(), 2u) << absl::StrJoin(m, "\n");
  EXPECT_NE(m[1].find("\"code\":\"OK\""), std::string::npos) << m[1];
}

}  // namespace
}  // namespace mixmatch::testing
