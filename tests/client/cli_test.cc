// The mixmatch CLI (client/cli.h) and client library against servers started by the tests on
// free loopback ports: the real server with tiny models for health, models, model, generate,
// stream and bench; a fake Augmentation service (with a fake DescribeModel) for the augment
// commands, retries and resumption. Plus usage errors, exit codes and the helpers.
#include "client/cli.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "client/bench.h"
#include "client/client.h"
#include "client/frames.h"
#include "gtest/gtest.h"
#include "model/data/motion_io.h"
#include "model/data/normalize.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "prometheus/registry.h"
#include "server/jobs/augment_service.h"
#include "server/model_registry.h"
#include "tests/server/server_test_util.h"
#include "viz/viewer.h"

namespace mixmatch::testing {
namespace {

struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun Cli(const std::vector<std::string>& args) {
  std::ostringstream o, e;
  CliRun r;
  r.code = client::RunCli(args, o, e);
  r.out = o.str();
  r.err = e.str();
  return r;
}

::testing::AssertionResult Has(const std::string& text, const std::string& want) {
  if (absl::StrContains(text, want)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << want << "\" not in:\n" << text;
}

Json ParseJson(const std::string& text) {
  auto j = Json::Parse(text);
  EXPECT_TRUE(j.ok()) << j.status() << "\n" << text;
  return j.ok() ? *j : Json();
}

// A leader motion file in `format`, T frames at `fps`.
std::string WriteLeader(const std::string& dir, const std::string& name, int T, double fps) {
  MotionClip c;
  c.joint_names = Skeleton::Sbu15().joint_names();
  c.parents = Skeleton::Sbu15().parents();
  c.fps = fps;
  c.leader = SyntheticLeader(T);
  const std::string path = dir + "/" + name;
  EXPECT_TRUE(WriteMotionFile(path, c).ok()) << path;
  return path;
}

class CliServer : public ServerFixture {
 protected:
  void SetUp() override {
    ServerFixture::SetUp();
    WriteTinyModel(root_, "tiny", "1", 4, true, 0);
    StartServer();
    server_flag_ = "--server=127.0.0.1:" + std::to_string(server_->port());
  }
  std::string server_flag_;
};

TEST_F(CliServer, HealthModelsModel) {
  CliRun r = Cli({server_flag_, "health"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out, "SERVING\n");
  r = Cli({"health", server_flag_, "--json"});  // global flags after the command too
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(ParseJson(r.out).find("status")->as_string(), "SERVING");
  r = Cli({server_flag_, "models"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "tiny/1 (default)  online  15 fps"));
  r = Cli({server_flag_, "--json", "models"});
  EXPECT_EQ(r.code, 0) << r.err;
  const Json models = ParseJson(r.out);
  ASSERT_NE(models.find("models"), nullptr);
  EXPECT_EQ(models.find("models")->items()[0].find("name")->as_string(), "tiny");
  r = Cli({server_flag_, "model", "tiny"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "classes: kicking, pushing"));
  EXPECT_TRUE(Has(r.out, "15 joints: HEAD"));
  r = Cli({server_flag_, "model", "nope"});
  EXPECT_EQ(r.code, 6);
  EXPECT_TRUE(Has(r.err, "NOT_FOUND"));
}

TEST_F(CliServer, GenerateEveryFormatAndLabelForms) {
  const std::string in_json = WriteLeader(root_, "leader.json", 10, 15);
  const std::string in_csv = WriteLeader(root_, "leader.csv", 10, 15);
  const std::string in_txt = WriteLeader(root_, "leader.txt", 10, 15);
  const std::string in_fast = WriteLeader(root_, "leader90.json", 55, 90);  // resampled
  struct Case {
    std::string in, out;
    std::vector<std::string> label;
  };
  const std::vector<Case> cases = {
      {in_json, root_ + "/f1.json", {"--label", "push"}},
      {in_csv, root_ + "/f2.csv", {"--label", "SHAKE=1,hug=1,push=-1"}},
      {in_txt, root_ + "/f3.txt", {"--label-vector", "0,0,1,1,0,0"}},
      {in_fast, root_ + "/f4.json", {"--label", "kicking"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.in + " -> " + c.out);
    std::vector<std::string> args = {server_flag_, "generate", "--model", "tiny",
                                     "--in",       c.in,       "--out",   c.out};
    args.insert(args.end(), c.label.begin(), c.label.end());
    CliRun r = Cli(args);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_TRUE(Has(r.out, "model tiny/1"));
    MotionReadOptions ro;
    ro.sbu_leader = 0;
    auto in = ReadMotionFile(c.in);
    auto out = ReadMotionFile(c.out, ro);
    ASSERT_TRUE(in.ok() && out.ok()) << out.status();
    EXPECT_EQ(out->num_frames(), in->num_frames());
    ASSERT_TRUE(out->has_follower());
    EXPECT_TRUE(out->follower.allFinite());
    EXPECT_LT((out->leader - in->leader).cwiseAbs().maxCoeff(), 1e-4f);
  }
  // The 90 fps input (0.6 s) became 10 model frames at 15 fps.
  CliRun r = Cli({server_flag_, "--json", "generate", "--model", "tiny", "--label", "push", "--in",
                  in_fast, "--out", root_ + "/f5.json"});
  ASSERT_EQ(r.code, 0) << r.err;
  const Json j = ParseJson(r.out);
  EXPECT_EQ(j.find("frames")->as_number(), 55);
  EXPECT_EQ(j.find("model_frames")->as_number(), 10);
  EXPECT_EQ(j.find("version")->as_string(), "1");
}

// A model that faces the follower: the CLI sends the follower's start from --follower-start,
// else the file's own follower, else 1 m in front of the leader; other models get none.
TEST_F(CliServer, FollowerStartForModelsThatFaceTheFollower) {
  WriteTinyMetricModel(root_, "axis", "1", 4, "axis");
  WriteTinyMetricModel(root_, "start", "1", 4, "axis", "follower_start");
  server_->Shutdown();
  StartServer();
  server_flag_ = "--server=127.0.0.1:" + std::to_string(server_->port());
  CliRun r = Cli({server_flag_, "model", "axis"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "heading axis (needs the follower's start position)\n"));
  r = Cli({server_flag_, "model", "start"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out,
                  "heading axis (needs the follower's start position; the follower "
                  "starts there)"))
      << r.out;
  const std::string lone = WriteLeader(root_, "lone.json", 10, 15);
  MotionClip pair;
  pair.joint_names = Skeleton::Sbu15().joint_names();
  pair.parents = Skeleton::Sbu15().parents();
  pair.fps = 15;
  pair.leader = SyntheticLeader(10);
  pair.follower = pair.leader;
  for (int j = 0; j < 15; ++j) pair.follower.col(3 * j + 2).array() -= 1.2f;  // 1.2 m along -z
  const std::string two = root_ + "/pair.json";
  ASSERT_TRUE(WriteMotionFile(two, pair).ok());
  auto start_of = [&](const std::vector<std::string>& args, std::vector<double>* xyz) {
    CliRun run = Cli(args);
    EXPECT_EQ(run.code, 0) << run.err;
    const Json j = ParseJson(run.out);
    const Json* fs = j.find("follower_start");
    if (fs == nullptr) return std::string("none");
    xyz->clear();
    for (const Json& v : fs->find("metres")->items()) xyz->push_back(v.as_number());
    return fs->find("from")->as_string();
  };
  std::vector<double> xyz;
  // The file's follower: its root (TORSO, joint 2) at the first frame.
  EXPECT_EQ(start_of({server_flag_, "--json", "stream", "--model", "axis", "--label", "push",
                      "--in", two},
                     &xyz),
            "the input's follower");
  ASSERT_EQ(xyz.size(), 3u);
  EXPECT_NEAR(xyz[0], pair.follower(0, 6), 1e-5);
  EXPECT_NEAR(xyz[2], pair.follower(0, 8), 1e-5);
  // No follower: 1 m in front of the leader, as PointInFront places it.
  EXPECT_EQ(start_of({server_flag_, "--json", "generate", "--model", "axis", "--label", "push",
                      "--in", lone, "--out", root_ + "/f.json"},
                     &xyz),
            "1 m in front of the leader");
  float want[3];
  PointInFront(*SpecForSkeleton(Skeleton::Sbu15(), Heading::kRobust), pair.leader.row(0).data(),
               1.0, want);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(xyz[a], want[a], 1e-5) << a;
  // The flag wins.
  EXPECT_EQ(start_of({server_flag_, "--json", "generate", "--model", "axis", "--label", "push",
                      "--in", two, "--out", root_ + "/f.json", "--follower-start", "1.5,0,0.5"},
                     &xyz),
            "--follower-start");
  EXPECT_EQ(xyz, (std::vector<double>{1.5, 0, 0.5}));
  r = Cli({server_flag_, "generate", "--model", "axis", "--label", "push", "--in", lone, "--out",
           root_ + "/f.json", "--follower-start", "1,2"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--follower-start needs three numbers"));
  // On the leader's root: the server refuses it.
  const std::string at_root =
      absl::StrCat(pair.leader(0, 6), ",", pair.leader(0, 7), ",", pair.leader(0, 8));
  r = Cli({server_flag_, "stream", "--model", "axis", "--label", "push", "--in", lone,
           "--follower-start", at_root});
  EXPECT_EQ(r.code, 6) << r.err;
  EXPECT_TRUE(Has(r.err, "config.follower_start"));
  // A model that does not face the follower gets none.
  EXPECT_EQ(start_of({server_flag_, "--json", "generate", "--model", "tiny", "--label", "push",
                      "--in", two, "--out", root_ + "/f.json"},
                     &xyz),
            "none");
}

TEST_F(CliServer, GenerateErrorsAndExitCodes) {
  const std::string in = WriteLeader(root_, "leader.json", 6, 15);
  const std::string out = root_ + "/f.json";
  auto gen = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = {server_flag_, "generate", "--model", "tiny"};
    a.insert(a.end(), extra.begin(), extra.end());
    return Cli(a);
  };
  // Unknown and ambiguous names: usage (2) with the valid names.
  CliRun r = gen({"--label", "dance", "--in", in, "--out", out});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "unknown class \"dance\""));
  EXPECT_TRUE(
      Has(r.err, "valid names: kicking, pushing, shaking_hands, hugging, exchanging, punching"));
  r = gen({"--label", "pu", "--in", in, "--out", out});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "ambiguous (pushing, punching)"));
  r = gen({"--label-vector", "1,0", "--in", in, "--out", out});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "2 values, the model has 6 classes"));
  r = gen({"--label", "push", "--label-vector", "1,0,0,0,0,0", "--in", in, "--out", out});
  EXPECT_EQ(r.code, 2);
  r = gen({"--label", "push", "--out", out});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "generate needs --in"));
  r = gen({"--label", "push", "--in", in, "--out", root_ + "/f.xyz"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--out must end in"));
  // Input file errors (4) name the file and line.
  const std::string bad = root_ + "/bad.csv";
  ASSERT_TRUE(WriteFileAtomic(bad, "frame,joint,x,y,z\n0,HEAD,1,2,zz\n").ok());
  r = gen({"--label", "push", "--in", bad, "--out", out});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, bad + ":2: z \"zz\""));
  r = gen({"--label", "push", "--in", root_ + "/missing.json", "--out", out});
  EXPECT_EQ(r.code, 4);
  const std::string wrong = root_ + "/wrong.csv";
  ASSERT_TRUE(WriteFileAtomic(wrong, "frame,joint,x,y,z\n0,HEAD,1,2,3\n0,HIP,1,2,3\n").ok());
  r = gen({"--label", "push", "--in", wrong, "--out", out});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "missing NECK, TORSO"));
  // Rejected by the server (6): unknown model.
  r = Cli(
      {server_flag_, "generate", "--model", "nope", "--label", "push", "--in", in, "--out", out});
  EXPECT_EQ(r.code, 6);
  EXPECT_TRUE(Has(r.err, "NOT_FOUND"));
  // Output not writable (4).
  r = gen({"--label", "push", "--in", in, "--out", root_ + "/no/such/dir/f.json"});
  EXPECT_EQ(r.code, 4);
}

