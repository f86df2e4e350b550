#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/gan/trainer.h"

#include <cmath>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "model/data/batch.h"
#include "model/data/normalize.h"
#include "model/data/synthetic.h"
#include "model/gan/generator_stepper.h"
#include "model/gan/losses.h"
#include "tests/gan/tiny_config.h"

namespace mixmatch::gan {
namespace {

std::vector<MotionSequence> SyntheticData(int per_class) {
  SyntheticOptions o;
  o.sequences_per_class = per_class;
  o.seed = 3;
  std::vector<MotionSequence> seqs;
  for (const MotionSequence& s : GenerateSyntheticInteractions(o)) {
    auto spec = SpecForSkeleton(*s.skeleton);
    EXPECT_TRUE(spec.ok());
    seqs.push_back(Normalize(s, *spec).motion);
  }
  return seqs;
}

using testing::TinyTrainConfig;

// Two trainers' checkpoints hold the same tensors, bit for bit, in the same order.
void ExpectSameTensors(const nn::Checkpoint& a, const nn::Checkpoint& b) {
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (size_t i = 0; i < a.tensors.size(); ++i) {
    EXPECT_EQ(a.tensors[i].first, b.tensors[i].first);
    EXPECT_TRUE(a.tensors[i].second == b.tensors[i].second) << a.tensors[i].first;
  }
}

std::vector<int> All(const std::vector<MotionSequence>& seqs) {
  std::vector<int> idx(seqs.size());
  std::iota(idx.begin(), idx.end(), 0);
  return idx;
}

TEST(TrainerTest, ConfigJsonRoundTripAndValidation) {
  TrainConfig c = TinyTrainConfig();
  c.optimizer = "adam";
  c.loss.use_bone = false;
  auto back = TrainConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson().Dump(), c.ToJson().Dump());
  EXPECT_TRUE(TrainConfig().Validate().ok());
  TrainConfig bad = c;
  bad.class_ids = {1, 2, 3};
  EXPECT_FALSE(bad.Validate().ok());
  auto partial = TrainConfig::FromJson(*Json::Parse(R"({"epochs": 7})"));
  ASSERT_TRUE(partial.ok());
  EXPECT_EQ(partial->epochs, 7);
  EXPECT_EQ(partial->batch_size, 16);
  EXPECT_FALSE(TrainConfig::FromJson(*Json::Parse(R"({"epoch": 7})")).ok());
}

// Found by fuzz/generator_config_fuzz: a number beyond the integer's range was converted to
// it (undefined behaviour; in practice a garbage value that could pass validation).
TEST(TrainerTest, ConfigJsonRejectsIntegersOutOfRange) {
  for (const char* text :
       {R"({"seed": 1e30})", R"({"seed": 18446744073709551616})", R"({"epochs": 1e10})",
        R"({"generator": {"stream_hidden": 4294967302}})",
        R"({"generator": {"parts": [[5, 4, 3], [6, 7, 8], [11, 10, 9], [12, 1.3e120, 14],)"
        R"( [0, 1, 2]]}})"}) {
    auto j = Json::Parse(text);
    ASSERT_TRUE(j.ok()) << text;
    EXPECT_FALSE(TrainConfig::FromJson(*j).ok()) << text;
  }
  auto max_seed = Json::Parse(R"({"seed": 18446744073709549568})");  // 2^64 - 2048, exact
  ASSERT_TRUE(max_seed.ok());
  auto c = TrainConfig::FromJson(*max_seed);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->seed, 18446744073709549568u);
}

