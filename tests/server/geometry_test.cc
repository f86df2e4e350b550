// The client's world does not matter: a rigid motion of the leader (any yaw about the up axis,
// any translation, in either up-axis convention) moves the follower by exactly that motion,
// through Generate and StreamReaction; and the follower's bones are exact.
#include <algorithm>
#include <cmath>
#include <string>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A rigid motion of the Y-up world: yaw `deg` about the vertical axis, then a translation.
struct Rigid {
  double deg = 0;
  double dx = 0, dy = 0, dz = 0;
};

void ApplyRigid(const Rigid& m, bool inverse, Frames* f) {
  const double a = (inverse ? -1 : 1) * m.deg * kPi / 180, c = std::cos(a), s = std::sin(a);
  for (Eigen::Index t = 0; t < f->rows(); ++t) {
    for (Eigen::Index j = 0; j < f->cols() / 3; ++j) {
      double x = (*f)(t, 3 * j), y = (*f)(t, 3 * j + 1), z = (*f)(t, 3 * j + 2);
      if (inverse) {
        x -= m.dx;
        y -= m.dy;
        z -= m.dz;
      }
      double xr = c * x + s * z, zr = -s * x + c * z;
      if (!inverse) {
        xr += m.dx;
        y += m.dy;
        zr += m.dz;
      }
      (*f)(t, 3 * j) = static_cast<float>(xr);
      (*f)(t, 3 * j + 1) = static_cast<float>(y);
      (*f)(t, 3 * j + 2) = static_cast<float>(zr);
    }
  }
}

// Y up <-> Z up (right-handed both): (x, y, z)_Y = (x, -z, y)_Z... as proto UpAxis says.
Frames YupToZup(const Frames& f) {
  Frames o = f;
  for (Eigen::Index j = 0; j < f.cols() / 3; ++j) {
    o.col(3 * j + 1) = -f.col(3 * j + 2);
    o.col(3 * j + 2) = f.col(3 * j + 1);
  }
  return o;
}
Frames ZupToYup(const Frames& f) {
  Frames o = f;
  for (Eigen::Index j = 0; j < f.cols() / 3; ++j) {
    o.col(3 * j + 1) = f.col(3 * j + 2);
    o.col(3 * j + 2) = -f.col(3 * j + 1);
  }
  return o;
}

pb::Convention Conv(bool z_up, pb::LengthUnit unit = pb::LENGTH_UNIT_METRES) {
  pb::Convention c;
  c.set_up(z_up ? pb::UP_AXIS_Z : pb::UP_AXIS_Y);
  c.set_units(unit);
  return c;
}

Frames FromPoses(const google::protobuf::RepeatedPtrField<pb::Pose>& poses, int cols) {
  Frames f(poses.size(), cols);
  for (int t = 0; t < poses.size(); ++t) {
    for (int i = 0; i < cols; ++i) f(t, i) = poses[t].positions(i);
  }
  return f;
}

// Linear resampling from one rate to another (the first and last frames kept).
Frames ResampleForTest(const Frames& f, double from_fps, double to_fps) {
  const int T = static_cast<int>(f.rows());
  const int n = static_cast<int>(std::floor((T - 1) * to_fps / from_fps)) + 1;
  Frames o(n, f.cols());
  for (int i = 0; i < n; ++i) {
    const double x = i * from_fps / to_fps;
    const int a = std::min(T - 1, static_cast<int>(x));
    const int b = std::min(T - 1, a + 1);
    const float w = static_cast<float>(x - a);
    o.row(i) = f.row(a) * (1 - w) + f.row(b) * w;
  }
  return o;
}

Frames Leader() { return HaveSbu() ? SbuLeader() : SyntheticLeader(24); }