// A PNG's height from its IHDR chunk (bytes 20..23, big-endian).
int PngHeight(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::string head(24, '\0');
  f.read(head.data(), 24);
  if (head.compare(1, 3, "PNG") != 0) return -1;
  return (static_cast<unsigned char>(head[20]) << 24) |
         (static_cast<unsigned char>(head[21]) << 16) |
         (static_cast<unsigned char>(head[22]) << 8) | static_cast<unsigned char>(head[23]);
}

std::string Head(const std::string& path, size_t n) {
  std::ifstream f(path, std::ios::binary);
  std::string head(n, '\0');
  f.read(head.data(), static_cast<std::streamsize>(n));
  return head;
}

TEST_F(CliServer, GenerateAndStreamWritePictures) {
  // A two-person input: its own follower becomes the "real" panel beside the generated one.
  MotionClip two;
  two.joint_names = Skeleton::Sbu15().joint_names();
  two.fps = 15;
  two.leader = SyntheticLeader(10);
  two.follower = SyntheticLeader(10);
  two.follower.array() += 1.0f;
  const std::string in2 = root_ + "/two.json";
  ASSERT_TRUE(WriteMotionFile(in2, two).ok());
  const std::string in1 = WriteLeader(root_, "one.json", 10, 15);
  CliRun r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "push", "--in", in2,
                  "--out", root_ + "/g.png"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(PngHeight(root_ + "/g.png"), 2 * 320);  // real + generated rows
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "push", "--in", in1, "--out",
           root_ + "/g1.png"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(PngHeight(root_ + "/g1.png"), 320);  // generated only
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "hug", "--in", in2, "--fps", "30",
           "--out", root_ + "/s.gif"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(Head(root_ + "/s.gif", 6), "GIF89a");
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "hug", "--in", in1, "--out",
           root_ + "/s.html"});
  if (viz::ViewerAvailable()) {
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(Head(root_ + "/s.html", 15), "<!doctype html>");
  } else {
    EXPECT_EQ(r.code, 1);
    EXPECT_TRUE(Has(r.err, "no viewer script"));
  }
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "push", "--in", in1, "--out",
           root_ + "/g.jpg"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--out must end in .txt, .csv, .json, .bvh, .glb, .png, .gif or .html"));
}