TEST(TrainerTest, SeededTinyRunLowersTheLoss) {
  const auto seqs = SyntheticData(6);
  const TrainConfig c = TinyTrainConfig();
  auto trainer = Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const auto idx = All(seqs);
  auto before = EvaluateAfd(c, (*trainer)->generator(), seqs, idx);
  ASSERT_TRUE(before.ok()) << before.status();
  EpochStats first, last;
  for (int e = 0; e < 12; ++e) {
    auto st = (*trainer)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(st.ok()) << st.status();
    if (e == 0) first = *st;
    last = *st;
    EXPECT_TRUE(std::isfinite(st->g_loss) && std::isfinite(st->d_loss));
  }
  EXPECT_EQ(last.epoch, 12);
  EXPECT_EQ(last.sequences, static_cast<int>(seqs.size()));
  auto after = EvaluateAfd(c, (*trainer)->generator(), seqs, idx);
  ASSERT_TRUE(after.ok());
  // The reconstruction terms dominate early training; 12 epochs at lr 3e-3 cut them clearly
  // (observed: L1 475 -> 58, AFD 24.5 -> 0.52), so a factor 0.5 leaves a wide margin for
  // platform differences in rounding.
  EXPECT_LT(last.g_terms.l1, 0.5 * first.g_terms.l1);
  EXPECT_LT(after->mean_afd, 0.5 * before->mean_afd);
  EXPECT_GT(last.d_loss, 0);
}

TEST(TrainerTest, PaperLossFrameUsesTheMapsOfEverySequence) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig model = TinyTrainConfig();
  model.units = "metres";
  TrainConfig paper = model;
  paper.loss_frame = "paper";
  // Stored only when not the default; metres only.
  EXPECT_EQ(model.ToJson().find("loss_frame"), nullptr);
  auto back = TrainConfig::FromJson(paper.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->loss_frame, "paper");
  TrainConfig raw = paper;
  raw.units = "sbu_raw";
  EXPECT_FALSE(raw.Validate().ok());
  TrainConfig bad = model;
  bad.loss_frame = "camera";
  EXPECT_FALSE(bad.Validate().ok());

  std::vector<Frames> identity, scaled;
  for (const MotionSequence& s : seqs) {
    Frames id = Frames::Zero(s.num_frames(), 9);
    id.col(0).setOnes();
    id.col(4).setOnes();
    id.col(8).setOnes();
    identity.push_back(id);
    Frames sc = id;
    sc.col(8).setConstant(4);  // depth weighs 4x
    scaled.push_back(sc);
  }
  auto a = Trainer::Create(model), b = Trainer::Create(paper), c = Trainer::Create(paper);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_FALSE((*b)->TrainEpoch(seqs, idx).ok());             // paper needs the maps
  EXPECT_FALSE((*a)->TrainEpoch(seqs, idx, &identity).ok());  // model takes none
  std::vector<Frames> short_list(identity.begin(), identity.end() - 1);
  EXPECT_FALSE((*b)->TrainEpoch(seqs, idx, &short_list).ok());
  auto sa = (*a)->TrainEpoch(seqs, idx);
  auto sb = (*b)->TrainEpoch(seqs, idx, &identity);
  auto sc = (*c)->TrainEpoch(seqs, idx, &scaled);
  ASSERT_TRUE(sa.ok() && sb.ok() && sc.ok()) << sb.status() << sc.status();
  // Identity maps train exactly as the model frame; other maps change the L1 term and the step.
  EXPECT_EQ(sa->g_terms.l1, sb->g_terms.l1);
  EXPECT_EQ(sa->g_loss, sb->g_loss);
  EXPECT_GT(sc->g_terms.l1, sa->g_terms.l1);
  auto fa = GenerateFollowers(model, (*a)->generator(), seqs, idx);
  auto fb = GenerateFollowers(model, (*b)->generator(), seqs, idx);
  auto fc = GenerateFollowers(model, (*c)->generator(), seqs, idx);
  ASSERT_TRUE(fa.ok() && fb.ok() && fc.ok());
  double same = 0, moved = 0;
  for (size_t i = 0; i < fa->size(); ++i) {
    same += ((*fa)[i] - (*fb)[i]).cwiseAbs().sum();
    moved += ((*fa)[i] - (*fc)[i]).cwiseAbs().sum();
  }
  EXPECT_EQ(same, 0);
  EXPECT_GT(moved, 0);
}