class GeometryTest : public ServerFixture {
 protected:
  void SetUp() override {
    ServerFixture::SetUp();
    // StreamAll writes every frame before it reads: room for all answers, so none is dropped.
    options_.streams.stream_queue = 4096;
  }
  // The follower's start (1 x 3, in the request's convention), sent when not empty.
  static void SetStart(const Frames& start, pb::Point* p) {
    p->set_x(start(0, 0));
    p->set_y(start(0, 1));
    p->set_z(start(0, 2));
  }
  grpc::Status TryGenerate(const std::string& model, const Frames& leader,
                           const pb::Convention& conv, const pb::Rig& rig, const Frames& start,
                           Frames* out) {
    pb::GenerateRequest req;
    req.mutable_model()->set_name(model);
    req.mutable_label()->add_class_names("hugging");
    *req.mutable_convention() = conv;
    *req.mutable_rig() = rig;
    if (start.size() > 0) SetStart(start, req.mutable_follower_start());
    for (int t = 0; t < leader.rows(); ++t) *req.add_leader() = ToPose(leader, t);
    grpc::ClientContext ctx;
    pb::GenerateResponse resp;
    const grpc::Status s = stub_->Generate(&ctx, req, &resp);
    *out = FromPoses(resp.follower(), static_cast<int>(leader.cols()));
    return s;
  }
  Frames Generate(const std::string& model, const Frames& leader, const pb::Convention& conv,
                  const pb::Rig& rig = pb::Rig(), const Frames& start = Frames()) {
    Frames out;
    const grpc::Status s = TryGenerate(model, leader, conv, rig, start, &out);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return out;
  }
  grpc::Status TryStream(const std::string& model, const Frames& leader, const pb::Convention& conv,
                         double fps, const pb::Rig& rig, const Frames& start, Frames* out) {
    pb::SessionConfig c = Config(model, OneHot(6, 3), fps);
    *c.mutable_convention() = conv;
    *c.mutable_rig() = rig;
    if (start.size() > 0) SetStart(start, c.mutable_follower_start());
    StreamResult r = StreamAll(stub_.get(), c, leader);
    out->resize(static_cast<Eigen::Index>(r.frames.size()), leader.cols());
    for (size_t t = 0; t < r.frames.size(); ++t) {
      for (int i = 0; i < leader.cols(); ++i) (*out)(t, i) = r.frames[t].pose().positions(i);
    }
    return r.status;
  }
  Frames Stream(const std::string& model, const Frames& leader, const pb::Convention& conv,
                double fps, const pb::Rig& rig = pb::Rig(), const Frames& start = Frames()) {
    Frames out;
    const grpc::Status s = TryStream(model, leader, conv, fps, rig, start, &out);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return out;
  }
  // The follower of `leader` moved by `m` (in Y up or Z up coordinates), moved back. `start`:
  // the follower's start position (1 x 3, Y up), moved with the leader; empty: none sent.
  Frames Moved(const std::string& model, const Frames& leader, const Rigid& m, bool z_up,
               bool stream, double fps, const Frames& start = Frames()) {
    Frames in = leader, st = start;
    ApplyRigid(m, false, &in);
    if (st.size() > 0) ApplyRigid(m, false, &st);
    if (z_up) {
      in = YupToZup(in);
      if (st.size() > 0) st = YupToZup(st);
    }
    Frames out = stream ? Stream(model, in, Conv(z_up), fps, pb::Rig(), st)
                        : Generate(model, in, Conv(z_up), pb::Rig(), st);
    if (z_up) out = ZupToYup(out);
    ApplyRigid(m, true, &out);
    return out;
  }
  // Below, beside the tests of the heading axis.
  Frames ExpectFollowsTheWorld(const std::string& name, const Frames& leader, const Frames& start);
};

double MaxDiff(const Frames& a, const Frames& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols() || a.rows() == 0) return 1e9;
  return (a - b).cwiseAbs().maxCoeff();
}

const Rigid kMotions[] = {
    {15, 0, 0, 0}, {45, 0.7, 0, -1.3}, {90, -2, 0.1, 3}, {137, 1, 0, 1}, {250, -0.4, -0.2, 5}};

// Float rounding: coordinates of a few metres through the client map, the normalisation, the
// model and back in float32 lose ~1e-6 relative per step; 2e-4 m (0.2 mm) is far below any
// geometric effect (a 1 degree error moves a joint 1 m away by 17 mm).
constexpr double kRigidTol = 2e-4;

