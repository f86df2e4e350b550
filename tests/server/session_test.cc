#include "server/session.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <random>

#include "gtest/gtest.h"
#include "mixmatch/internal/session_snapshot.pb.h"
#include "server/coordinates.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::server {
namespace {

using ::mixmatch::testing::OfflineFollower;
using ::mixmatch::testing::SyntheticLeader;
using ::mixmatch::testing::TempDir;
using ::mixmatch::testing::WriteTinyModel;

class SessionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = TempDir("session");
    ckpt_ = WriteTinyModel(root_, "tiny", "1", 7, /*online=*/true, /*lookahead=*/1);
    auto m = LoadModelVersion(root_ + "/tiny/1", "tiny", "1");
    ASSERT_TRUE(m.ok()) << m.status();
    model_ = *m;
  }
  void TearDown() override { std::filesystem::remove_all(root_); }

  nn::Mat Label(int k) const {
    nn::Mat l = nn::Mat::Zero(1, model_->num_classes());
    l(0, k) = 1;
    return l;
  }

  // Streams every frame through the session, stepping the model inline; returns the answers.
  std::vector<Answer> Run(ReactionSession* s, const Frames& leader, double fps,
                          std::vector<Tick>* all_ticks = nullptr, int change_at = -1,
                          const nn::Mat* change = nullptr) {
    std::vector<Answer> answers;
    gan::GeneratorScratch scratch;
    nn::Mat f;
    for (int t = 0; t < leader.rows(); ++t) {
      std::vector<Tick> ticks;
      const absl::Status st =
          s->AddFrame(t, t / fps, absl::MakeConstSpan(leader.row(t).data(), leader.cols()),
                      t == change_at ? change : nullptr, 0, &ticks, &answers);
      EXPECT_TRUE(st.ok()) << st;
      for (Tick& tick : ticks) {
        s->state()->label = tick.label;
        auto ready = model_->stepper->Push(tick.frame, s->state(), &scratch, &f);
        EXPECT_TRUE(ready.ok());
        if (*ready) s->OnFollower(f.data(), &answers);
        if (all_ticks != nullptr) all_ticks->push_back(std::move(tick));
      }
    }
    for (;;) {
      auto more = model_->stepper->Flush(s->state(), &scratch, &f);
      EXPECT_TRUE(more.ok());
      if (!*more) break;
      s->OnFollower(f.data(), &answers);
    }
    s->Finish(0, &answers);
    return answers;
  }

  std::string root_, ckpt_;
  std::shared_ptr<const LoadedModel> model_;
};