TEST(TrainerTest, LearningRateHalvesEveryHalflife) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig constant = TinyTrainConfig();
  TrainConfig decayed = constant;
  decayed.lr_halflife_epochs = 2;
  EXPECT_EQ(constant.ToJson().find("lr_halflife_epochs"), nullptr);  // stored only when on
  auto back = TrainConfig::FromJson(decayed.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->lr_halflife_epochs, 2);
  TrainConfig bad = constant;
  bad.lr_halflife_epochs = -1;
  EXPECT_FALSE(bad.Validate().ok());
  EXPECT_EQ(LearningRateAt(constant, 7), constant.learning_rate);
  EXPECT_NEAR(LearningRateAt(decayed, 4), decayed.learning_rate / 4, 1e-12);

  auto a = Trainer::Create(constant), b = Trainer::Create(decayed);
  ASSERT_TRUE(a.ok() && b.ok());
  const double lr = constant.learning_rate;
  const double want[3] = {lr, lr / std::sqrt(2.0), lr / 2};
  std::vector<double> moved;
  for (int e = 0; e < 3; ++e) {
    auto sa = (*a)->TrainEpoch(seqs, idx);
    auto sb = (*b)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(sa.ok() && sb.ok());
    EXPECT_EQ(sa->learning_rate, lr);
    EXPECT_NEAR(sb->learning_rate, want[e], 1e-9) << e;
    auto fa = GenerateFollowers(constant, (*a)->generator(), seqs, idx);
    auto fb = GenerateFollowers(decayed, (*b)->generator(), seqs, idx);
    ASSERT_TRUE(fa.ok() && fb.ok());
    double d = 0;
    for (size_t i = 0; i < fa->size(); ++i) d += ((*fa)[i] - (*fb)[i]).cwiseAbs().sum();
    moved.push_back(d);
  }
  // Epoch 1 trains at the same rate (bit-identical); from epoch 2 on the runs part.
  EXPECT_EQ(moved[0], 0);
  EXPECT_GT(moved[1], 0);
  EXPECT_GT(moved[2], 0);
}

// origin: stored only when not the leader's root, read back, and only with the axis heading
// (the offset is the follower's start); the normalisation it selects carries it.
TEST(TrainerTest, OriginAtTheFollowersStartIsStoredAndChecked) {
  TrainConfig c = TinyTrainConfig();
  EXPECT_EQ(c.ToJson().find("origin"), nullptr);
  c.units = "metres";
  c.heading = "axis";
  c.origin = "follower_start";
  ASSERT_TRUE(c.Validate().ok()) << c.Validate();
  auto back = TrainConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->origin, "follower_start");
  auto spec = NormalizationFor(*back, Skeleton::Sbu15());
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_TRUE(spec->origin_at_follower_start);
  EXPECT_EQ(spec->heading, Heading::kAxis);
  TrainConfig robust = c;
  robust.heading = "robust";
  EXPECT_NE(robust.Validate().message().find("origin follower_start needs heading axis"),
            std::string::npos)
      << robust.Validate();
  TrainConfig other = c;
  other.origin = "hips";
  EXPECT_FALSE(other.Validate().ok());
  auto leader = NormalizationFor(TinyTrainConfig(), Skeleton::Sbu15());
  ASSERT_TRUE(leader.ok());
  EXPECT_FALSE(leader->origin_at_follower_start);
  EXPECT_EQ(leader->origin_lag_frames, 0);
  // origin_lag_frames: stored only when on, read back, carried by the normalisation, >= 0.
  EXPECT_EQ(c.ToJson().find("origin_lag_frames"), nullptr);
  TrainConfig lagged = c;
  lagged.origin_lag_frames = 30;
  auto lagged_back = TrainConfig::FromJson(lagged.ToJson());
  ASSERT_TRUE(lagged_back.ok()) << lagged_back.status();
  EXPECT_EQ(lagged_back->origin_lag_frames, 30);
  auto lagged_spec = NormalizationFor(*lagged_back, Skeleton::Sbu15());
  ASSERT_TRUE(lagged_spec.ok());
  EXPECT_EQ(lagged_spec->origin_lag_frames, 30);
  lagged.origin_lag_frames = -1;
  EXPECT_NE(lagged.Validate().message().find("origin_lag_frames"), std::string::npos);
}