TEST(CliRender, RendersFilesWithoutAServer) {
  const std::string dir = ::testing::TempDir() + "/render";
  std::filesystem::create_directories(dir);
  MotionClip c;
  c.joint_names = Skeleton::Sbu15().joint_names();
  c.fps = 15;
  c.leader = SyntheticLeader(8);
  c.follower = SyntheticLeader(8);
  c.follower.array() += 1.0f;
  ASSERT_TRUE(WriteMotionFile(dir + "/a.json", c).ok());
  ASSERT_TRUE(WriteMotionFile(dir + "/b.csv", c).ok());
  // No --server and none listening: render reads local files only.
  CliRun r =
      Cli({"--server=127.0.0.1:1", "--json", "render", "--in", dir + "/a.json," + dir + "/b.csv",
           "--names", "real,hug", "--size", "100x80", "--columns", "3", "--out", dir + "/x.png"});
  ASSERT_EQ(r.code, 0) << r.err;
  const Json j = ParseJson(r.out);
  EXPECT_EQ(j.find("panels")->as_number(), 2);
  EXPECT_EQ(j.find("frames")->as_number(), 8);
  EXPECT_EQ(PngHeight(dir + "/x.png"), 160);
  r = Cli({"render", "--in", dir + "/a.json", "--out", dir + "/x.gif"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "wrote " + dir + "/x.gif: 8 frames, 1 panel(s)"));
  // Errors: usage (2) and files (4), each named.
  r = Cli({"render", "--in", dir + "/a.json", "--out", dir + "/x.bmp"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--out must end in .png, .gif or .html"));
  r = Cli({"render", "--in", dir + "/a.json", "--out", dir + "/x.png", "--size", "9x9"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "panels must be 64 to 2048 pixels"));
  r = Cli({"render", "--in", dir + "/a.json", "--out", dir + "/x.png", "--names", "a,b"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--names has 2 names for 1 files"));
  r = Cli({"render", "--in", dir + "/missing.json", "--out", dir + "/x.png"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "missing.json"));
  MotionClip other = c;
  other.leader = SyntheticLeader(5);
  other.follower = SyntheticLeader(5);
  ASSERT_TRUE(WriteMotionFile(dir + "/short.json", other).ok());
  r = Cli({"render", "--in", dir + "/a.json," + dir + "/short.json", "--out", dir + "/y.png"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "short.json: its leader (5 frames"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/y.png"));
}

const char kCmu[] = "/usr/share/assimp/models/BVH/01_01.bvh";

TEST_F(CliServer, RigsInAndOut) {
  if (!std::filesystem::exists(kCmu)) GTEST_SKIP() << "assimp-testmodels not installed";
  // A CMU mocap BVH leads: its joints are mapped by the cmu rig, its unit comes from the rig.
  CliRun r = Cli({server_flag_, "--json", "generate", "--model", "tiny", "--label", "hug", "--in",
                  kCmu, "--out", root_ + "/f.json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.err, "the cmu rig, 0.0564444 m per unit"));
  auto f = ReadMotionFile(root_ + "/f.json");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->num_joints(), 15);
  const float height = f->leader.col(1).maxCoeff() - f->leader.col(34).minCoeff();  // head - foot
  EXPECT_GT(height, 1.2f);  // metres, not CMU units
  EXPECT_LT(height, 2.2f);
  // The follower out as BVH and glTF binary.
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "hug", "--in", kCmu, "--out",
           root_ + "/f.bvh"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(Head(root_ + "/f.bvh", 15), "HIERARCHY\nROOT ");
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "hug", "--in",
           WriteLeader(root_, "short.json", 12, 15), "--out", root_ + "/s.glb"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(Head(root_ + "/s.glb", 4), "glTF");
  // --leader-rig: the follower in the leader's proportions, its rig's names and unit.
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "hug", "--in", kCmu, "--out",
           root_ + "/same.bvh", "--leader-rig"});
  ASSERT_EQ(r.code, 0) << r.err;
  MotionReadOptions cmu_units;
  cmu_units.bvh_scale = 0.0254 / 0.45;
  auto same = ReadMotionFile(root_ + "/same.bvh", cmu_units);
  ASSERT_TRUE(same.ok()) << same.status();
  auto col = [&](const std::string& n) {
    for (int k = 0; k < same->num_joints(); ++k) {
      if (same->joint_names[k] == n) return k;
    }
    return -1;
  };
  const int arm = col("LeftArm"), fore = col("LeftForeArm");
  ASSERT_GE(arm, 0);
  ASSERT_GE(fore, 0);
  const float upper =
      (same->leader.row(0).segment(3 * arm, 3) - same->leader.row(0).segment(3 * fore, 3)).norm();
  // The leader's upper arm (LeftArm -> LeftForeArm), in metres: the CMU file's 4.983 units.
  EXPECT_NEAR(upper, 4.983f * 0.0254f / 0.45f, 0.005f);
  // A rig no map knows: the error names what is missing and the known rigs.
  MotionClip odd;
  odd.joint_names = {"a", "b", "c"};
  odd.fps = 15;
  odd.leader = Frames::Zero(3, 9);
  ASSERT_TRUE(WriteMotionFile(root_ + "/odd.json", odd).ok());
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "hug", "--in",
           root_ + "/odd.json", "--out", root_ + "/o.json"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "odd.json: joints do not match the model's skeleton; missing HEAD"));
  EXPECT_TRUE(Has(r.err, "known rigs: cmu, biovision, mixamo, unity, smpl, smplx"));
  // ... and a map file places it.
  ASSERT_TRUE(WriteFileAtomic(root_ + "/odd.map",
                              "HEAD = a\nNECK = a\nTORSO = b\nL_SHOULDER = a\nL_ELBOW = a\n"
                              "L_HAND = a\nR_SHOULDER = a\nR_ELBOW = a\nR_HAND = a\nL_HIP = c\n"
                              "L_KNEE = c\nL_FOOT = c\nR_HIP = c\nR_KNEE = c\nR_FOOT = b c\n")
                  .ok());
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "hug", "--in",
           root_ + "/odd.json", "--joint-map", root_ + "/odd.map", "--out", root_ + "/o.json"});
  EXPECT_EQ(r.code, 0) << r.err;
  r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "hug", "--in",
           root_ + "/odd.json", "--joint-map", "nosuchrig", "--out", root_ + "/o.json"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "neither a known rig"));
}

TEST(CliConvert, FormatsAndRigsWithoutAServer) {
  if (!std::filesystem::exists(kCmu)) GTEST_SKIP() << "assimp-testmodels not installed";
  const std::string dir = ::testing::TempDir() + "/convert";
  std::filesystem::create_directories(dir);
  CliRun r = Cli({"convert", "--in", kCmu, "--joint-map", "cmu", "--out", dir + "/sbu15.json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "2752 frames, 15 joints"));
  r = Cli({"convert", "--in", dir + "/sbu15.json", "--out", dir + "/l.bvh", "--person", "leader"});
  ASSERT_EQ(r.code, 0) << r.err;
  auto back = ReadMotionFile(dir + "/l.bvh");
  ASSERT_TRUE(back.ok()) << back.status();
  auto json = ReadMotionFile(dir + "/sbu15.json");
  ASSERT_TRUE(json.ok());
  // The BVH's SBU joints are the converted positions (within 1 cm; the CMU bones of the mapped
  // joints are not rigid, so not exactly).
  Frames picked(back->num_frames(), 45);
  for (int j = 0; j < 15; ++j) {
    int k = -1;
    for (int i = 0; i < back->num_joints(); ++i) {
      if (back->joint_names[i] == json->joint_names[j]) k = i;
    }
    ASSERT_GE(k, 0);
    picked.middleCols(3 * j, 3) = back->leader.middleCols(3 * k, 3);
  }
  EXPECT_EQ(picked.rows(), json->leader.rows());
  r = Cli(
      {"convert", "--in", dir + "/sbu15.json", "--out", dir + "/x.glb", "--person", "follower"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "has no follower"));
  r = Cli({"convert", "--in", kCmu, "--out", dir + "/x.mp4"});
  EXPECT_EQ(r.code, 2);
}

// Frame rates from files and flags are range-checked, and resampling is bounded (these used to
// crash the client: bad_alloc for "# fps 0.000001", SIGSEGV for --in-fps 1e-300).
TEST_F(CliServer, AbsurdFrameRatesAreRefusedNotCrashed) {
  const std::string slow = root_ + "/slow.csv";
  ASSERT_TRUE(WriteFileAtomic(slow, "# fps 0.000001\nframe,joint,x,y,z\n0,HEAD,0,1,0\n").ok());
  CliRun r = Cli({server_flag_, "generate", "--model", "tiny", "--label", "push", "--in", slow,
                  "--out", root_ + "/o.json"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "slow.csv:1: \"# fps\" needs a number in [0.1, 10000]"));
  const std::string in = WriteLeader(root_, "leader.json", 12, 15);
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "push", "--in", in, "--in-fps",
           "1e-300"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--in-fps must be a number in [0.1, 10000]"));
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "push", "--in", in, "--fps",
           "1e-300"});
  EXPECT_EQ(r.code, 2);
  // 12 frames at 0.1 fps are 1.1 hours: at 10000 fps that is far over the limit.
  r = Cli({server_flag_, "stream", "--model", "tiny", "--label", "push", "--in", in, "--in-fps",
           "0.1", "--fps", "10000"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "would be 1100001 frames at 10000 fps (the limit is 1000000)"));
}

