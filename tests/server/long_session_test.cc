// A long online session with the shipped default model: SBU leaders chained one after another
// (each placed where the previous one ended), a 90 fps client, the label changed every 3 s.
// The follower must stay plausible: finite, exact bones, at a distance from the leader within
// the data's range, no drift. 20 s by default; the benchmark figure of the issue is the same
// test run for 2 minutes:
//   MIXMATCH_LONG_SESSION_SECONDS=120 build/release/tests/server/server_tests
//       --gtest_filter='LongSession*'   (one command line)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "model/data/sbu_reader.h"
#include "model/eval/motion_quality.h"
#include "server/session.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::server {
namespace {

constexpr int kTorso = 2;
constexpr double kFps = 90;

double TorsoDistance(const float* a, const float* b) {
  const double dx = a[3 * kTorso] - b[3 * kTorso], dz = a[3 * kTorso + 2] - b[3 * kTorso + 2];
  return std::sqrt(dx * dx + dz * dz);  // on the floor plane
}

Frames Resample90(const Frames& f) {
  const int T = static_cast<int>(f.rows());
  const int n = (T - 1) * 6 + 1;
  Frames o(n, f.cols());
  for (int i = 0; i < n; ++i) {
    const int a = i / 6, b = std::min(T - 1, a + 1);
    const float w = static_cast<float>(i % 6) / 6;
    o.row(i) = f.row(a) * (1 - w) + f.row(b) * w;
  }
  return o;
}

TEST(LongSession, ChainedLeadersAndLabelChangesStayPlausible) {
  MIXMATCH_REQUIRE_SBU();
  // The default model (it faces the follower: the first sequence's follower start).
  const std::string dir = std::string(MIXMATCH_SERVER_TESTDATA) + "/../../../models/sbu-online/6";
  auto model = LoadModelVersion(dir, "sbu-online", "6");
  ASSERT_TRUE(model.ok()) << model.status();
  const LoadedModel& m = **model;
  double seconds = 20;
  if (const char* e = std::getenv("MIXMATCH_LONG_SESSION_SECONDS")) seconds = std::atof(e);
  ASSERT_GT(seconds, 0);
  SbuOptions o;
  o.classes = SbuPaperClasses();
  auto ds = ReadSbuDataset(testing::SbuDir(), o);
  ASSERT_TRUE(ds.ok()) << ds.status();
  // The data's leader-follower torso distances (every frame of every sequence).
  double real_min = 1e9, real_max = 0;
  for (const MotionSequence& s : ds->sequences) {
    for (int t = 0; t < s.num_frames(); ++t) {
      const double d =
          TorsoDistance(s.leader_frames().row(t).data(), s.follower_frames().row(t).data());
      real_min = std::min(real_min, d);
      real_max = std::max(real_max, d);
    }
  }
  // The chained leader at 90 fps: sequences in a fixed shuffled order, each translated on the
  // floor so that its first torso is where the previous one's last torso was.
  const int frames = static_cast<int>(seconds * kFps);
  Frames leader(0, 45);
  const float* start = ds->sequences[0].follower_frames().row(0).data() + 3 * kTorso;
  for (size_t k = 0; leader.rows() < frames; k = (k + 37) % ds->sequences.size()) {
    Frames next = Resample90(ds->sequences[k].leader_frames());
    if (leader.rows() > 0) {
      for (int a : {0, 2}) {
        const float shift = leader(leader.rows() - 1, 3 * kTorso + a) - next(0, 3 * kTorso + a);
        for (int j = 0; j < 15; ++j) next.col(3 * j + a).array() += shift;
      }
    }
    Frames joined(leader.rows() + next.rows(), 45);
    joined << leader, next;
    leader = std::move(joined);
  }
  leader.conservativeResize(frames, 45);

  SessionOptions so;
  so.client_fps = kFps;
  so.follower_start.assign(start, start + 3);
  nn::Mat label = nn::Mat::Zero(1, m.num_classes());
  label(0, 0) = 1;
  auto session = ReactionSession::Create(*model, label, so);
  ASSERT_TRUE(session.ok()) << session.status();
  ReactionSession& s = **session;
  gan::GeneratorScratch scratch;
  nn::Mat f;
  std::vector<Answer> answers;
  const int change_every = static_cast<int>(3 * kFps);
  for (int t = 0; t < frames; ++t) {
    nn::Mat next = nn::Mat::Zero(1, m.num_classes());
    const int change = t / change_every;
    if (change % 7 == 6) {
      next(0, 2) = next(0, 3) = 1;  // a mix: shaking hands + hugging
    } else {
      next(0, change % 7 % m.num_classes()) = 1;
    }
    std::vector<Tick> ticks;
    const bool new_label = t > 0 && t % change_every == 0;
    ASSERT_TRUE(s.AddFrame(t, t / kFps, absl::MakeConstSpan(leader.row(t).data(), 45),
                           new_label ? &next : nullptr, 0, &ticks, &answers)
                    .ok());
    for (Tick& tick : ticks) {
      s.state()->label = tick.label;
      auto ready = m.stepper->Push(tick.frame, s.state(), &scratch, &f);
      ASSERT_TRUE(ready.ok());
      if (*ready) s.OnFollower(f.data(), &answers);
    }
  }
  s.Finish(0, &answers);
  ASSERT_EQ(static_cast<int>(answers.size()), frames);
  Frames follower(frames, 45);
  for (int t = 0; t < frames; ++t) {
    for (float v : answers[t].pose) ASSERT_TRUE(std::isfinite(v)) << "frame " << t;
    std::copy(answers[t].pose.begin(), answers[t].pose.end(), follower.row(t).data());
  }
  const auto& bones = m.skeleton->bones();
  const double bone_err = eval::MaxBoneError(follower, bones, m.config.generator.rest_bones);
  EXPECT_LT(bone_err, 1e-3);  // the bound: 1 mm
  // Distance to the leader within the data's range (10 cm of slack below, 30 cm above), in
  // every tenth of the session: no drift.
  const int tenth = frames / 10;
  std::string per_tenth;
  for (int k = 0; k < 10; ++k) {
    double lo = 1e9, hi = 0, sum = 0;
    for (int t = k * tenth; t < (k + 1) * tenth; ++t) {
      const double d = TorsoDistance(leader.row(t).data(), follower.row(t).data());
      lo = std::min(lo, d);
      hi = std::max(hi, d);
      sum += d;
    }
    per_tenth += absl::StrFormat(" %.2f", sum / tenth);
    EXPECT_GT(lo, real_min - 0.1) << "tenth " << k;
    EXPECT_LT(hi, real_max + 0.3) << "tenth " << k;
  }
  const eval::Spread jump = eval::Summarize(eval::MaxJointSteps(follower));
  const eval::Spread real = eval::Summarize(eval::MaxJointSteps(leader));
  std::printf(
      "long session: %.0f s at 90 fps, %d label changes; follower-leader distance (m) per tenth:%s "
      "(data %.2f..%.2f); bones vs rest max %.4f mm; joint jump per frame p99 %.1f max %.1f cm "
      "(the chained real leader, seams included: p99 %.1f max %.1f cm)\n",
      seconds, frames / change_every, per_tenth.c_str(), real_min, real_max, 1000 * bone_err,
      100 * jump.p99, 100 * jump.max, 100 * real.p99, 100 * real.max);
}

}  // namespace
}  // namespace mixmatch::server