// mix_weight: the generator also learns two-class labels against the discriminator's class
// head. Off, nothing changes (nothing stored, no term); on, the term is reported, drawn from the
// seed, and optimised: judged by the strongly mixed run's own discriminator (which never trains
// on mixes), its generator's mixes look more like both classes than a token weight's do.
TEST(TrainerTest, MixTermTeachesTwoClassLabels) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig off = TinyTrainConfig();
  EXPECT_EQ(off.ToJson().find("mix_weight"), nullptr);  // stored only when on
  TrainConfig token = off, strong = off;
  token.mix_weight = 1e-3;
  strong.mix_weight = 20;
  auto back = TrainConfig::FromJson(strong.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->mix_weight, 20);
  for (auto change : {+[](TrainConfig* c) { c->mix_weight = -1; },
                      +[](TrainConfig* c) { c->loss.use_discriminator = false; }}) {
    TrainConfig bad = strong;
    change(&bad);
    EXPECT_FALSE(bad.Validate().ok());
  }
  auto a = Trainer::Create(off), t = Trainer::Create(token), s = Trainer::Create(strong),
       s2 = Trainer::Create(strong);
  ASSERT_TRUE(a.ok() && t.ok() && s.ok() && s2.ok());
  for (int e = 0; e < 10; ++e) {
    auto sa = (*a)->TrainEpoch(seqs, idx);
    auto st = (*t)->TrainEpoch(seqs, idx);
    auto ss = (*s)->TrainEpoch(seqs, idx);
    auto ss2 = (*s2)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(sa.ok() && st.ok() && ss.ok() && ss2.ok());
    EXPECT_EQ(sa->g_terms.mix, 0);
    EXPECT_GT(st->g_terms.mix, 0);
    EXPECT_EQ(ss->g_terms.mix, ss2->g_terms.mix);  // the draws come from the seed
  }
  // Every leader with the label of both classes, judged by the strong run's discriminator.
  const Batch batch = MakeBatch(seqs, idx);
  const Mat both = Mat::Ones(batch.batch_size, 2);
  const Mat half = Mat::Constant(batch.batch_size, 2, 0.5f);
  auto mix_loss = [&](const GeneratorParams<float>& g) {
    Mat out;
    GeneratorCache<float> cache;
    EXPECT_TRUE(
        GeneratorForward(strong.generator, g, batch.leader, both, batch.lengths, &out, &cache)
            .ok());
    auto l = GeneratorClassLoss<float>(strong.discriminator, (*s)->discriminator(), out,
                                       batch.lengths, half, 1.0f, nullptr);
    EXPECT_TRUE(l.ok());
    return l.ok() ? *l : 0.0;
  };
  const double strong_loss = mix_loss((*s)->generator()), token_loss = mix_loss((*t)->generator());
  EXPECT_LT(strong_loss, token_loss);
  auto fa = GenerateFollowers(off, (*a)->generator(), seqs, idx);
  auto fs = GenerateFollowers(strong, (*s)->generator(), seqs, idx);
  auto fs2 = GenerateFollowers(strong, (*s2)->generator(), seqs, idx);
  ASSERT_TRUE(fa.ok() && fs.ok() && fs2.ok());
  EXPECT_NE((*fa)[0], (*fs)[0]);
  EXPECT_EQ((*fs)[0], (*fs2)[0]);
}

