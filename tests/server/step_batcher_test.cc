// The step batcher's wait: a lone attached client is stepped at once; with several attached,
// the worker waits (up to max_wait) until all of them are queued, then steps them together.
#include "server/step_batcher.h"

#include <sched.h>

#include <atomic>
#include <memory>

#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"
#include "tests/server/server_test_util.h"

namespace mixmatch::testing {
namespace {

using server::BatcherOptions;
using server::StepBatcher;
using server::StepClient;

// One tick per Submit; Done() tells when its step ran.
class FakeClient final : public StepClient {
 public:
  // extra_values > 0: each tick's frame is that much wider than the model's (a client's bug).
  explicit FakeClient(const gan::GeneratorStepper* stepper, int extra_values = 0)
      : stepper_(stepper),
        state_(stepper->InitialState(nn::Mat::Zero(1, 6))),
        extra_(extra_values) {}
  const gan::GeneratorStepper& stepper() const override { return *stepper_; }
  server::StepWork TakeStep() override {
    server::StepWork w;
    w.kind = server::StepWork::Kind::kTick;
    w.state = &state_;
    w.frame.assign(3 * stepper_->config().num_joints + extra_, 0.1f);
    return w;
  }
  bool StepDone(const absl::Status& status, const std::vector<const float*>& /*followers*/,
                server::StepWork::Kind /*kind*/) override {
    if (extra_ == 0) {
      EXPECT_TRUE(status.ok()) << status;
    }
    status_ = status;
    policy_ = sched_getscheduler(0);  // the worker thread's
    done_.Notify();
    return false;
  }
  bool WaitDone(absl::Duration timeout) { return done_.WaitForNotificationWithTimeout(timeout); }
  bool HasRun() const { return done_.HasBeenNotified(); }
  int policy() const { return policy_; }                  // after WaitDone
  const absl::Status& status() const { return status_; }  // after WaitDone

 private:
  const gan::GeneratorStepper* stepper_;
  gan::GeneratorState state_;
  const int extra_;
  int policy_ = -1;
  absl::Status status_;
  absl::Notification done_;
};

class StepBatcherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto trainer = gan::Trainer::Create(TinyConfig(/*online=*/true, 0, 3));
    ASSERT_TRUE(trainer.ok()) << trainer.status();
    auto stepper =
        gan::GeneratorStepper::Create((*trainer)->config().generator, (*trainer)->generator());
    ASSERT_TRUE(stepper.ok()) << stepper.status();
    stepper_ = std::make_unique<gan::GeneratorStepper>(*std::move(stepper));
  }
  std::unique_ptr<gan::GeneratorStepper> stepper_;
};

// max_wait is an hour: a test that hangs or times out here means the batcher waited for
// a client that could not come.
constexpr absl::Duration kHour = absl::Hours(1);

// The batcher counts a step after its clients' StepDone: wait for the count to settle.
int64_t SettledSteps(const StepBatcher& batcher, int64_t want) {
  for (int i = 0; i < 6000 && batcher.steps() < want; ++i) absl::SleepFor(absl::Milliseconds(10));
  return batcher.steps();
}

TEST_F(StepBatcherTest, LoneAttachedClientIsSteppedWithoutWaiting) {
  BatcherOptions o;
  o.max_wait = kHour;
  StepBatcher batcher(o, nullptr);
  batcher.Attach();
  auto c = std::make_shared<FakeClient>(stepper_.get());
  batcher.Submit(c);
  EXPECT_TRUE(c->WaitDone(absl::Seconds(60)));
  EXPECT_EQ(SettledSteps(batcher, 1), 1);
  batcher.Detach();
}

TEST_F(StepBatcherTest, WaitsForEveryAttachedClientThenStepsThemTogether) {
  BatcherOptions o;
  o.max_wait = kHour;
  StepBatcher batcher(o, nullptr);
  batcher.Attach();
  batcher.Attach();
  auto a = std::make_shared<FakeClient>(stepper_.get());
  auto b = std::make_shared<FakeClient>(stepper_.get());
  batcher.Submit(a);
  absl::SleepFor(absl::Milliseconds(50));
  EXPECT_FALSE(a->HasRun());  // waiting for b
  batcher.Submit(b);
  EXPECT_TRUE(a->WaitDone(absl::Seconds(60)));
  EXPECT_TRUE(b->WaitDone(absl::Seconds(60)));
  EXPECT_EQ(SettledSteps(batcher, 1), 1);
  EXPECT_EQ(batcher.max_batch_seen(), 2);
}