TEST_F(SessionTest, DirectRateEqualsOfflineInference) {
  const Frames leader = SyntheticLeader(20);
  SessionOptions o;
  o.client_fps = 15;
  auto s = ReactionSession::Create(model_, Label(2), o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE((*s)->direct());
  const std::vector<Answer> answers = Run(s->get(), leader, 15);
  const Frames want = OfflineFollower(ckpt_, leader, {0, 0, 1, 0, 0, 0});
  ASSERT_EQ(answers.size(), 20u);
  for (int t = 0; t < 20; ++t) {
    EXPECT_EQ(answers[t].seq, static_cast<uint64_t>(t));
    for (int i = 0; i < 45; ++i) {
      // Stepping equals the sequence forward to float rounding (engine tests: 1e-5); the
      // per-frame unit maps round differently from SbuMetresToRaw by ~1e-7 m.
      ASSERT_NEAR(answers[t].pose[i], want(t, i), 1e-4) << "frame " << t << " value " << i;
    }
  }
}

TEST_F(SessionTest, DoubleRateInterpolatesBetweenModelFrames) {
  const Frames base = SyntheticLeader(12);
  // 30 fps: even frames are the 15 fps frames, odd frames their midpoints.
  Frames fast(23, 45);
  for (int t = 0; t < 23; ++t) {
    fast.row(t) = t % 2 == 0 ? Frames(base.row(t / 2))
                             : Frames(0.5f * (base.row(t / 2) + base.row(t / 2 + 1)));
  }
  SessionOptions direct_o;
  direct_o.client_fps = 15;
  auto d = ReactionSession::Create(model_, Label(0), direct_o);
  ASSERT_TRUE(d.ok());
  const std::vector<Answer> slow = Run(d->get(), base, 15);

  SessionOptions o;
  o.resample = Resample::kInterpolate;
  o.client_fps = 30;
  auto s = ReactionSession::Create(model_, Label(0), o);
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE((*s)->direct());
  std::vector<Tick> ticks;
  const std::vector<Answer> answers = Run(s->get(), fast, 30, &ticks);
  EXPECT_EQ(ticks.size(), 12u);  // one model tick per 15 fps frame
  ASSERT_EQ(answers.size(), 23u);
  for (int t = 0; t < 23; ++t) {
    EXPECT_EQ(answers[t].seq, static_cast<uint64_t>(t));
    for (int i = 0; i < 45; ++i) {
      const float want =
          t % 2 == 0 ? slow[t / 2].pose[i] : 0.5f * (slow[t / 2].pose[i] + slow[t / 2 + 1].pose[i]);
      ASSERT_NEAR(answers[t].pose[i], want, 1e-4) << "frame " << t;  // float rounding
    }
  }
}

// A tick phase of half a model period at twice the model's rate puts the ticks on the odd
// frames: the session then steps exactly the odd frames, as a direct session on them would,
// answers odd frames with those ticks and even ones between them, and the frame before the
// first tick with the first tick's follower.
TEST_F(SessionTest, TickPhaseShiftsTheModelGrid) {
  const Frames fast = SyntheticLeader(23);
  Frames odd(11, 45);
  for (int m = 0; m < 11; ++m) odd.row(m) = fast.row(2 * m + 1);
  SessionOptions direct_o;
  direct_o.client_fps = 15;
  auto d = ReactionSession::Create(model_, Label(3), direct_o);
  ASSERT_TRUE(d.ok());
  std::vector<Tick> direct_ticks;
  const std::vector<Answer> slow = Run(d->get(), odd, 15, &direct_ticks);
  ASSERT_EQ(slow.size(), 11u);

  SessionOptions o;
  o.resample = Resample::kInterpolate;
  o.client_fps = 30;
  o.tick_phase = 0.5;
  auto s = ReactionSession::Create(model_, Label(3), o);
  ASSERT_TRUE(s.ok()) << s.status();
  std::vector<Tick> ticks;
  const std::vector<Answer> answers = Run(s->get(), fast, 30, &ticks);
  ASSERT_EQ(ticks.size(), 11u);
  for (size_t m = 0; m < ticks.size(); ++m) {
    // Tolerance: normalisation of the same frames along two paths: float32 rounding only
    for (int i = 0; i < 45; ++i) ASSERT_NEAR(ticks[m].frame[i], direct_ticks[m].frame[i], 1e-5);
  }
  ASSERT_EQ(answers.size(), 23u);
  for (int t = 0; t < 23; ++t) {
    EXPECT_EQ(answers[t].seq, static_cast<uint64_t>(t));
    const int m = t / 2;
    for (int i = 0; i < 45; ++i) {
      float want;
      if (t == 0) {
        want = slow[0].pose[i];
      } else if (t % 2 == 1) {
        want = slow[m].pose[i];
      } else if (t == 22) {
        want = slow[10].pose[i];  // after the last tick: its follower, at the end (Finish)
      } else {
        want = 0.5f * (slow[m - 1].pose[i] + slow[m].pose[i]);
      }
      // Tolerance: an average of two float32 answers that themselves differ by rounding (model
      // steps in another order)
      ASSERT_NEAR(answers[t].pose[i], want, 1e-4) << "frame " << t << " value " << i;
    }
  }
  // Extrapolating: the same ticks; every frame is still answered once, in order, and the
  // frame before the first tick with the first tick's follower.
  o.resample = Resample::kExtrapolate;
  auto e = ReactionSession::Create(model_, Label(3), o);
  ASSERT_TRUE(e.ok());
  std::vector<Tick> e_ticks;
  const std::vector<Answer> e_answers = Run(e->get(), fast, 30, &e_ticks);
  EXPECT_EQ(e_ticks.size(), 11u);
  ASSERT_EQ(e_answers.size(), 23u);
  for (int t = 0; t < 23; ++t) EXPECT_EQ(e_answers[t].seq, static_cast<uint64_t>(t));
  // Tolerance: streaming against whole-sequence inference, float32 (as above)
  for (int i = 0; i < 45; ++i) ASSERT_NEAR(e_answers[0].pose[i], slow[0].pose[i], 1e-4);
  o.resample = Resample::kInterpolate;

  o.tick_phase = 1;
  EXPECT_EQ(ReactionSession::Create(model_, Label(3), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o.tick_phase = -0.1;
  EXPECT_EQ(ReactionSession::Create(model_, Label(3), o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(SpreadTickPhase, ConsecutiveSessionsCoverThePeriodEvenly) {
  for (uint64_t start : {uint64_t{1}, uint64_t{57}, uint64_t{1} << 33}) {
    for (int n : {2, 6, 16, 100, 384}) {
      std::vector<double> p;
      for (int k = 0; k < n; ++k) {
        p.push_back(SpreadTickPhase(start + k));
        ASSERT_GE(p.back(), 0);
        ASSERT_LT(p.back(), 1);
      }
      std::sort(p.begin(), p.end());
      double gap = 1 - p.back() + p.front();
      for (int k = 1; k < n; ++k) gap = std::max(gap, p[k] - p[k - 1]);
      EXPECT_LT(gap, 2.0 / n) << "start " << start << " n " << n;
    }
  }
}

TEST_F(SessionTest, ExtrapolationAnswersWithoutWaiting) {
  const Frames leader = SyntheticLeader(24);
  SessionOptions o;
  o.client_fps = 30;
  o.resample = Resample::kExtrapolate;
  auto s = ReactionSession::Create(model_, Label(1), o);
  ASSERT_TRUE(s.ok());
  const std::vector<Answer> answers = Run(s->get(), leader, 30);
  ASSERT_EQ(answers.size(), 24u);
  int extrapolated = 0;
  for (size_t t = 0; t < answers.size(); ++t) {
    EXPECT_EQ(answers[t].seq, t);
    extrapolated += answers[t].extrapolated;
    for (float v : answers[t].pose) ASSERT_TRUE(std::isfinite(v));
  }
  EXPECT_GT(extrapolated, 0);
}

// Steps every tick at once and counts the answers out after each leader frame.
struct Stepped {
  std::vector<Answer> answers;
  std::vector<size_t> out_after;      // answers out after leader frame t
  std::vector<std::vector<float>> f;  // follower ticks in client coordinates (metres)
};

Stepped RunCounting(const LoadedModel& m, ReactionSession* s, const Frames& leader, double fps) {
  Stepped r;
  gan::GeneratorScratch scratch;
  nn::Mat f;
  const CoordinateMap map(ClientConvention{}, m.units, m.num_joints());
  for (int t = 0; t < leader.rows(); ++t) {
    std::vector<Tick> ticks;
    EXPECT_TRUE(s->AddFrame(t, t / fps, absl::MakeConstSpan(leader.row(t).data(), leader.cols()),
                            nullptr, 0, &ticks, &r.answers)
                    .ok());
    for (Tick& tick : ticks) {
      s->state()->label = tick.label;
      auto ready = m.stepper->Push(tick.frame, s->state(), &scratch, &f);
      EXPECT_TRUE(ready.ok());
      if (*ready) s->OnFollower(f.data(), &r.answers);
    }
    r.out_after.push_back(r.answers.size());
  }
  s->Finish(0, &r.answers);
  return r;
}

double MaxStep(const std::vector<Answer>& a) {
  double m = 0;
  for (size_t t = 1; t < a.size(); ++t) {
    for (size_t i = 0; i < a[t].pose.size(); ++i) {
      m = std::max(m, std::fabs(static_cast<double>(a[t].pose[i]) - a[t - 1].pose[i]));
    }
  }
  return m;
}

TEST_F(SessionTest, ForecastAnswersAtOnceAndMovesContinuously) {
  // A model without lookahead: every 90 fps frame is answered as soon as its ticks are stepped.
  WriteTinyModel(root_, "l0", "1", 9, /*online=*/true, /*lookahead=*/0);
  auto m = LoadModelVersion(root_ + "/l0/1", "l0", "1");
  ASSERT_TRUE(m.ok()) << m.status();
  const Frames leader = SyntheticLeader(90);  // 1 s at 90 fps
  SessionOptions o;
  o.client_fps = 90;
  EXPECT_EQ(o.resample, Resample::kForecast);  // the default
  auto fs = ReactionSession::Create(*m, Label(3), o);
  ASSERT_TRUE(fs.ok());
  const Stepped forecast = RunCounting(**m, fs->get(), leader, 90);
  ASSERT_EQ(forecast.answers.size(), 90u);
  for (int t = 0; t < 90; ++t) {
    EXPECT_EQ(forecast.out_after[t], static_cast<size_t>(t + 1)) << "frame " << t << " waited";
    EXPECT_EQ(forecast.answers[t].seq, static_cast<uint64_t>(t));
  }
  const SessionOptions forecast_options = o;
  o.resample = Resample::kExtrapolate;
  auto es = ReactionSession::Create(*m, Label(3), o);
  ASSERT_TRUE(es.ok());
  const Stepped extrapolate = RunCounting(**m, es->get(), leader, 90);
  o.resample = Resample::kInterpolate;
  auto is = ReactionSession::Create(*m, Label(3), o);
  ASSERT_TRUE(is.ok());
  const Stepped interpolate = RunCounting(**m, is->get(), leader, 90);
  // The model's own frames are interpolate's answers at the ticks (every 6th frame).
  double model_step = 0;
  for (int t = 6; t < 90; t += 6) {
    for (size_t i = 0; i < 45; ++i) {
      model_step =
          std::max(model_step, std::fabs(static_cast<double>(interpolate.answers[t].pose[i]) -
                                         interpolate.answers[t - 6].pose[i]));
    }
  }
  // Forecast (gain b): an answer moves by (g_k - d_k) / 6 with
  // g_k - d_k = (f_k - f_(k-1)) + b ((f_k - f_(k-1)) - (f_(k-1) - f_(k-2))), at most 1 + 2b model
  // steps per coordinate: (1 + 2b) / 6 of a model step per 90 fps frame, where extrapolation
  // jumps by the whole forecast error at a tick.
  EXPECT_LE(MaxStep(forecast.answers),
            (1 + 2 * forecast_options.forecast_gain) / 6 * model_step + 1e-6);
  EXPECT_LT(MaxStep(forecast.answers), MaxStep(extrapolate.answers));
  // Gain 0 plays the model's own path one model period late: the answer at tick k + 1 is f_k.
  o.resample = Resample::kForecast;
  o.forecast_gain = 0;
  auto zs = ReactionSession::Create(*m, Label(3), o);
  ASSERT_TRUE(zs.ok());
  const Stepped late = RunCounting(**m, zs->get(), leader, 90);
  for (int t = 12; t < 90; t += 6) {
    for (size_t i = 0; i < 45; ++i) {
      // Float rounding of a lerp of O(1) values.
      ASSERT_NEAR(late.answers[t].pose[i], interpolate.answers[t - 6].pose[i], 1e-5) << t;
    }
  }
  o.forecast_gain = 1.5;
  EXPECT_EQ(ReactionSession::Create(*m, Label(3), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Interpolation waits: some frames are answered only after a later frame arrives.
  int waited = 0;
  for (int t = 0; t < 90; ++t) waited += interpolate.out_after[t] < static_cast<size_t>(t + 1);
  EXPECT_GT(waited, 60);
}

TEST_F(SessionTest, TimestampsDriveResamplingWhenFpsIsZero) {
  const Frames leader = SyntheticLeader(10);
  SessionOptions o;  // fps 0: timestamps
  auto s = ReactionSession::Create(model_, Label(1), o);
  ASSERT_TRUE(s.ok());
  std::vector<Tick> ticks;
  std::vector<Answer> answers;
  // 10 frames at 1/15 s: the same instants as the model's ticks.
  answers = Run(s->get(), leader, 15, &ticks);
  EXPECT_EQ(ticks.size(), 10u);
  EXPECT_EQ(answers.size(), 10u);
}

TEST_F(SessionTest, LabelChangeBlendsOverFrames) {
  const Frames leader = SyntheticLeader(12);
  SessionOptions o;
  o.client_fps = 15;
  o.label_blend_frames = 4;
  auto s = ReactionSession::Create(model_, Label(0), o);
  ASSERT_TRUE(s.ok());
  const nn::Mat to = Label(3);
  std::vector<Tick> ticks;
  Run(s->get(), leader, 15, &ticks, /*change_at=*/5, &to);
  ASSERT_EQ(ticks.size(), 12u);
  for (int t = 0; t < 12; ++t) {
    const float a = t < 5 ? 0.f : std::min(1.f, (t - 4) / 4.f);
    EXPECT_FLOAT_EQ(ticks[t].label(0, 0), 1 - a) << t;
    EXPECT_FLOAT_EQ(ticks[t].label(0, 3), a) << t;
  }
}

TEST_F(SessionTest, BadFramesNameTheirField) {
  SessionOptions o;
  o.client_fps = 15;
  auto s = ReactionSession::Create(model_, Label(0), o);
  ASSERT_TRUE(s.ok());
  std::vector<Tick> ticks;
  std::vector<Answer> answers;
  std::vector<float> pose(45, 0.5f);
  auto add = [&](uint64_t seq, const std::vector<float>& p) {
    return (*s)->AddFrame(seq, 0, p, nullptr, 0, &ticks, &answers);
  };
  auto short_pose = std::vector<float>(44, 0.f);
  absl::Status st = add(1, short_pose);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("frame.pose.positions"), std::string::npos) << st;
  pose[7] = std::nanf("");
  st = add(1, pose);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("frame.pose.positions[7]"), std::string::npos) << st;
  pose[7] = 1e6f;
  EXPECT_EQ(add(1, pose).code(), absl::StatusCode::kInvalidArgument);
  pose[7] = 0.5f;
  EXPECT_TRUE(add(5, pose).ok());
  st = add(5, pose);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("frame.seq"), std::string::npos);
  EXPECT_EQ(ticks.size(), 1u);  // the failed frames changed nothing
}

// Found by fuzz/session_fuzz: a frame long after the previous one made every tick of the gap
// at once (config.fps 5e-307 asked for 1e307 ticks: a hang). Now more than 60 s is refused.
TEST_F(SessionTest, RefusesFramesMoreThanAMinuteApart) {
  std::vector<Tick> ticks;
  std::vector<Answer> answers;
  const std::vector<float> pose(45, 0.5f);
  auto s = ReactionSession::Create(model_, Label(0), SessionOptions());  // timestamps
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE((*s)->AddFrame(1, 0, pose, nullptr, 0, &ticks, &answers).ok());
  absl::Status st = (*s)->AddFrame(2, 1000, pose, nullptr, 0, &ticks, &answers);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  EXPECT_NE(st.message().find("frame.timestamp"), std::string::npos) << st;
  EXPECT_EQ(ticks.size(), 1u);  // the refused frame made none
  EXPECT_TRUE((*s)->AddFrame(2, 59, pose, nullptr, 0, &ticks, &answers).ok());
  EXPECT_EQ(ticks.size(), 1u + 59 * 15);

  SessionOptions slow;
  slow.client_fps = 0.001;  // 1000 s per frame
  s = ReactionSession::Create(model_, Label(0), slow);
  ASSERT_TRUE(s.ok()) << s.status();
  ticks.clear();
  ASSERT_TRUE((*s)->AddFrame(1, 0, pose, nullptr, 0, &ticks, &answers).ok());
  st = (*s)->AddFrame(2, 0, pose, nullptr, 0, &ticks, &answers);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  EXPECT_NE(st.message().find("config.fps"), std::string::npos) << st;
  EXPECT_EQ(ticks.size(), 1u);
}

// Resuming: a session snapshotted after frame k and restored (through the token's bytes) answers
// every frame exactly as the uninterrupted session does, at every rate and resampling mode,
// with a label blend running across the cut and a label change after it.
class ResumeTest : public SessionTest {
 protected:
  // Steps frames [from, to) of `leader` through *s (ticks stepped inline, as Run does);
  // `flush` ends the stream as Run does.
  void Feed(ReactionSession* s, const Frames& leader, double fps, int from, int to, bool flush,
            std::vector<Answer>* answers) {
    gan::GeneratorScratch scratch;
    nn::Mat f;
    for (int t = from; t < to; ++t) {
      std::vector<Tick> ticks;
      const nn::Mat* change = t == change_at_ ? &change_ : nullptr;
      ASSERT_TRUE(s->AddFrame(10 + t, 0.5 + t / fps,
                              absl::MakeConstSpan(leader.row(t).data(), leader.cols()), change, 0,
                              &ticks, answers)
                      .ok());
      for (Tick& tick : ticks) {
        s->state()->label = tick.label;
        auto ready = model_->stepper->Push(tick.frame, s->state(), &scratch, &f);
        ASSERT_TRUE(ready.ok());
        if (*ready) s->OnFollower(f.data(), answers);
      }
    }
    if (!flush) return;
    for (;;) {
      auto more = model_->stepper->Flush(s->state(), &scratch, &f);
      ASSERT_TRUE(more.ok());
      if (!*more) break;
      s->OnFollower(f.data(), answers);
    }
    s->Finish(0, answers);
  }

  // The token a server would hand out after frame `at`.
  std::string TokenAfter(const SessionOptions& o, const Frames& leader, double fps, int at,
                         std::vector<Answer>* answers) {
    auto s = ReactionSession::Create(model_, Label(1), o);
    EXPECT_TRUE(s.ok()) << s.status();
    Feed(s->get(), leader, fps, 0, at, false, answers);
    internal::SessionSnapshot snap;
    (*s)->Snapshot(&snap);
    return snap.SerializeAsString();
  }

  absl::StatusOr<std::unique_ptr<ReactionSession>> FromToken(const std::string& token) {
    internal::SessionSnapshot snap;
    if (!snap.ParseFromString(token)) return absl::InvalidArgumentError("unparsable");
    return ReactionSession::Restore(model_, snap, 0);
  }

  int change_at_ = -1;
  nn::Mat change_;
};

TEST_F(ResumeTest, RestoredSessionAnswersExactlyAsTheUninterruptedOne) {
  const Frames leader = SyntheticLeader(70);
  change_ = Label(4);
  struct Case {
    const char* name;
    double fps;
    Resample mode;
  };
  for (const Case& c :
       {Case{"direct", 15, Resample::kForecast}, Case{"forecast", 90, Resample::kForecast},
        Case{"interpolate", 90, Resample::kInterpolate},
        Case{"extrapolate", 40, Resample::kExtrapolate},
        Case{"timestamps", 0, Resample::kForecast}}) {
    SCOPED_TRACE(c.name);
    SessionOptions o;
    o.client_fps = c.fps;
    o.resample = c.mode;
    o.label_blend_frames = 6;
    o.tick_phase = c.fps == 90 ? 0.3 : 0;
    const double rate = c.fps > 0 ? c.fps : 33;  // the timestamps' rate
    for (const int cut : {1, 7, 31}) {
      change_at_ = cut - 1;  // a blend over 6 ticks runs across the cut
      std::vector<Answer> want;
      auto whole = ReactionSession::Create(model_, Label(1), o);
      ASSERT_TRUE(whole.ok());
      Feed(whole->get(), leader, rate, 0, leader.rows(), true, &want);
      ASSERT_EQ(want.size(), static_cast<size_t>(leader.rows()));

      std::vector<Answer> got;
      const std::string token = TokenAfter(o, leader, rate, cut, &got);
      auto resumed = FromToken(token);
      ASSERT_TRUE(resumed.ok()) << resumed.status();
      EXPECT_EQ((*resumed)->last_seq(), static_cast<uint64_t>(10 + cut - 1));
      Feed(resumed->get(), leader, rate, cut, leader.rows(), true, &got);
      ASSERT_EQ(got.size(), want.size()) << "cut " << cut;
      for (size_t i = 0; i < want.size(); ++i) {
        ASSERT_EQ(got[i].seq, want[i].seq);
        ASSERT_EQ(got[i].extrapolated, want[i].extrapolated);
        ASSERT_EQ(got[i].pose, want[i].pose) << "cut " << cut << " answer " << i;  // bit for bit
      }
    }
  }
}

TEST_F(ResumeTest, RefusesTokensThatDoNotFitTheModel) {
  const Frames leader = SyntheticLeader(20);
  SessionOptions o;
  o.client_fps = 90;
  std::vector<Answer> ignored;
  const std::string token = TokenAfter(o, leader, 90, 13, &ignored);
  ASSERT_TRUE(FromToken(token).ok());
  internal::SessionSnapshot good;
  ASSERT_TRUE(good.ParseFromString(token));
  auto refused = [&](const std::function<void(internal::SessionSnapshot*)>& edit,
                     absl::StatusCode code, const std::string& says) {
    internal::SessionSnapshot bad = good;
    edit(&bad);
    auto r = ReactionSession::Restore(model_, bad, 0);
    EXPECT_EQ(r.status().code(), code) << r.status();
    EXPECT_NE(r.status().message().find("config.resume"), std::string::npos) << r.status();
    EXPECT_NE(r.status().message().find(says), std::string::npos) << r.status();
  };
  refused([](auto* s) { s->set_format(2); }, absl::StatusCode::kInvalidArgument, "format 2");
  refused([](auto* s) { s->set_checkpoint_sha256("00"); }, absl::StatusCode::kFailedPrecondition,
          "does not hold");
  refused([](auto* s) { s->set_model_version("9"); }, absl::StatusCode::kFailedPrecondition,
          "tiny/9");
  refused([](auto* s) { s->mutable_lstm_h(0)->set_cols(3); }, absl::StatusCode::kInvalidArgument,
          "lstm_h");
  refused([](auto* s) { s->mutable_lstm_c()->RemoveLast(); }, absl::StatusCode::kInvalidArgument,
          "encoder states");
  refused([](auto* s) { s->set_f_last(0, std::nanf("")); }, absl::StatusCode::kInvalidArgument,
          "f_last not finite");
  refused([](auto* s) { s->set_generator_produced(s->generator_produced() - 5); },
          absl::StatusCode::kInvalidArgument, "generator counters");
  refused([](auto* s) { s->set_followers(s->ticks_made() + 1); },
          absl::StatusCode::kInvalidArgument, "follower counters");
  refused([](auto* s) { s->set_resample(7); }, absl::StatusCode::kInvalidArgument, "resample");
  refused([](auto* s) { s->set_forecast_gain(3); }, absl::StatusCode::kInvalidArgument, "gain");
  refused([](auto* s) { s->mutable_label_to()->set_cols(2); }, absl::StatusCode::kInvalidArgument,
          "label_to");
  // A clock far behind its frames would make the next frame step through an endless backlog.
  refused([](auto* s) { s->set_t0(-1e300); }, absl::StatusCode::kInvalidArgument,
          "resampling clock");
}

// A token comes back from the client: flipped bytes must never crash a session or make it read
// out of bounds (run under ASan), whatever Restore lets through.
TEST_F(ResumeTest, CorruptedTokensNeverCrash) {
  const Frames leader = SyntheticLeader(30);
  SessionOptions o;
  o.client_fps = 90;
  std::vector<Answer> ignored;
  const std::string token = TokenAfter(o, leader, 90, 17, &ignored);
  std::mt19937 rng(7);
  int parsed = 0, restored = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string t = token;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int k = 0; k < flips; ++k) t[rng() % t.size()] ^= static_cast<char>(1 + rng() % 255);
    internal::SessionSnapshot snap;
    if (!snap.ParseFromString(t)) continue;
    ++parsed;
    auto s = ReactionSession::Restore(model_, snap, 0);
    if (!s.ok()) {
      EXPECT_TRUE(s.status().code() == absl::StatusCode::kInvalidArgument ||
                  s.status().code() == absl::StatusCode::kFailedPrecondition)
          << s.status();
      continue;
    }
    ++restored;
    std::vector<Answer> answers;
    gan::GeneratorScratch scratch;
    nn::Mat f;
    const uint64_t next = (*s)->last_seq() + 1;
    for (int i = 0; i < 12; ++i) {
      std::vector<Tick> ticks;
      if (!(*s)->AddFrame(next + i, 100.0 + i, absl::MakeConstSpan(leader.row(i).data(), 45),
                          nullptr, 0, &ticks, &answers)
               .ok()) {
        break;
      }
      for (Tick& tick : ticks) {
        (*s)->state()->label = tick.label;
        auto ready = model_->stepper->Push(tick.frame, (*s)->state(), &scratch, &f);
        if (ready.ok() && *ready) (*s)->OnFollower(f.data(), &answers);
      }
    }
  }
  EXPECT_GT(parsed, 100);   // the trials reach Restore
  EXPECT_GT(restored, 10);  // and some get past it (flips in float payloads)
}

TEST_F(SessionTest, OfflineModelCannotStream) {
  WriteTinyModel(root_, "off", "1", 3, /*online=*/false);
  auto m = LoadModelVersion(root_ + "/off/1", "off", "1");
  ASSERT_TRUE(m.ok());
  auto s = ReactionSession::Create(*m, Label(0), SessionOptions());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.status().message().find("config.model"), std::string::npos);
}

TEST(CoordinateMap, SbuRawMatchesTheReaderAndConventionsRoundTrip) {
  const Frames leader = ::mixmatch::testing::SyntheticLeader(3);
  Frames raw = leader;
  SbuMetresToRaw(&raw);
  const CoordinateMap map(ClientConvention(), Units::kSbuRaw, 15);
  std::vector<float> out(45), back(45);
  map.ToModel(leader.row(1).data(), out.data());
  for (int i = 0; i < 45; ++i) EXPECT_NEAR(out[i], raw(1, i), 1e-5);  // float vs double maps
  ClientConvention cm_zup;
  cm_zup.metres_per_unit = 0.01;
  cm_zup.z_up = true;
  const CoordinateMap m2(cm_zup, Units::kSbuRaw, 15);
  std::vector<float> cm(45);
  for (int j = 0; j < 15; ++j) {  // metres Y up -> centimetres Z up: (x, -z, y) * 100
    cm[3 * j] = leader(1, 3 * j) * 100;
    cm[3 * j + 1] = -leader(1, 3 * j + 2) * 100;
    cm[3 * j + 2] = leader(1, 3 * j + 1) * 100;
  }
  m2.ToModel(cm.data(), out.data());
  // Tolerance: a convention round trip (axes, cm) in float32: a few ulps of values up to ~3 m
  for (int i = 0; i < 45; ++i) EXPECT_NEAR(out[i], raw(1, i), 1e-5);
  m2.ToClient(out.data(), back.data());
  for (int i = 0; i < 45; ++i) EXPECT_NEAR(back[i], cm[i], 1e-3);  // 1e-5 m in centimetres
}

TEST(ResolveLabel, ValuesNamesAndErrors) {
  const std::vector<std::string> classes = {"kicking", "pushing", "hugging"};
  auto l = ResolveLabel({}, std::vector<std::string>{"Hugging", "pushing=-1"}, classes, "label");
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ((*l)(0, 0), 0);
  EXPECT_EQ((*l)(0, 1), -1);
  EXPECT_EQ((*l)(0, 2), 1);
  auto wrong = ResolveLabel(std::vector<float>{1, 0}, {}, classes, "config.label");
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(wrong.status().message().find("config.label.values"), std::string::npos);
  auto unknown = ResolveLabel({}, std::vector<std::string>{"dancing"}, classes, "label");
  EXPECT_NE(unknown.status().message().find("label.class_names[0]"), std::string::npos);
  EXPECT_EQ(ResolveLabel({}, {}, classes, "label").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace mixmatch::server