// mix_teacher "classifier": the mix term reads a second network trained on the real followers
// alone. Stored only when set and checked; it learns the real classes (its loss falls), it is
// not the discriminator, the mix term's value changes with the teacher, and a checkpoint
// carries it so that a resumed run continues bit for bit.
TEST(TrainerTest, ClassifierTeacherLearnsTheRealClassesAndResumes) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig d = TinyTrainConfig();
  d.mix_weight = 20;
  EXPECT_EQ(d.ToJson().find("mix_teacher"), nullptr);
  TrainConfig c = d;
  c.mix_teacher = "classifier";
  auto back = TrainConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->mix_teacher, "classifier");
  TrainConfig unknown = c, no_mix = c;
  unknown.mix_teacher = "recognizer";
  no_mix.mix_weight = 0;
  EXPECT_NE(unknown.Validate().message().find("mix_teacher must be"), std::string::npos);
  EXPECT_NE(no_mix.Validate().message().find("needs mix_weight"), std::string::npos);

  auto td = Trainer::Create(d), tc = Trainer::Create(c);
  ASSERT_TRUE(td.ok() && tc.ok());
  EXPECT_FALSE((*td)->teacher_on());
  EXPECT_TRUE((*tc)->teacher_on());
  EXPECT_EQ(&(*td)->mix_teacher(), &(*td)->discriminator());
  EXPECT_NE(&(*tc)->mix_teacher(), &(*tc)->discriminator());
  std::vector<double> teacher_loss;
  for (int e = 0; e < 8; ++e) {
    auto sd = (*td)->TrainEpoch(seqs, idx);
    auto sc = (*tc)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(sd.ok() && sc.ok());
    EXPECT_EQ(sd->teacher_loss, 0);
    EXPECT_GT(sc->teacher_loss, 0);
    if (e == 0) EXPECT_EQ(sd->d_loss, sc->d_loss);  // G and D start as without the teacher
    if (e == 0) EXPECT_NE(sd->g_terms.mix, sc->g_terms.mix);
    teacher_loss.push_back(sc->teacher_loss);
  }
  EXPECT_LT(teacher_loss.back(), 0.5 * teacher_loss.front());

  // The teacher through a checkpoint (F32, as the tool writes it), then two more epochs.
  const nn::Checkpoint plain = (*td)->ToCheckpoint();
  for (const auto& [name, m] : plain.tensors) EXPECT_NE(name.rfind("teacher/", 0), 0u) << name;
  auto bytes = nn::EncodeSafetensors((*tc)->ToCheckpoint(), nn::DType::kF32);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto ckpt = nn::DecodeSafetensors(*bytes);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  EXPECT_NE(ckpt->Find("teacher/d/head/w"), nullptr);
  auto r = Trainer::Create(c);
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE((*r)->Restore(*ckpt).ok()) << (*r)->Restore(*ckpt);
  auto wrong = Trainer::Create(c);
  ASSERT_TRUE(wrong.ok());
  EXPECT_FALSE((*wrong)->Restore(plain).ok());  // a checkpoint without the teacher
  for (int e = 0; e < 2; ++e) {
    auto sc = (*tc)->TrainEpoch(seqs, idx);
    auto sr = (*r)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(sc.ok() && sr.ok());
    EXPECT_EQ(sc->teacher_loss, sr->teacher_loss);
    EXPECT_EQ(sc->g_loss, sr->g_loss);
  }
  ExpectSameTensors((*tc)->ToCheckpoint(), (*r)->ToCheckpoint());
}

TEST(TrainerTest, AblationsWithoutDiscriminatorTrain) {
  const auto seqs = SyntheticData(4);
  TrainConfig c = TinyTrainConfig();
  c.loss.use_discriminator = false;
  c.generator.stream_dense = false;
  c.generator.label = LabelPlacement::kWholeBody;
  c.optimizer = "adam";
  auto trainer = Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  auto st = (*trainer)->TrainEpoch(seqs, All(seqs));
  ASSERT_TRUE(st.ok()) << st.status();
  EXPECT_EQ(st->d_loss, 0);
  EXPECT_EQ(st->g_terms.adv, 0);
}

// Men et al. 2022 as the paper compares it: no label input, D with the binary real/fake head.
TEST(TrainerTest, MenEtAlBaselineTrains) {
  const auto seqs = SyntheticData(4);
  TrainConfig c = TinyTrainConfig();
  c.generator.label = LabelPlacement::kNone;
  c.discriminator.binary_head = true;
  auto back = TrainConfig::FromJson(c.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->discriminator.binary_head);
  auto trainer = Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  for (int threads : {1, 2}) {
    c.threads = threads;
    auto t = Trainer::Create(c);
    ASSERT_TRUE(t.ok());
    double first = 0, last = 0;
    for (int e = 0; e < 4; ++e) {
      auto st = (*t)->TrainEpoch(seqs, All(seqs));
      ASSERT_TRUE(st.ok()) << st.status();
      EXPECT_GT(st->d_loss, 0);
      (e == 0 ? first : last) = st->g_terms.l1;
    }
    EXPECT_LT(last, first) << "threads " << threads;
  }
  // Its checkpoint carries the binary head.
  const nn::Checkpoint ckpt = (*trainer)->ToCheckpoint();
  bool found = false;
  for (const auto& [name, m] : ckpt.tensors) found |= name == "d/binary/w";
  EXPECT_TRUE(found);
}

