#include "model/eval/recognizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "model/data/batch.h"
#include "model/nn/loss.h"
#include "model/nn/params.h"
#include "model/util/json_fields.h"

namespace mixmatch::eval {
namespace {

using nn::Mat;

constexpr char kFeatureLayer[] =
    "tanh(Dense(F)) of the masked time-mean of a BiLSTM over the standardised follower";

struct Cache {
  int T = 0, B = 0;
  std::vector<int> lengths;  // (B)
  Mat x;                     // (T*B, C) standardised input
  nn::BiLstmCache<float> bi;
  Mat y;       // (T*B, 2H)
  Mat pooled;  // (B, 2H)
  Mat f;       // (B, F)
  Mat logits;  // (B, N)
};

// x (T*B, C) standardised, zero on padding -> cache->logits (B, N).
absl::Status Forward(const RecognizerParams& p, Mat x, const std::vector<int>& lengths, Cache* c) {
  c->B = static_cast<int>(lengths.size());
  c->T = c->B > 0 ? static_cast<int>(x.rows()) / c->B : 0;
  c->lengths = lengths;
  c->x = std::move(x);
  if (auto s = nn::BiLstmForward(p.bilstm, c->x, lengths, &c->y, &c->bi); !s.ok()) return s;
  c->pooled = Mat::Zero(c->B, c->y.cols());
  for (int b = 0; b < c->B; ++b) {
    for (int t = 0; t < lengths[b]; ++t) c->pooled.row(b) += c->y.row(t * c->B + b);
    if (lengths[b] > 0) c->pooled.row(b) /= static_cast<float>(lengths[b]);
  }
  if (auto s = nn::DenseForward(p.feature, c->pooled, &c->f); !s.ok()) return s;
  nn::ActivationForward(nn::Activation::kTanh, c->f, &c->f);
  return nn::DenseForward(p.head, c->f, &c->logits);
}

void Backward(const RecognizerParams& p, const Cache& c, const Mat& d_logits, RecognizerParams* g) {
  Mat df, dz, dpooled;
  nn::DenseBackward(p.head, c.f, d_logits, &g->head, &df);
  nn::ActivationBackward(nn::Activation::kTanh, c.f, df, &dz);
  nn::DenseBackward(p.feature, c.pooled, dz, &g->feature, &dpooled);
  Mat dy = Mat::Zero(c.y.rows(), c.y.cols());
  for (int b = 0; b < c.B; ++b) {
    if (c.lengths[b] == 0) continue;
    const float inv = 1.0f / static_cast<float>(c.lengths[b]);
    for (int t = 0; t < c.lengths[b]; ++t) dy.row(t * c.B + b) = dpooled.row(b) * inv;
  }
  nn::BiLstmBackward<float>(p.bilstm, c.x, c.bi, dy, nullptr, nullptr, nullptr, nullptr, &g->bilstm,
                            nullptr);
}

// Turns each sequence k of a time-major batch (row t * B + k) about the vertical axis and
// scales it, with one draw per sequence (RecognizerConfig::augment_*).
void Augment(const RecognizerConfig& c, int batch_size, nn::Rng* rng, Mat* x) {
  constexpr double kPi = 3.14159265358979323846;
  const int joints = static_cast<int>(x->cols() / 3);
  for (int k = 0; k < batch_size; ++k) {
    const double yaw = rng->Uniform(-c.augment_yaw_degrees, c.augment_yaw_degrees) * kPi / 180;
    const double scale = rng->Uniform(1 - c.augment_scale, 1 + c.augment_scale);
    const float cs = static_cast<float>(scale * std::cos(yaw));
    const float sn = static_cast<float>(scale * std::sin(yaw));
    const float sc = static_cast<float>(scale);
    for (int row = k; row < x->rows(); row += batch_size) {
      for (int j = 0; j < joints; ++j) {
        float* p = x->row(row).data() + 3 * j;
        const float px = p[0], pz = p[2];
        p[0] = cs * px + sn * pz;
        p[1] = sc * p[1];
        p[2] = -sn * px + cs * pz;
      }
    }
  }
}

// A time-major batch of poses (T*B, 3J) -> (T*B, 6J): each valid row followed by its step from
// the row of the frame before (zero at frame 0); padded rows stay zero.
Mat AppendVelocity(const Mat& x, const std::vector<int>& lengths) {
  const int B = static_cast<int>(lengths.size());
  const int C = static_cast<int>(x.cols());
  Mat out = Mat::Zero(x.rows(), 2 * C);
  for (int b = 0; b < B; ++b) {
    for (int t = 0; t < lengths[b]; ++t) {
      out.row(t * B + b).head(C) = x.row(t * B + b);
      if (t > 0) out.row(t * B + b).tail(C) = x.row(t * B + b) - x.row((t - 1) * B + b);
    }
  }
  return out;
}

// The network's input of a time-major batch of poses (before standardisation).
Mat InputOf(const RecognizerConfig& c, Mat poses, const std::vector<int>& lengths) {
  return c.velocity ? AppendVelocity(poses, lengths) : poses;
}

// Standardises the valid rows of a time-major batch in place; padded rows stay zero.
void Standardise(const Mat& mean, const Mat& std, const std::vector<int>& lengths, Mat* x) {
  const int B = static_cast<int>(lengths.size());
  for (int b = 0; b < B; ++b) {
    for (int t = 0; t < lengths[b]; ++t) {
      x->row(t * B + b) = (x->row(t * B + b) - mean).cwiseQuotient(std);
    }
  }
}

Mat OneHot(const RecognizerConfig& c, const std::vector<int>& class_ids) {
  Mat t = Mat::Zero(static_cast<int>(class_ids.size()), c.num_classes());
  for (size_t b = 0; b < class_ids.size(); ++b) t(b, c.LabelIndex(class_ids[b])) = 1;
  return t;
}

absl::Status RegisterAll(RecognizerParams* p, RecognizerParams* g, nn::ParamRegistry* reg) {
  auto ps = p->Tensors();
  auto gs = g->Tensors();
  for (size_t i = 0; i < ps.size(); ++i) {
    if (auto s = reg->Add(ps[i].name, ps[i].tensor, gs[i].tensor); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

int RecognizerConfig::LabelIndex(int class_id) const {
  for (size_t k = 0; k < class_ids.size(); ++k) {
    if (class_ids[k] == class_id) return static_cast<int>(k);
  }
  return -1;
}

absl::Status RecognizerConfig::Validate() const {
  auto bad = [](const char* what) {
    return absl::InvalidArgumentError(absl::StrCat("recognizer.", what));
  };
  if (num_joints < 1) return bad("num_joints must be positive");
  if (class_ids.size() < 2) return bad("class_ids needs at least 2 classes");
  for (size_t k = 0; k < class_ids.size(); ++k) {
    if (LabelIndex(class_ids[k]) != static_cast<int>(k)) return bad("class_ids has duplicates");
  }
  if (hidden < 1) return bad("hidden must be positive");
  if (feature_dim < 1) return bad("feature_dim must be positive");
  if (epochs < 0) return bad("epochs must be non-negative");
  if (batch_size < 1) return bad("batch_size must be positive");
  if (!(learning_rate > 0)) return bad("learning_rate must be positive");
  if (!(clip_norm >= 0)) return bad("clip_norm must be non-negative");
  if (!(augment_yaw_degrees >= 0 && augment_yaw_degrees <= 180)) {
    return bad("augment_yaw_degrees must be in [0, 180]");
  }
  if (!(augment_scale >= 0 && augment_scale < 1)) return bad("augment_scale must be in [0, 1)");
  return absl::OkStatus();
}

namespace {

template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Int("num_joints", &c.num_joints);
  f.Ints("class_ids", &c.class_ids);
  f.Int("hidden", &c.hidden);
  f.Int("feature_dim", &c.feature_dim);
  f.Int("epochs", &c.epochs);
  f.Int("batch_size", &c.batch_size);
  f.Number("learning_rate", &c.learning_rate);
  f.Number("clip_norm", &c.clip_norm);
  f.Uint64("seed", &c.seed);
  f.Number("augment_yaw_degrees", &c.augment_yaw_degrees);
  f.Number("augment_scale", &c.augment_scale);
  f.Bool("velocity", &c.velocity);
}

}  // namespace

Json RecognizerConfig::ToJson() const {
  JsonWriter w;
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<RecognizerConfig> RecognizerConfig::FromJson(const Json& j) {
  RecognizerConfig c;
  JsonFields f(j, "recognizer");
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

RecognizerParams RecognizerParams::Zeros(const RecognizerConfig& c) {
  RecognizerParams p;
  p.bilstm = nn::BiLstmParams<float>::Zeros(c.input_channels(), c.hidden);
  p.feature = nn::DenseParams<float>::Zeros(2 * c.hidden, c.feature_dim);
  p.head = nn::DenseParams<float>::Zeros(c.feature_dim, c.num_classes());
  return p;
}

RecognizerParams RecognizerParams::Init(const RecognizerConfig& c, nn::Rng* rng) {
  RecognizerParams p;
  p.bilstm = nn::BiLstmParams<float>::Init(c.input_channels(), c.hidden, rng);
  p.feature = nn::DenseParams<float>::Init(2 * c.hidden, c.feature_dim, rng);
  p.head = nn::DenseParams<float>::Init(c.feature_dim, c.num_classes(), rng);
  return p;
}

std::vector<nn::NamedTensor<float>> RecognizerParams::Tensors() {
  std::vector<nn::NamedTensor<float>> out;
  for (auto& t : bilstm.Tensors()) out.push_back({"r/bilstm/" + t.name, t.tensor});
  for (auto& t : feature.Tensors()) out.push_back({"r/feature/" + t.name, t.tensor});
  for (auto& t : head.Tensors()) out.push_back({"r/head/" + t.name, t.tensor});
  return out;
}

absl::StatusOr<Recognizer> Recognizer::Train(const RecognizerConfig& config,
                                             const std::vector<MotionSequence>& seqs,
                                             const std::vector<int>& indices,
                                             RecognizerTrainStats* stats) {
  if (auto s = config.Validate(); !s.ok()) return s;
  const auto start = std::chrono::steady_clock::now();
  const int C = config.input_channels();
  std::vector<int> use;
  for (int i : indices) {
    if (config.LabelIndex(seqs[i].class_id) < 0 || seqs[i].num_frames() == 0) continue;
    if (seqs[i].num_joints() != config.num_joints) {
      return absl::InvalidArgumentError(absl::StrCat("recognizer: ", seqs[i].id, " has ",
                                                     seqs[i].num_joints(), " joints, expected ",
                                                     config.num_joints));
    }
    use.push_back(i);
  }
  if (use.empty()) return absl::InvalidArgumentError("recognizer: no training sequences");

  Recognizer r;
  r.config_ = config;
  // Input standardisation over every training frame (double accumulation).
  Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(C), sum2 = Eigen::RowVectorXd::Zero(C);
  int64_t frames = 0;
  for (int i : use) {
    const Frames& poses = seqs[i].follower_frames();
    const Mat f = InputOf(config, poses, {static_cast<int>(poses.rows())});
    for (int t = 0; t < f.rows(); ++t) {
      const Eigen::RowVectorXd row = f.row(t).cast<double>();
      sum += row;
      sum2 += row.cwiseProduct(row);
    }
    frames += f.rows();
  }
  const Eigen::RowVectorXd mean = sum / static_cast<double>(frames);
  const Eigen::RowVectorXd var =
      (sum2 / static_cast<double>(frames) - mean.cwiseProduct(mean)).cwiseMax(0.0);
  r.input_mean_ = mean.cast<float>();
  r.input_std_ = var.cwiseSqrt().cwiseMax(1e-6).cast<float>();

  nn::Rng rng(config.seed);
  r.params_ = RecognizerParams::Init(config, &rng);
  RecognizerParams grads = RecognizerParams::Zeros(config);
  nn::ParamRegistry reg;
  if (auto s = RegisterAll(&r.params_, &grads, &reg); !s.ok()) return s;
  nn::AdamOptions ao;
  ao.learning_rate = config.learning_rate;
  nn::Adam opt(ao);
  const bool augment = config.augment_yaw_degrees > 0 || config.augment_scale > 0;
  for (int epoch = 0; epoch < config.epochs; ++epoch) {
    double loss_sum = 0;
    const auto batches = BucketByLength(seqs, use, config.batch_size, config.seed + epoch);
    nn::Rng aug_rng(config.seed + 1000003 * static_cast<uint64_t>(epoch + 1));
    for (const auto& idx : batches) {
      Batch batch = MakeBatch(seqs, idx);
      if (augment) Augment(config, batch.batch_size, &aug_rng, &batch.follower);
      Mat x = InputOf(config, std::move(batch.follower), batch.lengths);
      Standardise(r.input_mean_, r.input_std_, batch.lengths, &x);
      Cache cache;
      if (auto s = Forward(r.params_, std::move(x), batch.lengths, &cache); !s.ok()) {
        return s;
      }
      Mat d_logits;
      const Mat targets = OneHot(config, batch.class_ids);
      loss_sum += nn::SoftmaxCrossEntropy<float>(cache.logits, targets, {}, &d_logits);
      reg.ZeroGrad();
      Backward(r.params_, cache, d_logits, &grads);
      if (config.clip_norm > 0) reg.ClipGradNorm(config.clip_norm);
      if (auto s = opt.Step(reg); !s.ok()) return s;
    }
    if (stats != nullptr) stats->epoch_loss.push_back(loss_sum / batches.size());
  }
  if (stats != nullptr) {
    std::vector<Frames> motions;
    std::vector<int> classes;
    for (int i : use) {
      motions.push_back(seqs[i].follower_frames());
      classes.push_back(seqs[i].class_id);
    }
    auto acc = RecognitionAccuracy(r, motions, classes);
    if (!acc.ok()) return acc.status();
    stats->train_accuracy = acc->mean_all;
    stats->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return r;
}

nn::Checkpoint Recognizer::ToCheckpoint() const {
  nn::Checkpoint ckpt;
  ckpt.metadata["kind"] = "recognizer";
  ckpt.metadata["config"] = config_.ToJson().Dump();
  ckpt.metadata["recognizer_format_version"] = absl::StrCat(kRecognizerFormatVersion);
  ckpt.metadata["feature_layer"] = kFeatureLayer;
  RecognizerParams p = params_;
  for (auto& t : p.Tensors()) ckpt.Add(t.name, *t.tensor);
  ckpt.Add("input/mean", input_mean_);
  ckpt.Add("input/std", input_std_);
  return ckpt;
}

absl::StatusOr<Recognizer> Recognizer::FromCheckpoint(const nn::Checkpoint& ckpt) {
  auto kind = ckpt.metadata.find("kind");
  if (kind == ckpt.metadata.end() || kind->second != "recognizer") {
    return absl::InvalidArgumentError("not a recognizer checkpoint (metadata kind)");
  }
  auto version = ckpt.metadata.find("recognizer_format_version");
  int v = 0;
  if (version == ckpt.metadata.end() || !absl::SimpleAtoi(version->second, &v) ||
      v > kRecognizerFormatVersion) {
    return absl::InvalidArgumentError("recognizer checkpoint: unsupported format version");
  }
  auto config_text = ckpt.metadata.find("config");
  if (config_text == ckpt.metadata.end()) {
    return absl::InvalidArgumentError("recognizer checkpoint: no config");
  }
  auto j = Json::Parse(config_text->second);
  if (!j.ok()) return j.status();
  auto config = RecognizerConfig::FromJson(*j);
  if (!config.ok()) return config.status();
  Recognizer r;
  r.config_ = *config;
  r.params_ = RecognizerParams::Zeros(r.config_);
  const int C = r.config_.input_channels();
  for (auto& t : r.params_.Tensors()) {
    const Mat* m = ckpt.Find(t.name);
    if (m == nullptr) return absl::NotFoundError("recognizer checkpoint: no tensor " + t.name);
    if (m->rows() != t.tensor->rows() || m->cols() != t.tensor->cols()) {
      return absl::InvalidArgumentError("recognizer checkpoint: wrong shape of " + t.name);
    }
    *t.tensor = *m;
  }
  const Mat* mean = ckpt.Find("input/mean");
  const Mat* std = ckpt.Find("input/std");
  if (mean == nullptr || std == nullptr) {
    return absl::NotFoundError("recognizer checkpoint: no input/mean or input/std");
  }
  if (mean->rows() != 1 || mean->cols() != C || std->rows() != 1 || std->cols() != C ||
      !(std->minCoeff() > 0)) {
    return absl::InvalidArgumentError("recognizer checkpoint: bad input standardisation");
  }
  r.input_mean_ = *mean;
  r.input_std_ = *std;
  return r;
}

absl::StatusOr<RecognizerOutput> Recognizer::Run(const std::vector<Frames>& motions) const {
  const int M = static_cast<int>(motions.size());
  const int C = 3 * config_.num_joints;
  RecognizerOutput out;
  out.features = nn::MatD::Zero(M, config_.feature_dim);
  out.probs = nn::MatD::Zero(M, config_.num_classes());
  out.predicted.assign(M, -1);
  for (int i = 0; i < M; ++i) {
    if (motions[i].cols() != C || motions[i].rows() == 0) {
      return absl::InvalidArgumentError(absl::StrCat("recognizer: motion ", i, " is (",
                                                     motions[i].rows(), ", ", motions[i].cols(),
                                                     "), expected (T >= 1, ", C, ")"));
    }
  }
  // Batches of similar lengths (less padding); results go back to input order.
  std::vector<int> order(M);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return motions[a].rows() < motions[b].rows(); });
  constexpr int kBatch = 32;
  for (int start = 0; start < M; start += kBatch) {
    const int B = std::min(kBatch, M - start);
    std::vector<int> lengths(B);
    int T = 0;
    for (int b = 0; b < B; ++b) {
      lengths[b] = static_cast<int>(motions[order[start + b]].rows());
      T = std::max(T, lengths[b]);
    }
    Mat poses = Mat::Zero(T * B, C);
    for (int b = 0; b < B; ++b) {
      const Frames& m = motions[order[start + b]];
      for (int t = 0; t < lengths[b]; ++t) poses.row(t * B + b) = m.row(t);
    }
    Mat x = InputOf(config_, std::move(poses), lengths);
    Standardise(input_mean_, input_std_, lengths, &x);
    Cache cache;
    if (auto s = Forward(params_, std::move(x), lengths, &cache); !s.ok()) return s;
    Mat probs;
    nn::SoftmaxRowsForward(cache.logits, &probs);
    for (int b = 0; b < B; ++b) {
      const int i = order[start + b];
      out.features.row(i) = cache.f.row(b).cast<double>();
      out.probs.row(i) = probs.row(b).cast<double>();
      int k = 0;
      probs.row(b).maxCoeff(&k);
      out.predicted[i] = config_.class_ids[k];
    }
  }
  return out;
}

absl::StatusOr<ClassMeans> RecognitionAccuracy(const Recognizer& r,
                                               const std::vector<Frames>& motions,
                                               const std::vector<int>& class_of) {
  auto out = r.Run(motions);
  if (!out.ok()) return out.status();
  return RecognitionAccuracy(*out, class_of, r.config().class_ids);
}

ClassMeans RecognitionAccuracy(const RecognizerOutput& out, const std::vector<int>& class_of,
                               const std::vector<int>& class_ids) {
  std::vector<double> correct(out.predicted.size());
  for (size_t i = 0; i < correct.size(); ++i) {
    correct[i] = out.predicted[i] == class_of[i] ? 1.0 : 0.0;
  }
  return MeanByClass(correct, class_of, class_ids);
}

}  // namespace mixmatch::eval