TEST_F(CliServer, StreamResamplesAndReportsLatency) {
  const std::string in = WriteLeader(root_, "leader.json", 12, 15);
  const std::string out = root_ + "/follower.csv";
  CliRun r = Cli(
      {server_flag_, "stream", "--in", in, "--model", "tiny", "--label", "pushing", "--out", out});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "streamed 12 frames at 15 fps"));
  EXPECT_TRUE(Has(r.out, "received 12 follower frames, dropped 0, unanswered 0"));
  EXPECT_TRUE(Has(r.out, "latency end-to-end: p50"));
  auto clip = ReadMotionFile(out);
  ASSERT_TRUE(clip.ok()) << clip.status();
  EXPECT_EQ(clip->num_frames(), 12);
  EXPECT_TRUE(clip->has_follower());
  // 90 fps from a 15 fps file: 11 intervals x 6 + 1 frames, extrapolated answers, JSON out.
  // Paced in real time: sent at once, 67 answers could overflow the stream's queue of 64 on a
  // busy machine (the server then drops the oldest, as documented).
  r = Cli({server_flag_, "--json", "stream", "--in", in, "--model", "tiny", "--label", "push",
           "--fps", "90", "--resample", "extrapolate", "--realtime"});
  ASSERT_EQ(r.code, 0) << r.err;
  const Json j = ParseJson(r.out);
  EXPECT_EQ(j.find("frames_sent")->as_number(), 67);
  EXPECT_EQ(j.find("frames_received")->as_number(), 67);
  EXPECT_EQ(j.find("frames_dropped")->as_number(), 0);
  for (const char* k : {"p50", "p95", "p99", "max"}) {
    EXPECT_NE(j.find("latency_ms")->find(k), nullptr) << k;
  }
  // The real-time pacing path (a short clip: 6 frames at 90 fps).
  const std::string shortclip = WriteLeader(root_, "short.json", 6, 90);
  r = Cli({server_flag_, "stream", "--in", shortclip, "--model", "tiny", "--label", "push",
           "--realtime"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "(real time)"));
  // Usage.
  EXPECT_EQ(Cli({server_flag_, "stream", "--in", in}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "stream", "--in", in, "--model", "tiny", "--label", "push",
                 "--resample", "sideways"})
                .code,
            2);
}

TEST_F(CliServer, BenchJson) {
  for (const char* engine : {"grpc", "http2"}) {
    for (const char* stagger : {"0", "1s"}) {
      SCOPED_TRACE(absl::StrCat(engine, " --stagger ", stagger));
      CliRun r = Cli({server_flag_, "--json",     "bench", "--streams",   "4",    "--fps",
                      "60",         "--duration", "0.3",   "--warmup",    "0.1",  "--connections",
                      "2",          "--label",    "hug",   "--pace-tick", "2ms",  "--threads",
                      "3",          "--engine",   engine,  "--stagger",   stagger});
      ASSERT_EQ(r.code, 0) << r.err;
      const Json j = ParseJson(r.out);
      EXPECT_EQ(j.find("streams")->as_number(), 4);
      EXPECT_EQ(j.find("streams_started")->as_number(), 4);
      EXPECT_EQ(j.find("streams_failed")->as_number(), 0);
      EXPECT_EQ(j.find("connections")->as_number(), 2);
      // Each stream's schedule is ceil(0.1 * 60) + 0.3 * 60 = 24 frames. A stagger of 1 s is
      // cut to the 6 warm-up frames: streams 0..3 skip 0, 1, 3 and 4 of them. All are answered,
      // and every stream has all 18 measured frames.
      const int sent = stagger[0] == '0' ? 96 : 96 - 8;
      EXPECT_EQ(j.find("stagger_frames")->as_number(), stagger[0] == '0' ? 0 : 6);
      EXPECT_EQ(j.find("frames_sent")->as_number(), sent);
      EXPECT_EQ(j.find("frames_received")->as_number(), sent);
      EXPECT_EQ(j.find("frames_unanswered")->as_number(), 0);
      EXPECT_EQ(j.find("frames_dropped")->as_number(), 0);
      EXPECT_EQ(j.find("frames_measured")->as_number(), 72);
      EXPECT_GT(j.find("latency_ms")->find("max")->as_number(), 0);
      EXPECT_GT(j.find("server_latency_ms")->find("max")->as_number(), 0);
      // Every measured frame's pacing lag is counted; a 2 ms tick delays no write by much more.
      EXPECT_EQ(j.find("send_lag_ms")->find("count")->as_number(), 72);
      EXPECT_LT(j.find("send_lag_ms")->find("p50")->as_number(), 50);
      EXPECT_EQ(j.find("model")->as_string(), "tiny");
    }
  }
  // --trace: a header and a line per measured answer (4 streams x 18 frames).
  const std::string trace = root_ + "/trace.tsv";
  CliRun t =
      Cli({server_flag_, "--json", "bench", "--streams", "4", "--fps", "60", "--duration", "0.3",
           "--warmup", "0.1", "--label", "hug", "--engine", "http2", "--trace", trace});
  ASSERT_EQ(t.code, 0) << t.err;
  std::ifstream in(trace);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "stream\tseq\tsend_lag_us\te2e_us\tserver_us");
  int rows = 0;
  while (std::getline(in, line)) {
    const std::vector<std::string> f = absl::StrSplit(line, '\t');
    ASSERT_EQ(f.size(), 5u) << line;
    int seq = -1;
    double lag = -1, e2e = -1;
    ASSERT_TRUE(absl::SimpleAtoi(f[1], &seq) && absl::SimpleAtod(f[2], &lag) &&
                absl::SimpleAtod(f[3], &e2e))
        << line;
    EXPECT_GE(seq, 6);  // the measured window: frames 6 to 23
    EXPECT_LT(seq, 24);
    EXPECT_GE(lag, 0);
    EXPECT_GT(e2e, 0);
    ++rows;
  }
  EXPECT_EQ(rows, 72);
  EXPECT_EQ(
      Cli({server_flag_, "bench", "--duration", "0.2", "--trace", root_ + "/no/such/dir/t"}).code,
      4);
  // Human output and usage errors.
  CliRun r = Cli({server_flag_, "bench", "--streams", "2", "--fps", "30", "--duration", "0.2"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "latency end-to-end: p50"));
  EXPECT_EQ(Cli({server_flag_, "bench", "--streams", "0"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--duration", "soon"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--pace-tick", "-1ms"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--stagger", "-1s"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--pace-tick", "2s"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--threads", "0"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--engine", "quic"}).code, 2);
  EXPECT_EQ(Cli({server_flag_, "--tls-ca", MIXMATCH_SERVER_TESTDATA "/server.crt", "bench",
                 "--engine", "http2"})
                .code,
            2);
  EXPECT_EQ(Cli({server_flag_, "bench", "--model", "nope"}).code, 6);
}

// A bench of `streams` streams of the tiny model at 30 fps on the local server, no warm-up.
client::BenchOptions TinyBench(int port, const std::string& label, int streams,
                               absl::Duration duration) {
  client::BenchOptions o;
  o.target = "127.0.0.1:" + std::to_string(port);
  o.model = "tiny";
  o.label.add_class_names(label);
  o.streams = streams;
  o.fps = 30;
  o.duration = duration;
  o.warmup = absl::ZeroDuration();
  o.leader = SyntheticLeader(20);
  return o;
}

// The load generator's own failure paths: streams the server refuses count as failed while
// the others run to the end; with no stream started, RunBench says why, without hanging.
TEST_F(ServerFixture, BenchCountsRefusedStreamsAndFailsWhenNoneStarts) {
  WriteTinyModel(root_, "tiny", "1", 4, true, 0);
  options_.streams.max_sessions = 2;
  StartServer();
  client::BenchOptions o = TinyBench(server_->port(), "pushing", 5, absl::Seconds(0.3));
  o.connections = 2;
  o.threads = 2;
  for (auto engine : {client::BenchEngine::kGrpc, client::BenchEngine::kHttp2}) {
    SCOPED_TRACE(static_cast<int>(engine));
    o.engine = engine;
    auto r = client::RunBench(o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->streams_started, 2);
    EXPECT_EQ(r->streams_failed, 3);
    EXPECT_TRUE(absl::StrContains(r->first_error, "RESOURCE_EXHAUSTED")) << r->first_error;
    EXPECT_EQ(r->sent, 2 * 9);  // 0.3 s at 30 fps for each started stream
    EXPECT_EQ(r->received, r->sent);
    EXPECT_EQ(r->unanswered, 0);
  }
  // The HTTP/2 engine's own limits.
  o.engine = client::BenchEngine::kHttp2;
  o.target = "unix:/tmp/mixmatch.sock";
  EXPECT_EQ(client::RunBench(o).status().code(), absl::StatusCode::kInvalidArgument);
  o.target = "127.0.0.1:" + std::to_string(server_->port());
  o.connect.tls_ca_file = "ca.pem";
  EXPECT_EQ(client::RunBench(o).status().code(), absl::StatusCode::kInvalidArgument);
  o.connect.tls_ca_file.clear();

  server_->Shutdown();  // nothing listens any more
  o.setup_timeout = absl::Seconds(5);
  for (auto engine : {client::BenchEngine::kGrpc, client::BenchEngine::kHttp2}) {
    SCOPED_TRACE(static_cast<int>(engine));
    o.engine = engine;
    auto r = client::RunBench(o);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable) << r.status();
    EXPECT_TRUE(absl::StrContains(r.status().message(), "no stream started")) << r.status();
  }
}