TEST_F(GeometryTest, MetricModelFollowsARigidMotionOfTheWorldExactly) {
  WriteTinyMetricModel(root_, "metric", "1", 5);
  StartServer();
  const Frames leader = Leader();
  const Frames base_gen = Generate("metric", leader, Conv(false));
  const Frames base_15 = Stream("metric", leader, Conv(false), 15);
  const Frames base_90_in = ResampleForTest(leader, 15, 90);
  const Frames base_90 = Stream("metric", base_90_in, Conv(false), 90);
  ASSERT_EQ(base_gen.rows(), leader.rows());
  for (const Rigid& m : kMotions) {
    for (bool z_up : {false, true}) {
      const std::string what = absl::StrCat(m.deg, " deg, ", z_up ? "Z" : "Y", " up");
      EXPECT_LT(MaxDiff(Moved("metric", leader, m, z_up, false, 15), base_gen), kRigidTol)
          << "Generate " << what;
      EXPECT_LT(MaxDiff(Moved("metric", leader, m, z_up, true, 15), base_15), kRigidTol)
          << "stream 15 fps " << what;
      EXPECT_LT(MaxDiff(Moved("metric", base_90_in, m, z_up, true, 90), base_90), kRigidTol)
          << "stream 90 fps " << what;
    }
  }
}

TEST_F(GeometryTest, RawUnitModelDependsOnTheHeadingAsTheIssueFound) {
  // Model version 1's geometry: the same check fails by far more than the tolerance, so the
  // test above can tell the two geometries apart.
  WriteTinyModel(root_, "raw", "1", 5);
  StartServer();
  const Frames leader = Leader();
  const Frames base = Generate("raw", leader, Conv(false));
  EXPECT_GT(MaxDiff(Moved("raw", leader, {45, 0, 0, 0}, false, false, 15), base), 100 * kRigidTol);
}

std::vector<double> BoneLengths(const Frames& f, int t) {
  const auto& parents = Skeleton::Sbu15().parents();
  std::vector<double> out(parents.size(), 0.0);
  for (size_t j = 0; j < parents.size(); ++j) {
    if (parents[j] < 0) continue;
    out[j] = (f.block(t, 3 * j, 1, 3) - f.block(t, 3 * parents[j], 1, 3)).cast<double>().norm();
  }
  return out;
}

TEST_F(GeometryTest, BonesAreExactWithTheModelsOrTheClientsRig) {
  WriteTinyMetricModel(root_, "metric", "1", 6);
  WriteTinyModel(root_, "raw", "1", 6);
  StartServer();
  {
    grpc::ClientContext ctx;
    pb::DescribeModelRequest req;
    req.mutable_model()->set_name("metric");
    pb::ModelDescription d;
    ASSERT_TRUE(stub_->DescribeModel(&ctx, req, &d).ok());
    ASSERT_EQ(d.rest_bone_lengths_size(), 15);
    EXPECT_FLOAT_EQ(d.rest_bone_lengths(10), 0.43f);
  }
  const Frames leader = Leader();
  const Frames leader_90 = ResampleForTest(leader, 15, 90);
  const std::vector<float> rest = {0.21f, 0.22f, 0.0f,  0.15f, 0.29f, 0.28f, 0.15f, 0.30f,
                                   0.28f, 0.24f, 0.43f, 0.41f, 0.24f, 0.43f, 0.41f};
  // A child-sized rig, sent in centimetres.
  pb::Rig rig_cm;
  std::vector<float> rig_m(15);
  for (int j = 0; j < 15; ++j) {
    rig_m[j] = 0.7f * rest[j];
    rig_cm.add_bone_lengths(100 * rig_m[j]);
  }
  // 1 mm: the issue's bound; float rounding is ~1e-6 m here.
  auto check = [&](const Frames& f, const std::vector<float>& want, double scale,
                   const std::string& what) {
    ASSERT_GT(f.rows(), 0) << what;
    for (int t = 0; t < f.rows(); ++t) {
      const std::vector<double> got = BoneLengths(f, t);
      for (int j = 0; j < 15; ++j) {
        if (want[j] == 0) continue;
        // Tolerance: bone lengths of float32 poses in metres (or cm, scaled): 1 mm, far below the
        // 1-10 cm a wrong rig shows
        ASSERT_NEAR(got[j] * scale, want[j], 1e-3) << what << " frame " << t << " joint " << j;
      }
    }
  };
  check(Generate("metric", leader, Conv(false)), rest, 1, "Generate, rest bones");
  check(Stream("metric", leader_90, Conv(true), 90), rest, 1, "stream 90 fps, rest bones");
  const pb::Convention cm = Conv(false, pb::LENGTH_UNIT_CENTIMETRES);
  Frames leader_cm = leader * 100, leader_90_cm = leader_90 * 100;
  check(Generate("metric", leader_cm, cm, rig_cm), rig_m, 0.01, "Generate, rig");
  check(Stream("metric", leader_90_cm, cm, 90, rig_cm), rig_m, 0.01, "stream 90 fps, rig");
  // A model that outputs positions takes a rig too.
  check(Generate("raw", leader_cm, cm, rig_cm), rig_m, 0.01, "raw model, rig");
  // A bad rig names the entry.
  pb::Rig bad = rig_cm;
  bad.set_bone_lengths(4, -1);
  pb::GenerateRequest req;
  req.mutable_model()->set_name("metric");
  req.mutable_label()->add_class_names("hugging");
  *req.mutable_rig() = bad;
  *req.mutable_convention() = cm;
  *req.add_leader() = ToPose(leader_cm, 0);
  grpc::ClientContext ctx;
  pb::GenerateResponse resp;
  const grpc::Status s = stub_->Generate(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("rig.bone_lengths[4]"), std::string::npos) << s.error_message();
  pb::Rig short_rig;
  short_rig.add_bone_lengths(1);
  pb::SessionConfig c = Config("metric", OneHot(6, 0), 90);
  *c.mutable_rig() = short_rig;
  StreamResult r = StreamAll(stub_.get(), c, leader_90);
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(r.status.error_message().find("config.rig.bone_lengths"), std::string::npos)
      << r.status.error_message();
}