TEST(TrainerTest, OnlineVariantTrainsAndStreams) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig c = TinyTrainConfig();
  c.generator.causal = true;
  c.generator.stream_hidden = 8;
  c.generator.window = 4;
  c.generator.lookahead = 1;
  c.generator.init_decoder_from_encoder = false;
  auto trainer = Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  double first = 0, last = 0;
  for (int e = 0; e < 6; ++e) {
    auto st = (*trainer)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(st.ok()) << st.status();
    (e == 0 ? first : last) = st->g_terms.l1;
  }
  EXPECT_LT(last, first);
  // The trained model streams frame by frame to the same output as the batched generator.
  auto stepper = GeneratorStepper::Create(c.generator, (*trainer)->generator());
  ASSERT_TRUE(stepper.ok()) << stepper.status();
  auto batched = GenerateFollowers(c, (*trainer)->generator(), seqs, {0});
  ASSERT_TRUE(batched.ok());
  Mat label = Mat::Zero(1, 2);
  label(0, c.LabelIndex(seqs[0].class_id)) = 1;
  GeneratorState state = stepper->InitialState(label);
  GeneratorScratch scratch;
  const Frames& leader = seqs[0].leader_frames();
  std::vector<Mat> frames;
  Mat f;
  for (int t = 0; t < leader.rows(); ++t) {
    auto ready = stepper->Push(absl::MakeConstSpan(leader.row(t).data(), leader.cols()), &state,
                               &scratch, &f);
    ASSERT_TRUE(ready.ok());
    if (*ready) frames.push_back(f);
  }
  while (*stepper->Flush(&state, &scratch, &f)) frames.push_back(f);
  ASSERT_EQ(static_cast<int>(frames.size()), leader.rows());
  for (int t = 0; t < leader.rows(); ++t) {
    // Float rounding of different GEMM shapes over O(1) poses, far below 1e-4.
    EXPECT_LT((frames[t] - (*batched)[0].row(t)).cwiseAbs().maxCoeff(), 1e-4) << t;
  }
}

// FollowerBones: an exact-bones generator gives every follower the model's typical skeleton by
// default, and with kRecorded each sequence's own follower's mean bone lengths (as in training).
TEST(TrainerTest, GeneratedFollowersTakeTheRestOrTheRecordedBones) {
  const auto seqs = SyntheticData(3);
  const auto idx = All(seqs);
  TrainConfig c = TinyTrainConfig();
  const std::vector<int>& parents = seqs[0].skeleton->parents();
  c.generator.bone_parents = parents;
  c.generator.rest_bones = TypicalFollowerBones(seqs, idx, parents);
  for (float& b : c.generator.rest_bones) b *= 1.25f;  // unlike every recorded follower
  auto trainer = Trainer::Create(c);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  auto rest = GenerateFollowers(c, (*trainer)->generator(), seqs, idx);
  auto recorded =
      GenerateFollowers(c, (*trainer)->generator(), seqs, idx, nullptr, FollowerBones::kRecorded);
  ASSERT_TRUE(rest.ok()) << rest.status();
  ASSERT_TRUE(recorded.ok()) << recorded.status();
  int checked = 0;
  for (size_t i = 0; i < idx.size(); ++i) {
    const std::vector<float> own = MeanBoneLengths(seqs[idx[i]].follower_frames(), parents);
    const std::vector<float> got_rest = MeanBoneLengths((*rest)[i], parents);
    const std::vector<float> got_own = MeanBoneLengths((*recorded)[i], parents);
    for (size_t j = 0; j < parents.size(); ++j) {
      if (parents[j] < 0) continue;
      EXPECT_NEAR(got_rest[j], c.generator.rest_bones[j], 1e-4) << i << " " << j;
      EXPECT_NEAR(got_own[j], own[j], 1e-4) << i << " " << j;
      EXPECT_GT(std::abs(got_own[j] - got_rest[j]), 1e-3) << i << " " << j;
      ++checked;
    }
  }
  EXPECT_GT(checked, 0);
}

