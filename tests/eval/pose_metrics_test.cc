#include "model/eval/pose_metrics.h"

#include <cmath>
#include <vector>

#include "Eigen/SVD"
#include "gtest/gtest.h"
#include "model/data/normalize.h"
#include "model/data/sbu_reader.h"
#include "model/data/synthetic.h"
#include "model/gan/trainer.h"

namespace mixmatch::eval {
namespace {

TEST(SequenceAfdTest, SquaredDistanceOfTheWholePoseVectorPerFrame) {
  // Two frames of two joints. Frame 0 differs by (1,0,0) and (0,2,0): squared norm 5;
  // frame 1 by (0,0,0) and (0,0,3): 9. AFD = (5 + 9) / 2; MPJPE = (1 + 2 + 0 + 3) / 4.
  Frames truth = Frames::Zero(2, 6);
  Frames pred = truth;
  pred(0, 0) = 1;
  pred(0, 4) = 2;
  pred(1, 5) = 3;
  EXPECT_DOUBLE_EQ(SequenceAfd(pred, truth), 7.0);
  EXPECT_DOUBLE_EQ(SequenceMpjpe(pred, truth), 1.5);
  EXPECT_DOUBLE_EQ(SequenceAfd(truth, truth), 0.0);
  EXPECT_DOUBLE_EQ(SequenceAfd(Frames(0, 6), Frames(0, 6)), 0.0);
}

TEST(SequenceAfdTest, AgreesWithTheTrainersAfd) {
  // The trainer's AfdOfFollowers is the same definition; this pins the two together.
  SyntheticOptions o;
  o.sequences_per_class = 5;
  o.seed = 4;
  std::vector<MotionSequence> seqs = GenerateSyntheticInteractions(o);
  std::vector<int> idx;
  std::vector<Frames> pred, truth;
  std::vector<int> classes;
  for (int i = 0; i < static_cast<int>(seqs.size()); ++i) {
    idx.push_back(i);
    Frames f = seqs[i].follower_frames();
    f.array() += 0.01f * static_cast<float>(i % 3 + 1);
    pred.push_back(f);
    truth.push_back(seqs[i].follower_frames());
    classes.push_back(seqs[i].class_id);
  }
  gan::TrainConfig config;
  config.class_ids = {1, 2};
  const gan::Evaluation ref = gan::AfdOfFollowers(config, seqs, idx, pred);
  const PoseErrors e = ComputePoseErrors(pred, truth, {}, {});
  const ClassMeans m = MeanByClass(e.afd, classes, {1, 2});
  ASSERT_EQ(m.mean.size(), 2u);
  // Same sums in double, different order of accumulation only.
  EXPECT_NEAR(m.mean[0], ref.afd[0], 1e-12);
  EXPECT_NEAR(m.mean[1], ref.afd[1], 1e-12);
  EXPECT_NEAR(m.mean_of_classes, ref.mean_afd, 1e-12);
  EXPECT_TRUE(e.afd_m.empty());
}

TEST(MeanByClassTest, GroupsInTheGivenOrderAndIgnoresOtherClasses) {
  const std::vector<double> v = {1, 2, 3, 10, 100};
  const std::vector<int> c = {5, 3, 5, 3, 9};
  const ClassMeans m = MeanByClass(v, c, {3, 5, 7});
  EXPECT_DOUBLE_EQ(m.mean[0], 6.0);
  EXPECT_DOUBLE_EQ(m.mean[1], 2.0);
  EXPECT_TRUE(std::isnan(m.mean[2]));
  EXPECT_EQ(m.count, (std::vector<int>{2, 2, 0}));
  EXPECT_DOUBLE_EQ(m.mean_all, 4.0);         // (1 + 2 + 3 + 10) / 4; class 9 ignored
  EXPECT_DOUBLE_EQ(m.mean_of_classes, 4.0);  // (6 + 2) / 2
}

TEST(SbuNormalizedRawToMetresTest, UndoesTheRawNormalisation) {
  SyntheticOptions o;
  o.sequences_per_class = 2;
  const std::vector<MotionSequence> seqs = GenerateSyntheticInteractions(o);
  for (const MotionSequence& s : seqs) {
    MotionSequence raw = s;
    SbuMetresToRaw(&raw.persons[0]);
    SbuMetresToRaw(&raw.persons[1]);
    raw.units = Units::kSbuRaw;
    const NormalizedSequence n = Normalize(raw, NormalizationSpec{});
    const Frames back = SbuNormalizedRawToMetres(n.motion.follower_frames(), n.transforms);
    // float rounding through raw units (magnitudes ~1) and back: well below 0.1 mm.
    EXPECT_LT((back - s.follower_frames()).cwiseAbs().maxCoeff(), 1e-4f) << s.id;
    // MPJPE of the round trip in millimetres.
    EXPECT_LT(1000 * SequenceMpjpe(back, s.follower_frames()), 0.1);
  }
}

TEST(MetricToReferenceRawMapsTest, IsTheLinearPartOfThePapersFrame) {
  SyntheticOptions o;
  o.sequences_per_class = 1;
  const std::vector<MotionSequence> seqs = GenerateSyntheticInteractions(o);
  auto spec = SpecForSkeleton(*seqs[0].skeleton, Heading::kRobust);
  ASSERT_TRUE(spec.ok());
  for (const MotionSequence& s : seqs) {
    const NormalizedSequence model = Normalize(s, *spec);
    MotionSequence raw = s;
    ConvertSbuUnits(&raw, Units::kSbuRaw);
    const NormalizedSequence ref = Normalize(raw, NormalizationSpec{});
    const Frames maps = MetricToReferenceRawMaps(model.transforms, ref.transforms);
    ASSERT_EQ(maps.rows(), s.num_frames());
    const Frames& truth = model.motion.follower_frames();
    Frames pred = truth;
    for (Eigen::Index t = 0; t < pred.rows(); ++t) {
      for (Eigen::Index c = 0; c < pred.cols(); ++c) pred(t, c) += 0.05f * std::sin(7.0f * t + c);
    }
    const Frames a = MetricNormalizedToReferenceRaw(pred, model.transforms, ref.transforms);
    const Frames b = MetricNormalizedToReferenceRaw(truth, model.transforms, ref.transforms);
    double weighted = 0;
    for (Eigen::Index t = 0; t < pred.rows(); ++t) {
      const Eigen::Matrix3f m =
          Eigen::Map<const Eigen::Matrix<float, 3, 3, Eigen::RowMajor>>(maps.row(t).data());
      // A rotation, the raw units' axis scales, a rotation: the singular values are the scales.
      Eigen::JacobiSVD<Eigen::Matrix3f> svd(m);
      EXPECT_NEAR(svd.singularValues()(0), 1 / 1.28, 1e-4);
      EXPECT_NEAR(svd.singularValues()(1), 1 / 1.92, 1e-4);
      EXPECT_NEAR(svd.singularValues()(2), 1 / 2.56, 1e-4);
      for (Eigen::Index j = 0; j < pred.cols() / 3; ++j) {
        const Eigen::Vector3f e =
            (pred.row(t).segment<3>(3 * j) - truth.row(t).segment<3>(3 * j)).transpose();
        const Eigen::Vector3f d =
            (a.row(t).segment<3>(3 * j) - b.row(t).segment<3>(3 * j)).transpose();
        // float rounding of coordinates of magnitude ~1
        EXPECT_LT((m * e - d).cwiseAbs().maxCoeff(), 1e-5f) << s.id << " frame " << t;
        weighted += (m * e).squaredNorm();
      }
    }
    EXPECT_NEAR(SequenceAfd(a, b), weighted / pred.rows(), 1e-4 * weighted / pred.rows());
  }
}

}  // namespace
}  // namespace mixmatch::eval