// The leader's root at frame 0 plus (dx, 0, dz): a follower start position (1 x 3, Y up).
Frames StartBeside(const Frames& leader, float dx, float dz) {
  Frames s(1, 3);
  const int root = 2;  // SBU TORSO
  s << leader(0, 3 * root) + dx, leader(0, 3 * root + 1), leader(0, 3 * root + 2) + dz;
  return s;
}

// Model `name` (heading axis) with the follower's start `start`: a rigid motion of the world
// that moves the leader and that position moves the follower by exactly that motion, through
// Generate and streams at 15 and 90 fps, Y up and Z up, and Generate and the 15 fps stream
// agree. Returns what Generate answers in the unmoved world.
Frames GeometryTest::ExpectFollowsTheWorld(const std::string& name, const Frames& leader,
                                           const Frames& start) {
  const Frames leader_90 = ResampleForTest(leader, 15, 90);
  const Frames base_gen = Generate(name, leader, Conv(false), pb::Rig(), start);
  const Frames base_15 = Stream(name, leader, Conv(false), 15, pb::Rig(), start);
  const Frames base_90 = Stream(name, leader_90, Conv(false), 90, pb::Rig(), start);
  EXPECT_EQ(base_gen.rows(), leader.rows());
  EXPECT_LT(MaxDiff(base_gen, base_15), kRigidTol);
  for (const Rigid& m : kMotions) {
    for (bool z_up : {false, true}) {
      const std::string what = absl::StrCat(name, ", ", m.deg, " deg, ", z_up ? "Z" : "Y", " up");
      EXPECT_LT(MaxDiff(Moved(name, leader, m, z_up, false, 15, start), base_gen), kRigidTol)
          << "Generate " << what;
      EXPECT_LT(MaxDiff(Moved(name, leader, m, z_up, true, 15, start), base_15), kRigidTol)
          << "stream 15 fps " << what;
      EXPECT_LT(MaxDiff(Moved(name, leader_90, m, z_up, true, 90, start), base_90), kRigidTol)
          << "stream 90 fps " << what;
    }
  }
  return base_gen;
}

// Heading axis: the model faces the follower's start position. A rigid motion of the world
// that moves the leader and that position moves the follower by exactly that motion, through
// Generate and streams at 15 and 90 fps, Y up and Z up; the position is used (turning it alone
// about the leader turns the answer); Generate and the 15 fps stream agree.
TEST_F(GeometryTest, AxisModelFollowsTheWorldWithTheFollowersStart) {
  WriteTinyMetricModel(root_, "axis", "1", 7, "axis");
  StartServer();
  const Frames leader = Leader();
  const Frames base_gen = ExpectFollowsTheWorld("axis", leader, StartBeside(leader, 0.4f, -0.9f));
  // The same direction farther away: the same answer (only the direction is used).
  EXPECT_LT(
      MaxDiff(Generate("axis", leader, Conv(false), pb::Rig(), StartBeside(leader, 0.8f, -1.8f)),
              base_gen),
      kRigidTol);
  // The follower on the leader's other side: another answer.
  EXPECT_GT(
      MaxDiff(Generate("axis", leader, Conv(false), pb::Rig(), StartBeside(leader, -0.9f, -0.4f)),
              base_gen),
      100 * kRigidTol);
}

