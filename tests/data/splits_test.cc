#include "model/data/splits.h"

#include <algorithm>
#include <set>

#include "gtest/gtest.h"
#include "model/data/sbu_reader.h"
#include "tests/data/test_paths.h"

namespace mixmatch {
namespace {

bool Involves(const MotionSequence& s, int subject) {
  return s.subject_a == subject || s.subject_b == subject;
}

void ExpectPartition(const Split& split, size_t n) {
  std::set<int> all;
  for (const auto* part : {&split.train, &split.validation, &split.test}) {
    for (int i : *part)
      EXPECT_TRUE(all.insert(i).second) << split.name << ": index " << i << " twice";
    EXPECT_TRUE(std::is_sorted(part->begin(), part->end()));
  }
  EXPECT_EQ(all.size(), n) << split.name;
}

class SplitsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    MIXMATCH_REQUIRE_SBU();
    SbuOptions opt;
    opt.classes = SbuPaperClasses();
    absl::StatusOr<SbuDataset> data = ReadSbuDataset(testing::SbuDir(), opt);
    ASSERT_TRUE(data.ok()) << data.status();
    seqs_ = std::move(data->sequences);
  }
  std::vector<MotionSequence> seqs_;
};

TEST_F(SplitsTest, LeaveOneSubjectOutIsDisjointAndSubjectClean) {
  std::vector<int> times_tested(seqs_.size(), 0);
  for (int k = 1; k <= kSbuSubjects; ++k) {
    absl::StatusOr<Split> split = LeaveOneSubjectOut(seqs_, k);
    ASSERT_TRUE(split.ok());
    ExpectPartition(*split, seqs_.size());
    const int val = k % kSbuSubjects + 1;
    EXPECT_FALSE(split->test.empty());
    EXPECT_FALSE(split->validation.empty());
    EXPECT_FALSE(split->train.empty());
    for (int i : split->test) {
      EXPECT_TRUE(Involves(seqs_[i], k));
      ++times_tested[i];
    }
    for (int i : split->validation) {
      EXPECT_TRUE(Involves(seqs_[i], val));
      EXPECT_FALSE(Involves(seqs_[i], k));
    }
    for (int i : split->train) {
      EXPECT_FALSE(Involves(seqs_[i], k));
      EXPECT_FALSE(Involves(seqs_[i], val));
    }
    // Without the carve-out, validation is empty and training takes it back.
    absl::StatusOr<Split> plain = LeaveOneSubjectOut(seqs_, k, -1);
    ASSERT_TRUE(plain.ok());
    EXPECT_TRUE(plain->validation.empty());
    EXPECT_EQ(plain->train.size(), split->train.size() + split->validation.size());
  }
  // A sequence is in the test fold of both of its subjects.
  for (int n : times_tested) EXPECT_EQ(n, 2);
  EXPECT_FALSE(LeaveOneSubjectOut(seqs_, 0).ok());
  EXPECT_FALSE(LeaveOneSubjectOut(seqs_, 8).ok());
  EXPECT_FALSE(LeaveOneSubjectOut(seqs_, 3, 3).ok());
}

TEST_F(SplitsTest, PairFoldsPartitionTheData) {
  std::vector<int> times_tested(seqs_.size(), 0);
  std::set<std::string> pairs;
  for (int k = 1; k <= 5; ++k) {
    absl::StatusOr<Split> split = SbuPairFold(seqs_, k);
    ASSERT_TRUE(split.ok());
    ExpectPartition(*split, seqs_.size());
    for (int i : split->test) ++times_tested[i];
    for (const std::string& p : SbuPairSet(k)) EXPECT_TRUE(pairs.insert(p).second) << p;
  }
  EXPECT_EQ(pairs.size(), 21u);
  for (int n : times_tested) EXPECT_EQ(n, 1);
  EXPECT_FALSE(SbuPairFold(seqs_, 6).ok());
}

// Role-swapped copies (SbuOptions::add_role_swapped) train beside their originals and are never
// validated or tested on: a copy of a validation or test sequence is in no part.
TEST_F(SplitsTest, RoleSwappedCopiesOnlyTrain) {
  SbuOptions opt;
  opt.classes = SbuPaperClasses();
  opt.add_role_swapped = true;
  absl::StatusOr<SbuDataset> data = ReadSbuDataset(testing::SbuDir(), opt);
  ASSERT_TRUE(data.ok()) << data.status();
  const std::vector<MotionSequence>& seqs = data->sequences;
  ASSERT_GT(seqs.size(), seqs_.size());
  auto check = [&](const Split& split) {
    std::set<std::string> training;
    for (int i : split.train) {
      if (!seqs[i].role_swapped) training.insert(seqs[i].id);
    }
    int copies = 0;
    for (int i : split.train) {
      if (!seqs[i].role_swapped) continue;
      ++copies;
      const std::string original = seqs[i].id.substr(0, seqs[i].id.size() - 8);  // "#swapped"
      EXPECT_EQ(training.count(original), 1u) << split.name << ": " << seqs[i].id;
    }
    EXPECT_GT(copies, 0) << split.name;
    for (const auto* part : {&split.validation, &split.test}) {
      for (int i : *part) EXPECT_FALSE(seqs[i].role_swapped) << split.name << ": " << seqs[i].id;
    }
    // The recorded sequences are split as without the copies.
    EXPECT_EQ(split.train.size() - copies + split.validation.size() + split.test.size(),
              seqs_.size())
        << split.name;
  };
  for (int k = 1; k <= kSbuSubjects; ++k) {
    absl::StatusOr<Split> split = LeaveOneSubjectOut(seqs, k);
    ASSERT_TRUE(split.ok());
    check(*split);
  }
  for (int k = 1; k <= 5; ++k) {
    absl::StatusOr<Split> split = SbuPairFold(seqs, k);
    ASSERT_TRUE(split.ok());
    check(*split);
  }
}

TEST_F(SplitsTest, Deterministic) {
  for (int k = 1; k <= kSbuSubjects; ++k) {
    EXPECT_EQ(LeaveOneSubjectOut(seqs_, k)->train, LeaveOneSubjectOut(seqs_, k)->train);
  }
}

}  // namespace
}  // namespace mixmatch