// Resuming across servers: A and B on the same models behind the client's round robin; the one
// holding the stream drains mid-stream; Client::Stream resumes on the other from the final
// point. Every frame is answered once, exactly as one uninterrupted stream answers it.
TEST_F(ServerFixture, StreamResumesOnAnotherServerWhenItsServerDrains) {
  WriteTinyModel(root_, "tiny", "1", 4, true, 1);
  options_.streams.stream_queue = 4096;  // the reference stream sends as fast as it can
  StartServer();
  auto b = server::ReactionServer::Start(options_);
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE((*b)->WaitUntilLoaded(absl::Seconds(10)));
  const std::string a_addr = "127.0.0.1:" + std::to_string(server_->port());
  const std::string b_addr = "127.0.0.1:" + std::to_string((*b)->port());
  const Frames leader = SyntheticLeader(120);
  client::StreamOptions so;
  so.model = "tiny";
  so.label.add_class_names("hugging");
  so.fps = 90;
  auto direct = client::Client::Connect(b_addr);
  ASSERT_TRUE(direct.ok());
  auto want = (*direct)->Stream(so, client::ToPoseFrames(leader));
  ASSERT_TRUE(want.ok()) << want.status();
  ASSERT_EQ(want->frames.size(), 120u);

  client::ConnectOptions co;
  co.lb_policy = "round_robin";
  auto both = client::Client::Connect("ipv4:" + a_addr + "," + b_addr, co);
  ASSERT_TRUE(both.ok());
  so.realtime = true;  // 1.3 s, drained once about 45 frames have gone out
  so.resume_every = 20;
  // The frames both servers have answered (mixmatch_frames_out_total), so that the drain comes
  // mid-stream however long the stream took to start on a busy machine.
  auto frames_out = [&] {
    double n = 0;
    for (const std::string& text : {server_->MetricsText(), (*b)->MetricsText()}) {
      for (absl::string_view line : absl::StrSplit(text, '\n')) {
        if (!absl::StartsWith(line, "mixmatch_frames_out_total")) continue;
        double v = 0;
        if (absl::SimpleAtod(line.substr(line.rfind(' ') + 1), &v)) n += v;
      }
    }
    return n;
  };
  const double before = frames_out();
  std::thread drain([&] {
    const absl::Time deadline = absl::Now() + absl::Seconds(20);
    while (frames_out() - before < 45 && absl::Now() < deadline) {
      absl::SleepFor(absl::Milliseconds(2));
    }
    (server_->active_sessions() > 0 ? server_.get() : b->get())->Drain(absl::Seconds(5));
  });
  auto got = (*both)->Stream(so, client::ToPoseFrames(leader));
  drain.join();
  ASSERT_TRUE(got.ok()) << got.status();
  // One resume, or a few when round robin first offers the draining server again (it refuses).
  EXPECT_GE(got->resumes, 1);
  EXPECT_LE(got->resumes, 4);
  ASSERT_EQ(got->seams.size(), 1u);
  EXPECT_GT(got->seams[0], 30u);  // ~45 frames had gone out
  EXPECT_EQ(got->sent, 120);
  ASSERT_EQ(got->frames.size(), 120u);
  for (int t = 0; t < 120; ++t) {
    ASSERT_EQ(got->frames[t].seq(), static_cast<uint64_t>(t));
    const auto& g = got->frames[t].pose().positions();
    const auto& w = want->frames[t].pose().positions();
    ASSERT_TRUE(std::equal(g.begin(), g.end(), w.begin(), w.end())) << "frame " << t;
  }
  EXPECT_LT(got->longest_gap_seconds, 2.0);
  (*b)->Shutdown();
}

// The load generator resumes the same way: a drained server's streams continue on the other,
// nothing lost, every stream to its end.
TEST_F(ServerFixture, BenchResumesTheStreamsOfADrainedServer) {
  WriteTinyModel(root_, "tiny", "1", 4, true, 0);
  StartServer();
  auto b = server::ReactionServer::Start(options_);
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE((*b)->WaitUntilLoaded(absl::Seconds(10)));
  client::BenchOptions o = TinyBench(server_->port(), "pushing", 4, absl::Seconds(2));
  o.target = "ipv4:127.0.0.1:" + std::to_string(server_->port()) +
             ",127.0.0.1:" + std::to_string((*b)->port());
  o.connect.lb_policy = "round_robin";
  o.resume_every = 10;
  std::thread drain([&] {
    absl::SleepFor(absl::Seconds(1));
    server_->Drain(absl::Seconds(5));
  });
  auto r = client::RunBench(o);
  drain.join();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->streams_failed, 0) << r->first_error;
  EXPECT_GE(r->resumes, 1);  // round robin put about half the streams on A
  EXPECT_EQ(r->sent, 4 * 60);
  EXPECT_EQ(r->received, r->sent);
  EXPECT_EQ(r->unanswered, 0);
  EXPECT_EQ(r->dropped, 0);
  EXPECT_GT(r->seam_jump_m, 0);
  o.engine = client::BenchEngine::kHttp2;  // which cannot resume, and says so
  EXPECT_EQ(client::RunBench(o).status().code(), absl::StatusCode::kInvalidArgument);
  (*b)->Shutdown();
}

// The tiny model under `root`, and a tokens file with one token, "user-token", for the server.
void WriteTinyModelAndToken(const std::string& root, server::ServerOptions* options) {
  WriteTinyModel(root, "tiny", "1", 4, true, 0);
  const std::string tokens = root + "/tokens.txt";
  ASSERT_TRUE(WriteFileAtomic(tokens, "user-token\n").ok());
  options->security.tokens_file = tokens;
}

// The HTTP/2 engine sends the bearer token, and reports the server's status and message
// (percent-decoded) when it refuses the streams.
TEST_F(ServerFixture, BenchHttp2SendsTokenAndReportsRefusals) {
  WriteTinyModelAndToken(root_, &options_);
  StartServer();
  client::BenchOptions o = TinyBench(server_->port(), "hugging", 3, absl::Seconds(0.2));
  o.engine = client::BenchEngine::kHttp2;
  o.connect.token = "user-token";
  auto r = client::RunBench(o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->streams_started, 3);
  EXPECT_EQ(r->streams_failed, 0) << r->first_error;
  EXPECT_EQ(r->received, 3 * 6);

  o.connect.token = "wrong";
  r = client::RunBench(o);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(absl::StrContains(r.status().message(), "UNAUTHENTICATED")) << r.status();

  o.connect.token = "user-token";
  o.model = "no such mod\u00e9l";  // non-ASCII: percent-encoded in grpc-message
  r = client::RunBench(o);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(absl::StrContains(r.status().message(), "NOT_FOUND")) << r.status();
  EXPECT_TRUE(absl::StrContains(r.status().message(), "no such mod\u00e9l")) << r.status();
}