TEST(TrainerTest, ResumeIsBitIdentical) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  const TrainConfig c = TinyTrainConfig();
  auto a = Trainer::Create(c);
  ASSERT_TRUE(a.ok());
  for (int e = 0; e < 2; ++e) ASSERT_TRUE((*a)->TrainEpoch(seqs, idx).ok());
  // Through the file format (F32), as the tool does.
  auto bytes = nn::EncodeSafetensors((*a)->ToCheckpoint(), nn::DType::kF32);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto ckpt = nn::DecodeSafetensors(*bytes);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  auto b = Trainer::Create(c);
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE((*b)->Restore(*ckpt).ok()) << (*b)->Restore(*ckpt);
  EXPECT_EQ((*b)->epoch(), 2);
  auto sa = (*a)->TrainEpoch(seqs, idx);
  auto sb = (*b)->TrainEpoch(seqs, idx);
  ASSERT_TRUE(sa.ok() && sb.ok());
  EXPECT_EQ(sa->g_loss, sb->g_loss);
  EXPECT_EQ(sa->d_loss, sb->d_loss);
  ExpectSameTensors((*a)->ToCheckpoint(), (*b)->ToCheckpoint());
}

// The weight average: the trained weights are the same with and without it (it only reads
// them), the reported generator is the average, a checkpoint carries both (serving's tensors
// are the average) and a resumed run continues both bit for bit.
TEST(TrainerTest, WeightAverageFollowsTheTrainedWeightsAndResumes) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig plain = TinyTrainConfig();
  plain.batch_size = 64;  // every sequence in one batch: one generator step per epoch
  TrainConfig c = plain;
  c.ema_decay = 0.9;
  auto p = Trainer::Create(plain);
  auto a = Trainer::Create(c);
  ASSERT_TRUE(p.ok() && a.ok());
  const nn::Checkpoint initial = (*a)->ToCheckpoint();  // before any step: average = weights
  ASSERT_TRUE((*p)->TrainEpoch(seqs, idx).ok());
  ASSERT_TRUE((*a)->TrainEpoch(seqs, idx).ok());
  auto tensors = [&](const GeneratorParams<float>& g) {
    return const_cast<GeneratorParams<float>&>(g).Tensors(c.generator);  // read only
  };
  const auto without = tensors((*p)->generator());
  const auto trained = tensors((*a)->trained_generator());
  const auto average = tensors((*a)->generator());
  ASSERT_EQ(trained.size(), without.size());
  for (size_t i = 0; i < trained.size(); ++i) {
    // Training is unchanged by the average, which reads the weights only.
    EXPECT_TRUE(*trained[i].tensor == *without[i].tensor) << trained[i].name;
    // One step: average = 0.9 w0 + 0.1 w1, the same float expression as the trainer's.
    const nn::Mat& w0 = *initial.Find(trained[i].name);
    const nn::Mat expect = 0.9f * w0 + (1.0f - 0.9f) * *trained[i].tensor;
    EXPECT_TRUE(*average[i].tensor == expect) << trained[i].name;
  }
  EXPECT_FALSE(*average[0].tensor == *trained[0].tensor);
  // The checkpoint: the average under the generator's names, the trained weights under train/.
  const nn::Checkpoint ck = (*a)->ToCheckpoint();
  for (size_t i = 0; i < trained.size(); ++i) {
    ASSERT_NE(ck.Find(trained[i].name), nullptr);
    EXPECT_TRUE(*ck.Find(trained[i].name) == *average[i].tensor) << trained[i].name;
    ASSERT_NE(ck.Find("train/" + trained[i].name), nullptr);
    EXPECT_TRUE(*ck.Find("train/" + trained[i].name) == *trained[i].tensor) << trained[i].name;
  }
  auto bytes = nn::EncodeSafetensors(ck, nn::DType::kF32);
  ASSERT_TRUE(bytes.ok());
  auto decoded = nn::DecodeSafetensors(*bytes);
  ASSERT_TRUE(decoded.ok());
  auto b = Trainer::Create(c);
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE((*b)->Restore(*decoded).ok());
  ASSERT_TRUE((*a)->TrainEpoch(seqs, idx).ok());
  ASSERT_TRUE((*b)->TrainEpoch(seqs, idx).ok());
  ExpectSameTensors((*a)->ToCheckpoint(), (*b)->ToCheckpoint());
  // ema_decay outside [0, 1) is rejected.
  c.ema_decay = 1;
  EXPECT_FALSE(c.Validate().ok());
  c.ema_decay = -0.1;
  EXPECT_FALSE(c.Validate().ok());
}