// A frame of the wrong width is that client's error, not a read past the batch's row; the
// other client of the same step is stepped as usual.
TEST_F(StepBatcherTest, AFrameOfTheWrongWidthFailsItsClientOnly) {
  StepBatcher batcher(BatcherOptions(), nullptr);
  auto bad = std::make_shared<FakeClient>(stepper_.get(), /*extra_values=*/3);
  auto good = std::make_shared<FakeClient>(stepper_.get());
  batcher.Submit(bad);
  batcher.Submit(good);
  ASSERT_TRUE(bad->WaitDone(absl::Seconds(60)));
  ASSERT_TRUE(good->WaitDone(absl::Seconds(60)));
  EXPECT_EQ(bad->status().code(), absl::StatusCode::kInternal);
  EXPECT_NE(bad->status().message().find("a frame of 48 values"), std::string::npos)
      << bad->status();
  EXPECT_TRUE(good->status().ok()) << good->status();
}

TEST_F(StepBatcherTest, DetachedClientIsNotWaitedFor) {
  BatcherOptions o;
  o.max_wait = kHour;
  StepBatcher batcher(o, nullptr);
  batcher.Attach();
  batcher.Attach();
  batcher.Detach();  // the second stream ended
  auto a = std::make_shared<FakeClient>(stepper_.get());
  batcher.Submit(a);
  EXPECT_TRUE(a->WaitDone(absl::Seconds(60)));
}

// An attached session that never submits holds a batch for max_wait, not longer: with 20 ms
// the step comes well within 2 s (a margin for a loaded machine); with 10 s it has not come
// after 500 ms, and comes as soon as the silent session detaches. Together: max_wait is what
// bounds the wait.
TEST_F(StepBatcherTest, WaitIsBoundedByMaxWait) {
  {
    BatcherOptions o;
    o.max_wait = absl::Milliseconds(20);
    StepBatcher batcher(o, nullptr);
    batcher.Attach();
    batcher.Attach();  // never submits
    auto a = std::make_shared<FakeClient>(stepper_.get());
    batcher.Submit(a);
    EXPECT_TRUE(a->WaitDone(absl::Seconds(2)));
  }
  BatcherOptions o;
  o.max_wait = absl::Seconds(10);
  StepBatcher batcher(o, nullptr);
  batcher.Attach();
  batcher.Attach();  // never submits
  auto a = std::make_shared<FakeClient>(stepper_.get());
  batcher.Submit(a);
  EXPECT_FALSE(a->WaitDone(absl::Milliseconds(500)));
  batcher.Detach();  // the silent one goes: nothing is left to wait for
  EXPECT_TRUE(a->WaitDone(absl::Seconds(2)));
}

TEST_F(StepBatcherTest, RealtimeWorkersRunUnderFifoOrSayWhyNot) {
  for (bool realtime : {false, true}) {
    BatcherOptions o;
    o.realtime = realtime;
    StepBatcher batcher(o, nullptr);
    auto c = std::make_shared<FakeClient>(stepper_.get());
    batcher.Submit(c);
    ASSERT_TRUE(c->WaitDone(absl::Seconds(60)));
    if (!realtime) {
      EXPECT_TRUE(batcher.priority_status().ok());
      EXPECT_EQ(c->policy(), SCHED_OTHER);
    } else if (batcher.priority_status().ok()) {
      EXPECT_EQ(c->policy(), SCHED_FIFO);
    } else {  // no privilege here: normal priority, and the reason names what is missing
      EXPECT_EQ(batcher.priority_status().code(), absl::StatusCode::kPermissionDenied);
      EXPECT_NE(batcher.priority_status().message().find("CAP_SYS_NICE"), std::string::npos);
      EXPECT_EQ(c->policy(), SCHED_OTHER);
    }
  }
}

}  // namespace
}  // namespace mixmatch::testing