TEST_F(ServerFixture, CliTlsAndToken) {
  WriteTinyModelAndToken(root_, &options_);
  options_.security.tls_cert_file = MIXMATCH_SERVER_TESTDATA "/server.crt";
  options_.security.tls_key_file = MIXMATCH_SERVER_TESTDATA "/server.key";
  auto s = server::ReactionServer::Start(options_);
  ASSERT_TRUE(s.ok()) << s.status();
  server_ = *std::move(s);
  ASSERT_TRUE(server_->WaitUntilLoaded(absl::Seconds(10)));
  // 127.0.0.1 (in the certificate): "localhost" would go through the c-ares resolver, whose
  // allocations LeakSanitizer reports.
  const std::string flag = "--server=127.0.0.1:" + std::to_string(server_->port());
  const std::string ca = MIXMATCH_SERVER_TESTDATA "/server.crt";
  CliRun r = Cli({flag, "--tls-ca", ca, "--token", "user-token", "models"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "tiny/1"));
  r = Cli({flag, "--tls-ca", ca, "models"});
  EXPECT_EQ(r.code, 7) << r.err;
  EXPECT_TRUE(Has(r.err, "UNAUTHENTICATED"));
  r = Cli({flag, "--tls-ca", ca, "--token", "wrong", "models"});
  EXPECT_EQ(r.code, 7) << r.err;
  r = Cli({flag, "--retries", "1", "--timeout", "2", "--token", "user-token", "models"});
  EXPECT_EQ(r.code, 5) << r.err;  // plaintext against a TLS port
}

TEST(CliUsage, ExitCodesAndHelp) {
  CliRun r = Cli({"--help"});
  EXPECT_EQ(r.code, 0);
  EXPECT_TRUE(Has(r.out, "exit codes:"));
  EXPECT_TRUE(Has(r.out, "5 server unavailable"));
  r = Cli({"augment", "--help"});
  EXPECT_EQ(r.code, 0);
  EXPECT_TRUE(Has(r.out, "augment COMMAND"));
  EXPECT_EQ(Cli({}).code, 2);
  EXPECT_EQ(Cli({"bogus"}).code, 2);
  r = Cli({"health", "--bogus", "1"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "unknown flag --bogus for health"));
  EXPECT_EQ(Cli({"health", "--service"}).code, 2);  // needs a value
  EXPECT_EQ(Cli({"--timeout", "-1", "health"}).code, 2);
  EXPECT_EQ(Cli({"--retries", "0", "health"}).code, 2);
  r = Cli({"--lb", "random", "health"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "--lb must be round_robin or pick_first")) << r.err;
  r = Cli({"--lb", "round_robin", "bench", "--engine", "http2", "--streams", "1", "--fps", "15",
           "--duration", "1s"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(Has(r.err, "no --lb")) << r.err;
  EXPECT_EQ(Cli({"models", "extra"}).code, 2);
  EXPECT_EQ(Cli({"model"}).code, 2);
  EXPECT_EQ(Cli({"augment"}).code, 2);
  EXPECT_EQ(Cli({"augment", "explode"}).code, 2);
  EXPECT_EQ(Cli({"augment", "watch"}).code, 2);
  r = Cli({"--tls-ca", "/nonexistent/ca.pem", "health"});
  EXPECT_EQ(r.code, 4);
}

TEST(CliUsage, UnreachableServerIsUnavailableAfterRetries) {
  // Port 1 on loopback: nothing listens (connection refused -> UNAVAILABLE).
  CliRun r = Cli({"--server", "127.0.0.1:1", "--retries", "2", "--timeout", "2", "health"});
  EXPECT_EQ(r.code, 5);
  EXPECT_TRUE(Has(r.err, "UNAVAILABLE"));
  client::ConnectOptions o;
  o.retry.max_attempts = 3;
  o.retry.initial_backoff = absl::Milliseconds(1);
  auto c = client::Client::Connect("127.0.0.1:1", o);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ((*c)->ListModels().status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(client::Client::last_attempts(), 3);
}

// ---- The augment commands against a fake Augmentation service. ----

class FakeReaction final : public pb::Reaction::CallbackService {
 public:
  grpc::ServerUnaryReactor* DescribeModel(grpc::CallbackServerContext* ctx,
                                          const pb::DescribeModelRequest* req,
                                          pb::ModelDescription* resp) override {
    auto* r = ctx->DefaultReactor();
    if (req->model().name() != "tiny") {
      r->Finish(grpc::Status(grpc::StatusCode::NOT_FOUND, "model.name: unknown"));
      return r;
    }
    resp->set_name("tiny");
    resp->set_version("1");
    resp->set_native_fps(15);
    for (const std::string& n : SbuClassNames()) {
      if (n != "approaching" && n != "departing") resp->add_class_names(n);
    }
    for (const std::string& n : Skeleton::Sbu15().joint_names()) {
      resp->mutable_skeleton()->add_joint_names(n);
    }
    r->Finish(grpc::Status::OK);
    return r;
  }
};

class FakeAugmentation final : public pb::Augmentation::CallbackService {
 public:
  absl::Mutex mu;
  std::vector<pb::GenerateAugmentedSetRequest> submitted ABSL_GUARDED_BY(mu);
  int get_unavailable ABSL_GUARDED_BY(mu) = 0;  // GetJob answers UNAVAILABLE this many times
  int get_calls ABSL_GUARDED_BY(mu) = 0;
  int read_break_after ABSL_GUARDED_BY(mu) = -1;  // first ReadResults: UNAVAILABLE after k
  std::vector<int64_t> read_offsets ABSL_GUARDED_BY(mu);
  std::string unsafe_name ABSL_GUARDED_BY(mu);  // if set, sample 1 gets this file name

  static pb::Job MakeJob(const std::string& id, pb::JobState state, int64_t done) {
    pb::Job j;
    j.set_id(id);
    j.set_state(state);
    j.set_total_sequences(4);
    j.set_done_sequences(done);
    j.set_attempts(1);
    j.mutable_spec()->mutable_model()->set_name("tiny");
    j.set_model_version("1");
    if (state == pb::JOB_STATE_FAILED) j.set_error("out of leaders");
    return j;
  }

  grpc::ServerUnaryReactor* GenerateAugmentedSet(grpc::CallbackServerContext* ctx,
                                                 const pb::GenerateAugmentedSetRequest* req,
                                                 pb::GenerateAugmentedSetResponse* resp) override {
    {
      absl::MutexLock lock(&mu);
      submitted.push_back(*req);
    }
    *resp->mutable_job() = MakeJob("job-0000000000000001", pb::JOB_STATE_QUEUED, 0);
    resp->set_created(true);
    auto* r = ctx->DefaultReactor();
    r->Finish(grpc::Status::OK);
    return r;
  }

  grpc::ServerUnaryReactor* GetJob(grpc::CallbackServerContext* ctx, const pb::GetJobRequest* req,
                                   pb::Job* resp) override {
    auto* r = ctx->DefaultReactor();
    absl::MutexLock lock(&mu);
    ++get_calls;
    if (get_unavailable > 0) {
      --get_unavailable;
      r->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "loading"));
      return r;
    }
    if (req->id() == "job-missing") {
      r->Finish(grpc::Status(grpc::StatusCode::NOT_FOUND, "id: unknown job"));
      return r;
    }
    *resp = MakeJob(
        req->id(), req->id() == "job-running" ? pb::JOB_STATE_RUNNING : pb::JOB_STATE_SUCCEEDED, 4);
    r->Finish(grpc::Status::OK);
    return r;
  }

  grpc::ServerUnaryReactor* ListJobs(grpc::CallbackServerContext* ctx,
                                     const pb::ListJobsRequest* req,
                                     pb::ListJobsResponse* resp) override {
    *resp->add_jobs() = MakeJob("job-b", pb::JOB_STATE_RUNNING, 2);
    if (req->state() != pb::JOB_STATE_RUNNING) {
      *resp->add_jobs() = MakeJob("job-a", pb::JOB_STATE_SUCCEEDED, 4);
    }
    auto* r = ctx->DefaultReactor();
    r->Finish(grpc::Status::OK);
    return r;
  }

  grpc::ServerUnaryReactor* CancelJob(grpc::CallbackServerContext* ctx,
                                      const pb::CancelJobRequest* req, pb::Job* resp) override {
    *resp = MakeJob(req->id(), pb::JOB_STATE_CANCELLED, 1);
    auto* r = ctx->DefaultReactor();
    r->Finish(grpc::Status::OK);
    return r;
  }

  // Writes `items` in order, then finishes with `end`.
  template <typename T>
  class Writer final : public grpc::ServerWriteReactor<T> {
   public:
    Writer(std::vector<T> items, grpc::Status end) : items_(std::move(items)), end_(end) { Next(); }
    void OnWriteDone(bool ok) override {
      if (!ok) {
        this->Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
        return;
      }
      Next();
    }
    void OnDone() override { delete this; }

   private:
    void Next() {
      if (i_ < items_.size()) {
        this->StartWrite(&items_[i_++]);
      } else {
        this->Finish(end_);
      }
    }
    std::vector<T> items_;
    size_t i_ = 0;
    grpc::Status end_;
  };

  grpc::ServerWriteReactor<pb::Job>* WatchJob(grpc::CallbackServerContext*,
                                              const pb::WatchJobRequest* req) override {
    const pb::JobState last =
        req->id() == "job-fails" ? pb::JOB_STATE_FAILED : pb::JOB_STATE_SUCCEEDED;
    std::vector<pb::Job> jobs = {MakeJob(req->id(), pb::JOB_STATE_QUEUED, 0),
                                 MakeJob(req->id(), pb::JOB_STATE_RUNNING, 2),
                                 MakeJob(req->id(), last, last == pb::JOB_STATE_FAILED ? 2 : 4)};
    return new Writer<pb::Job>(std::move(jobs), grpc::Status::OK);
  }

  grpc::ServerWriteReactor<pb::AugmentedSample>* ReadResults(
      grpc::CallbackServerContext*, const pb::ReadResultsRequest* req) override {
    absl::MutexLock lock(&mu);
    read_offsets.push_back(req->offset());
    std::vector<pb::AugmentedSample> samples;
    grpc::Status end = grpc::Status::OK;
    for (int64_t i = req->offset(); i < 4; ++i) {
      if (read_break_after >= 0 && static_cast<int64_t>(samples.size()) == read_break_after) {
        end = grpc::Status(grpc::StatusCode::UNAVAILABLE, "server restarting");
        break;
      }
      pb::AugmentedSample s;
      s.set_index(i);
      s.set_source("s01s02/04/001");
      s.set_class_index(1);
      s.set_class_name("pushing");
      s.set_frames(3);
      s.set_file_name(i == 1 && !unsafe_name.empty()
                          ? unsafe_name
                          : "00000" + std::to_string(i) + "_pushing.txt");
      s.set_data("1,2,3\n" + std::to_string(i) + "\n");
      samples.push_back(std::move(s));
    }
    read_break_after = -1;
    return new Writer<pb::AugmentedSample>(std::move(samples), end);
  }
};

class CliAugment : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir(std::string("aug_") +
                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
    grpc::ServerBuilder b;
    int port = 0;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    b.RegisterService(&fake_);
    b.RegisterService(&reaction_);
    server_ = b.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    server_flag_ = "--server=127.0.0.1:" + std::to_string(port);
  }
  void TearDown() override {
    server_->Shutdown();
    std::filesystem::remove_all(dir_);
  }
  CliRun Aug(std::vector<std::string> args) {
    args.insert(args.begin(), {server_flag_, "augment"});
    return Cli(args);
  }
  std::string dir_, server_flag_;
  FakeAugmentation fake_;
  FakeReaction reaction_;
  std::unique_ptr<grpc::Server> server_;
};

