// The studies of `mixmatch-train protocol --studies` beyond AFD, on the honest models of the
// first seed (one per fold): FID, diversity and recognition accuracy as the field reports them
// now (a feature network with a stated test accuracy on real data, repetitions, mean +- 95% CI,
// the real data's own FID beside it), and the Interaction Mix labels measured per sample.
//
// Data: the metric, normalised sequences the models see (ModelData), so generated and real
// followers are in one frame. Split: per class, the sequences sorted by id alternate between
// half A and half B. Each sequence's follower is generated once, by the model of the fold of its
// first subject (whose test set holds it), from its own leader and one-hot label.
//
// Cross-fitted feature networks (eval::Recognizer): every network is trained twice, once on the
// real followers of A (scored on B) and once on those of B (scored on A), so every real and
// every generated sequence is read by a network that never saw its real follower, and every
// figure uses all the sequences, not one half. Each fit chooses its width, epochs, augmentation
// and input inside its own training half (trained on alternate sequences, scored on the others)
// before it trains on the whole half. Two networks:
//   the follower network reads the follower alone (what the label controls), in the leader's
//     root frame (FollowerFromLeaderRoot: the model's frame with the leader's root of each
//     frame subtracted), so it sees where the follower stands relative to the leader whatever
//     the model's origin, and its figures compare across geometries: recognition accuracy and
//     the mix labels;
//   the interaction network reads both people as one body of 2J joints (leader first), as the
//     interaction-generation papers' feature extractors do (ReGenNet): it tells the classes
//     apart far better, so its features are the FID and diversity the report leads with. The
//     generated and the real pairs share their (real) leaders, so only the followers separate
//     them.
//
// Test accuracy: each real sequence predicted by the fit that did not train on it, over all of
// them (and per fit). FID, repeated R times (seeded): each fit's held-out half H is split at
// random into H1 and H2;
//   FID(generated)  = FID(features of the generated followers of H1, real followers of H2),
//   FID(real)       = FID(real followers of H1, real followers of H2),
// in that fit's features (the two fits' feature spaces differ, so they are not pooled into one
// set); a repetition's figure is the mean of the two fits'. Both compare equal-sized sets from
// different leaders with the same reference, and FID(real) is the floor that sample size alone
// gives. Pooled over the six classes (per class, a set holds under 10 sequences, fewer than the
// feature dimension). Diversity (Action2Motion, 200 pairs) of the same H1 sets. Mean +- 95% CI
// over the repetitions.
//
// Interaction Mix: for every pair of classes (a, b), the leaders of a and of b with the label
// e_a + e_b, each read by the follower network's fit that did not train on it: the share whose
// recognised top two classes are {a, b} (the goal: at least 70%); and the leaders of a with
// e_a - e_b (and of b with e_b - e_a): how far the recognised probability of the avoided class
// drops against the leader's own one-hot label, and the share where it drops.
#ifndef MIXMATCH_TOOLS_TRAIN_PROTOCOL_STUDIES_H_
#define MIXMATCH_TOOLS_TRAIN_PROTOCOL_STUDIES_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/gan/train_config.h"
#include "model/util/json.h"
#include "tools/train/geometry.h"
#include "tools/train/protocol_command.h"

namespace mixmatch::tools {

struct StudyOptions {
  int repetitions = 20;
  // The feature network's candidate settings (chosen inside half A).
  std::vector<int> recognizer_hidden = {32, 64, 128};
  std::vector<int> recognizer_epochs = {25, 50, 100, 200};
  // Each setting also with training augmentation (eval::RecognizerConfig::augment_*), in metres
  // only (the yaw needs isotropic units): the grid doubles.
  double augment_yaw_degrees = 20;
  double augment_scale = 0.1;
  // Each setting also with the velocity channels (eval::RecognizerConfig::velocity): the grid
  // doubles again.
  bool try_velocity = true;
  int feature_dim = 16;
  uint64_t seed = 1;
};

struct MixPair {
  int a = 0, b = 0;               // label indices
  int mix_samples = 0;            // leaders of a and b with e_a + e_b
  double top_two_share = 0;       // of them, recognised top two = {a, b}
  int negative_samples = 0;       // leaders of a with e_a - e_b and of b with e_b - e_a
  double avoided_drop = 0;        // mean P(avoided | one-hot) - P(avoided | negative)
  double avoided_drop_share = 0;  // share where that difference is > 0
};

// One fit of a feature network: trained on one half's real sequences, scored on the other's.
struct FeatureFit {
  struct GridPoint {
    int hidden = 0, epochs = 0;
    bool augmented = false, velocity = false;
    double accuracy = 0;  // on the alternate sequences of the training half
  };
  char trained_on = 'A', scored_on = 'B';
  std::vector<GridPoint> grid;
  int hidden = 0, epochs = 0;  // chosen
  bool augmented = false, velocity = false;
  int train_size = 0, test_size = 0;  // real sequences trained on, held-out sequences scored
  double train_accuracy = 0, test_accuracy = 0;
  int fid_set = 0;  // |H1|
};

// A cross-fitted feature network (fits[0] trained on A, fits[1] on B) and its figures.
struct FeatureNetwork {
  FeatureFit fits[2];
  // Every sequence read by the fit that did not train on it.
  double test_accuracy = 0;                 // real
  std::vector<double> test_accuracy_class;  // per label index
  double generated_accuracy = 0;            // the generated followers
  std::vector<double> generated_accuracy_class;
  MeanCi fid, real_fid, diversity, real_diversity;  // per repetition the mean over the fits
};

struct ProtocolStudy {
  std::string variant;
  int half_a = 0, half_b = 0;  // real sequences in A and in B
  int tested = 0;              // of them, generated (a given fold tests them)
  int feature_dim = 0;
  double augment_yaw_degrees = 0, augment_scale = 0;  // the augmented settings' (options)
  FeatureNetwork follower;     // the follower alone: recognition accuracy, the mix labels
  FeatureNetwork interaction;  // leader and follower: FID, diversity
  int repetitions = 0;
  std::vector<MixPair> pairs;
  double mean_top_two_share = 0, mean_avoided_drop = 0;
};

// The follower as the follower network reads it: per frame, the leader's root joint (x, y, z)
// subtracted from every follower joint, in the model's frame (its rotation kept). The identity
// for a model whose origin is the leader's root; for the origin at the follower's start it
// undoes the start offset, so both geometries give the network the same input.
Frames FollowerFromLeaderRoot(const Frames& leader, const Frames& follower, int root_joint);

// REQUIRES: checkpoints holds every fold 1..7 (fold -> honest checkpoint of the variant) and
// geo is the data in those models' frame.
absl::StatusOr<ProtocolStudy> RunProtocolStudy(const std::string& variant,
                                               const gan::TrainConfig& config, const ModelData& geo,
                                               const std::map<int, std::string>& checkpoints,
                                               const StudyOptions& options);

Json ProtocolStudyJson(const ProtocolStudy& s, const std::vector<std::string>& class_names);
// The report's section (Markdown).
std::string ProtocolStudyMarkdown(const std::vector<ProtocolStudy>& studies,
                                  const std::vector<std::string>& class_names);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_PROTOCOL_STUDIES_H_