// Origin at the follower's start (TrainConfig::origin): still exact under a rigid motion of the
// world with that position, and now the distance is used too (the same direction farther away
// gives another answer).
TEST_F(GeometryTest, StartOriginModelFollowsTheWorldAndUsesTheDistance) {
  WriteTinyMetricModel(root_, "start", "1", 7, "axis", "follower_start");
  StartServer();
  const Frames leader = Leader();
  const Frames base_gen = ExpectFollowsTheWorld("start", leader, StartBeside(leader, 0.4f, -0.9f));
  EXPECT_GT(
      MaxDiff(Generate("start", leader, Conv(false), pb::Rig(), StartBeside(leader, 0.8f, -1.8f)),
              base_gen),
      100 * kRigidTol);
}

// The origin lagging behind the leader (TrainConfig::origin_lag_frames): a rigid motion of the
// world still moves the follower by exactly that motion, and the lag changes the answer (the
// same weights with the origin at each frame's leader give another follower).
TEST_F(GeometryTest, LaggedOriginModelFollowsTheWorld) {
  WriteTinyMetricModel(root_, "lagged", "1", 7, "axis", "follower_start", 10);
  WriteTinyMetricModel(root_, "start", "1", 7, "axis", "follower_start");
  StartServer();
  const Frames leader = Leader();
  const Frames start = StartBeside(leader, 0.4f, -0.9f);
  const Frames lagged = ExpectFollowsTheWorld("lagged", leader, start);
  EXPECT_GT(MaxDiff(Generate("start", leader, Conv(false), pb::Rig(), start), lagged),
            100 * kRigidTol);
}

TEST_F(GeometryTest, TheFollowersStartIsRequiredCheckedOrIgnored) {
  WriteTinyMetricModel(root_, "axis", "1", 7, "axis");
  WriteTinyMetricModel(root_, "start", "1", 7, "axis", "follower_start");
  WriteTinyMetricModel(root_, "metric", "1", 7);
  StartServer();
  for (const auto& [name, heading, needs, starts] :
       {std::tuple<std::string, std::string, bool, bool>{"axis", "axis", true, false},
        {"start", "axis", true, true},
        {"metric", "robust", false, false}}) {
    grpc::ClientContext ctx;
    pb::DescribeModelRequest req;
    req.mutable_model()->set_name(name);
    pb::ModelDescription d;
    ASSERT_TRUE(stub_->DescribeModel(&ctx, req, &d).ok());
    EXPECT_EQ(d.heading(), heading);
    EXPECT_EQ(d.needs_follower_start(), needs) << name;
    EXPECT_EQ(d.starts_at_follower_start(), starts) << name;
  }
  const Frames leader = Leader();
  const Frames near = StartBeside(leader, 0.05f, 0.05f);  // 7 cm: under the 10 cm minimum
  Frames nan = StartBeside(leader, 0.4f, -0.9f);
  nan(0, 2) = std::nanf("");
  struct Case {
    const char* what;
    Frames start;
    const char* generate_says;
    const char* stream_says;
  };
  for (const Case& k :
       {Case{"unset", Frames(), "follower_start: required by model axis/1",
             "config.follower_start: required by model axis/1"},
        Case{"too near", near, "follower_start: 0.0707", "config.follower_start: 0.0707"},
        Case{"not finite", nan, "follower_start[2] is not finite",
             "config.follower_start[2] is not finite"}}) {
    Frames out;
    grpc::Status s = TryGenerate("axis", leader, Conv(false), pb::Rig(), k.start, &out);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << k.what;
    EXPECT_NE(s.error_message().find(k.generate_says), std::string::npos) << s.error_message();
    s = TryStream("axis", leader, Conv(false), 15, pb::Rig(), k.start, &out);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << k.what;
    EXPECT_NE(s.error_message().find(k.stream_says), std::string::npos) << s.error_message();
    EXPECT_EQ(out.rows(), 0) << k.what;
  }
  // A model that does not face the follower ignores the field.
  EXPECT_EQ(MaxDiff(Generate("metric", leader, Conv(false), pb::Rig(), near),
                    Generate("metric", leader, Conv(false))),
            0.0);
}

}  // namespace
}  // namespace mixmatch::testing