TEST(TrainerTest, EarlyStoppingTracksTheBestValidationAndRoundTrips) {
  EarlyStopping e;
  EXPECT_FALSE(e.Converged(2));
  EXPECT_TRUE(e.Update(5, 1.0));
  EXPECT_TRUE(e.Update(10, 0.9));
  EXPECT_FALSE(e.Update(15, 0.95));
  EXPECT_FALSE(e.Update(20, 0.9));  // equal is no improvement
  EXPECT_EQ(e.best_epoch, 10);
  EXPECT_EQ(e.best_afd, 0.9);
  EXPECT_EQ(e.stale, 2);
  EXPECT_TRUE(e.Converged(2));
  EXPECT_FALSE(e.Converged(3));
  EXPECT_FALSE(e.Converged(0));  // 0 = off
  std::map<std::string, std::string> meta;
  e.ToMetadata(&meta);
  auto back = EarlyStopping::FromMetadata(meta);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->best_epoch, 10);
  EXPECT_EQ(back->best_afd, 0.9);
  EXPECT_EQ(back->stale, 2);
  // The initial state (infinite best) round-trips; no keys = initial state; bad keys fail.
  meta.clear();
  EarlyStopping().ToMetadata(&meta);
  back = EarlyStopping::FromMetadata(meta);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isinf(back->best_afd));
  EXPECT_TRUE(EarlyStopping::FromMetadata({}).ok());
  meta["early_stopping.stale"] = "x";
  EXPECT_FALSE(EarlyStopping::FromMetadata(meta).ok());
  meta.erase("early_stopping.stale");
  EXPECT_FALSE(EarlyStopping::FromMetadata(meta).ok());
  // patience needs validation.
  TrainConfig c = TinyTrainConfig();
  c.patience = 3;
  c.validate_every = 0;
  EXPECT_FALSE(c.Validate().ok());
  c.validate_every = 2;
  EXPECT_TRUE(c.Validate().ok());
  auto j = TrainConfig::FromJson(c.ToJson());
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->patience, 3);
}

TEST(TrainerTest, TwoThreadsAreDeterministicAndMatchOneThread) {
  const auto seqs = SyntheticData(4);
  const auto idx = All(seqs);
  TrainConfig c1 = TinyTrainConfig();
  TrainConfig c2 = c1;
  c2.threads = 2;
  auto one = Trainer::Create(c1);
  auto a = Trainer::Create(c2);
  auto b = Trainer::Create(c2);
  ASSERT_TRUE(one.ok() && a.ok() && b.ok());
  for (int e = 0; e < 3; ++e) {
    auto s1 = (*one)->TrainEpoch(seqs, idx);
    auto sa = (*a)->TrainEpoch(seqs, idx);
    auto sb = (*b)->TrainEpoch(seqs, idx);
    ASSERT_TRUE(s1.ok() && sa.ok() && sb.ok());
    // Same seed and thread count: bit-identical, whatever the scheduling.
    EXPECT_EQ(sa->g_loss, sb->g_loss);
    EXPECT_EQ(sa->d_loss, sb->d_loss);
    // One thread sums the D gradients in another order: the same training up to float
    // rounding, which three epochs of RMSprop amplify to far below 1e-3 relative.
    EXPECT_NEAR(sa->g_loss, s1->g_loss, 1e-3 * std::abs(s1->g_loss));
    EXPECT_NEAR(sa->d_loss, s1->d_loss, 1e-3 * std::abs(s1->d_loss));
    EXPECT_GT(
        sa->g_forward_seconds + sa->d_step_seconds + sa->g_adv_seconds + sa->g_backward_seconds, 0);
  }
  EXPECT_TRUE((*a)->generator().out.w == (*b)->generator().out.w);
  TrainConfig bad = c1;
  bad.threads = 3;
  EXPECT_FALSE(bad.Validate().ok());
}

}  // namespace
}  // namespace mixmatch::gan