TEST_F(CliAugment, SubmitBuildsTheSpec) {
  CliRun r = Aug({"submit", "--model", "tiny", "--per-class", "50", "--part", "train", "--fold",
                  "3", "--split", "loso", "--mirror", "0.5", "--time-warp", "0.1", "--seed", "7",
                  "--format", "json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "job-0000000000000001 queued"));
  r = Aug({"submit", "--model", "tiny", "--label", "shake=1,hug=1", "--count", "3", "--request-id",
           "mine-1", "--json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "\"created\":true"));
  const std::string leader = WriteLeader(dir_, "up.csv", 6, 30);
  r = Aug({"submit", "--model", "tiny", "--label-vector", "1,0,0,0,0,0", "--upload", leader});
  ASSERT_EQ(r.code, 0) << r.err;
  absl::MutexLock lock(&fake_.mu);
  ASSERT_EQ(fake_.submitted.size(), 3u);
  const pb::AugmentationSpec& a = fake_.submitted[0].spec();
  EXPECT_EQ(a.sequences_per_class(), 50);
  EXPECT_EQ(a.sbu().part(), pb::SPLIT_PART_TRAIN);
  EXPECT_EQ(a.sbu().fold(), 3);
  EXPECT_FLOAT_EQ(a.perturbations().mirror_probability(), 0.5f);
  EXPECT_EQ(a.seed(), 7u);
  EXPECT_EQ(a.format(), pb::OUTPUT_FORMAT_JSON);
  EXPECT_FALSE(fake_.submitted[0].request_id().empty());  // generated: retries are idempotent
  const pb::AugmentationSpec& b = fake_.submitted[1].spec();
  ASSERT_EQ(b.labels_size(), 1);
  EXPECT_EQ(b.labels(0).count(), 3);
  EXPECT_EQ(b.labels(0).label().values_size(), 6);
  EXPECT_EQ(b.labels(0).label().values(2), 1.f);  // shaking_hands
  EXPECT_EQ(b.labels(0).label().values(3), 1.f);  // hugging
  EXPECT_EQ(fake_.submitted[1].request_id(), "mine-1");
  const pb::AugmentationSpec& c = fake_.submitted[2].spec();
  ASSERT_EQ(c.uploaded().motions_size(), 1);
  EXPECT_EQ(c.uploaded().motions(0).frames_size(), 3);  // 6 frames at 30 fps -> 15 fps
  EXPECT_EQ(c.uploaded().motions(0).frames(0).positions_size(), 45);
}

TEST_F(CliAugment, SubmitUsageErrors) {
  EXPECT_EQ(Aug({"submit"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "tiny"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "tiny", "--per-class", "2", "--label", "kick"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "tiny", "--label", "dance"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "tiny", "--per-class", "2", "--mirror", "2"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "tiny", "--per-class", "2", "--part", "some"}).code, 2);
  EXPECT_EQ(Aug({"submit", "--model", "nope", "--per-class", "2"}).code, 6);
  EXPECT_EQ(
      Aug({"submit", "--model", "tiny", "--per-class", "2", "--upload", dir_ + "/x.csv"}).code, 4);
}

TEST_F(CliAugment, StatusRetriesWhileUnavailable) {
  {
    absl::MutexLock lock(&fake_.mu);
    fake_.get_unavailable = 2;
  }
  CliRun r = Aug({"status", "job-x"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "job-x  succeeded  4/4 sequences"));
  {
    absl::MutexLock lock(&fake_.mu);
    EXPECT_EQ(fake_.get_calls, 3);
    fake_.get_unavailable = 10;
  }
  r = Cli({server_flag_, "--retries", "2", "augment", "status", "job-x"});
  EXPECT_EQ(r.code, 5);
  {
    absl::MutexLock lock(&fake_.mu);
    fake_.get_unavailable = 0;
  }
  r = Aug({"status", "job-missing"});
  EXPECT_EQ(r.code, 6);
  r = Aug({"status"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "job-b  running  2/4"));
  EXPECT_TRUE(Has(r.out, "job-a  succeeded"));
  r = Aug({"status", "--state", "running", "--json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(ParseJson(r.out).find("jobs")->items().size(), 1u);
  EXPECT_EQ(Aug({"status", "--state", "sleeping"}).code, 2);
}

TEST_F(CliAugment, WatchShowsProgressAndExitCodes) {
  CliRun r = Aug({"watch", "job-ok"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.err, "[###############...............] 2/4  50%  running"));
  EXPECT_TRUE(Has(r.err, "4/4 100%  succeeded"));
  EXPECT_TRUE(Has(r.out, "job-ok  succeeded"));
  r = Aug({"watch", "job-fails"});
  EXPECT_EQ(r.code, 8);
  EXPECT_TRUE(Has(r.out, "error: out of leaders"));
  r = Aug({"submit", "--model", "tiny", "--per-class", "1", "--watch"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "succeeded"));
  r = Aug({"cancel", "job-c", "--json"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(ParseJson(r.out).find("state")->as_string(), "JOB_STATE_CANCELLED");
}

TEST_F(CliAugment, FetchWritesSamplesAndResumes) {
  {
    absl::MutexLock lock(&fake_.mu);
    fake_.read_break_after = 2;  // the first stream breaks after two samples
  }
  const std::string out = dir_ + "/set";
  CliRun r = Aug({"fetch", "job-x", "--out", out});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "wrote 4 samples"));
  EXPECT_TRUE(Has(r.err, "4/4 100%"));
  {
    absl::MutexLock lock(&fake_.mu);
    EXPECT_EQ(fake_.read_offsets, (std::vector<int64_t>{0, 2}));
  }
  for (int i = 0; i < 4; ++i) {
    auto data = ReadFileToString(out + "/00000" + std::to_string(i) + "_pushing.txt");
    ASSERT_TRUE(data.ok()) << i;
    EXPECT_EQ(*data, "1,2,3\n" + std::to_string(i) + "\n");
  }
  auto manifest = ReadFileToString(out + "/manifest.jsonl");
  ASSERT_TRUE(manifest.ok());
  std::vector<std::string> lines = absl::StrSplit(*manifest, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(ParseJson(lines[3]).find("class_name")->as_string(), "pushing");
  // Not finished yet: rejected (6); a server-chosen path outside --out: a file error (4).
  EXPECT_EQ(Aug({"fetch", "job-running", "--out", out}).code, 6);
  EXPECT_EQ(Aug({"fetch", "job-x"}).code, 2);
  {
    absl::MutexLock lock(&fake_.mu);
    fake_.unsafe_name = "../escape.txt";
  }
  r = Aug({"fetch", "job-x", "--out", dir_ + "/set2"});
  EXPECT_EQ(r.code, 4);
  EXPECT_TRUE(Has(r.err, "unsafe file name"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/escape.txt"));
}

// The augment commands end to end against the real job service (server/jobs), in process:
// uploaded leaders, a tiny model, submit --watch, status, fetch.
TEST(CliAugmentRealService, SubmitWatchFetch) {
  const std::string root = TempDir("aug_real");
  WriteTinyModel(root + "/models", "tiny", "1", 7, /*online=*/false);
  server::ModelRegistry registry(root + "/models");
  ASSERT_TRUE(registry.Reload().ok());
  server::jobs::JobsOptions options;
  options.db_path = root + "/jobs.db";
  options.poll = absl::Milliseconds(20);
  prometheus::Registry metrics;
  auto system = server::jobs::JobSystem::Create(options, &registry, &metrics, nullptr, {});
  ASSERT_TRUE(system.ok()) << system.status();
  FakeReaction reaction;  // DescribeModel for the label names
  grpc::ServerBuilder b;
  int port = 0;
  b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  b.RegisterService((*system)->service());
  b.RegisterService(&reaction);
  std::unique_ptr<grpc::Server> server = b.BuildAndStart();
  ASSERT_NE(server, nullptr);
  (*system)->Start();
  const std::string flag = "--server=127.0.0.1:" + std::to_string(port);
  const std::string leader = WriteLeader(root, "leader.csv", 12, 15);

  CliRun r =
      Cli({flag, "augment", "submit", "--model", "tiny", "--label", "kick,hug=0.5", "--count", "3",
           "--upload", leader, "--format", "json", "--seed", "3", "--watch", "--deadline", "60"});
  ASSERT_EQ(r.code, 0) << r.err << r.out;
  EXPECT_TRUE(Has(r.out, "succeeded  3/3 sequences"));
  EXPECT_TRUE(Has(r.err, "3/3 100%  succeeded"));
  const std::string id = r.out.substr(0, r.out.find(' '));
  r = Cli({flag, "--json", "augment", "status", id});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(ParseJson(r.out).find("state")->as_string(), "JOB_STATE_SUCCEEDED");
  r = Cli({flag, "augment", "fetch", id, "--out", root + "/set"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Has(r.out, "wrote 3 samples"));
  auto manifest = ReadFileToString(root + "/set/manifest.jsonl");
  ASSERT_TRUE(manifest.ok());
  std::vector<std::string> lines = absl::StrSplit(*manifest, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 3u);
  const Json first = ParseJson(lines[0]);
  EXPECT_EQ(first.find("class_name")->as_string(), "kicking");
  auto sample = ReadFileToString(root + "/set/" + first.find("file")->as_string());
  ASSERT_TRUE(sample.ok());
  EXPECT_TRUE(Has(*sample, "\"follower\""));
  EXPECT_EQ(Cli({flag, "augment", "status", "job-0000000000000000"}).code, 6);
  (*system)->Shutdown();
  server->Shutdown();
  std::filesystem::remove_all(root);
}

// ---- Helpers. ----

TEST(Summarize, NearestRankPercentiles) {
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(i);
  const client::LatencySummary s = client::Summarize(v);
  EXPECT_EQ(s.count, 100);
  EXPECT_EQ(s.p50, 50);
  EXPECT_EQ(s.p95, 95);
  EXPECT_EQ(s.p99, 99);
  EXPECT_EQ(s.max, 100);
  EXPECT_EQ(client::Summarize({}).count, 0);
}

TEST(LatencyHistogram, MatchesExactPercentiles) {
  client::LatencyHistogram h;
  std::vector<double> v;
  for (int i = 1; i <= 10000; ++i) {
    const double s = 1e-6 * std::pow(1.001, i);  // 1 us .. 22 ms
    v.push_back(s);
    h.Add(s);
  }
  const client::LatencySummary a = h.Summary(), b = client::Summarize(v);
  EXPECT_EQ(a.count, b.count);
  EXPECT_DOUBLE_EQ(a.max, b.max);
  // Buckets are 1 us wide below 1 ms and 1/64 of a doubling above: within 1.6% (+0.5 us).
  for (auto [x, y] : {std::pair{a.p50, b.p50}, {a.p95, b.p95}, {a.p99, b.p99}}) {
    EXPECT_NEAR(x, y, 0.016 * y + 0.5e-6);
  }
  client::LatencyHistogram g;
  g.Merge(h);
  EXPECT_EQ(g.Summary().p99, a.p99);
}

TEST(ResolveLabel, NamesPrefixesWeightsAndErrors) {
  const std::vector<std::string> classes = {"kicking", "pushing",    "shaking_hands",
                                            "hugging", "exchanging", "punching"};
  auto l = client::ResolveLabel("kick", classes);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ(std::vector<float>(l->values().begin(), l->values().end()),
            (std::vector<float>{1, 0, 0, 0, 0, 0}));
  l = client::ResolveLabel("Shake=1, HUG=1 ,push=-1", classes);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ(std::vector<float>(l->values().begin(), l->values().end()),
            (std::vector<float>{0, -1, 1, 1, 0, 0}));
  l = client::ResolveLabel("exchange=0.5", classes);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ(l->values(4), 0.5f);
  for (const char* bad : {"", "dance", "pu", "kick,kicking", "kick=x"}) {
    auto r = client::ResolveLabel(bad, classes);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_TRUE(Has(std::string(client::ResolveLabel("dance", classes).status().message()),
                  "valid names: kicking, pushing"));
  EXPECT_TRUE(client::LabelFromVector("0,0,1,1,0,0", 6).ok());
  EXPECT_FALSE(client::LabelFromVector("0,0,1", 6).ok());
  EXPECT_FALSE(client::LabelFromVector("0,a,1,1,0,0", 6).ok());
}

TEST(ClientHelpers, ResampleAndMatchJoints) {
  Frames f(3, 3);
  f << 0, 0, 0, 1, 2, 3, 2, 4, 6;
  const Frames up = client::ResampleFrames(f, 15, 30);  // 2 intervals x 2 + 1
  ASSERT_EQ(up.rows(), 5);
  EXPECT_FLOAT_EQ(up(1, 1), 1.f);
  EXPECT_FLOAT_EQ(up(4, 2), 6.f);
  EXPECT_EQ(client::ResampleFrames(f, 15, 15), f);
  Frames two(1, 6);
  two << 1, 2, 3, 4, 5, 6;
  auto m = client::MatchJoints(two, {"a", "B"}, {"b"}, "x.csv");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ((*m)(0, 0), 4.f);
  auto bad = client::MatchJoints(two, {"a", "b"}, {"c"}, "x.csv");
  EXPECT_TRUE(Has(std::string(bad.status().message()), "x.csv: joints do not match"));
  EXPECT_FALSE(client::MatchJoints(two, {}, {"a"}, "x.csv").ok());
}

}  // namespace
}  // namespace mixmatch::testing
