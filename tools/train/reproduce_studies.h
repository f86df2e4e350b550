// The studies of `mixmatch-train reproduce` that need a recognition network: FID per class
// (Table 2) and recognition accuracy of generated motion, and the Interaction Mix study
// (class probabilities of mixed and negative labels; diversity and accuracy against the label
// scale).
//
// The feature extractor is one eval::Recognizer trained on the followers of every real SBU
// sequence of the six classes (the field's convention: an evaluation network trained on real
// data; no generator sees it). Generated motion is pooled over the folds' test sets, each
// from that fold's model (the honest checkpoint); the real reference set is every real
// follower of the class.
#ifndef MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_
#define MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/eval/physical.h"
#include "model/eval/recognizer.h"
#include "model/util/json.h"
#include "tools/train/evaluate_command.h"

namespace mixmatch::tools {

// A variant's trained generator per fold (path of its honest checkpoint) and the fold's data.
struct FoldModels {
  std::map<int, std::string> checkpoint;  // fold -> checkpoint path
};

struct FidResult {
  std::vector<double> fid;       // per class (paper order); NaN with too few samples
  std::vector<int> count;        // generated sequences per class (a value needs > F of them)
  double fid_all = 0;            // all classes pooled
  std::vector<double> accuracy;  // recognition accuracy of the generated motion per class
  double accuracy_all = 0;
  int generated = 0;  // sequences
  // Beyond the paper, over the same generated sequences, and for reference over the real
  // followers of the same test sequences (real_*): MPJPE (mm) and AFD (m^2) in metres, the
  // physical metrics against each sequence's own leader (metres), and the Action2Motion
  // diversity and multimodality of the recognizer's features (docs/reference.md).
  double mpjpe_mm = 0, afd_m2 = 0;  // means over the sequences
  eval::PhysicalSummary physical, real_physical;
  double diversity = 0, multimodality = 0, real_diversity = 0, real_multimodality = 0;
};

// FID and the other metrics of one variant's generated test-fold motion against the real
// followers.
absl::StatusOr<FidResult> ComputeFid(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data, const FoldModels& models);

struct MixRow {
  int a = 0, b = 0;           // class indices: label e_a + sign * e_b
  double sign = 1;            // +1 mix, -1 negative
  std::vector<double> probs;  // mean recognizer probability per class
  int sequences = 0;          // leaders (test sequences of classes a and b)
};

struct ScaleRow {
  double scale = 1;
  double diversity = 0;  // of the generated features (200 pairs, seeded)
  double accuracy = 0;   // recognition accuracy against each leader's own class
};

struct MixStudy {
  std::vector<MixRow> mixes;  // every pair, +1 and -1
  std::vector<ScaleRow> scales;
  double real_diversity = 0;  // of the real followers, for reference
};

// The full model's Interaction Mix study over the folds' test leaders.
absl::StatusOr<MixStudy> RunMixStudy(const eval::Recognizer& recognizer,
                                     const std::map<int, EvalData>& data, const FoldModels& models,
                                     const std::vector<double>& scales);

// The paper's Figures 6 and 7: the generator's embedding "just after the concatenation of the
// hierarchical BiLSTM outputs" (the encoder output, E per frame), averaged over the valid frames
// of each sequence, for every sequence of the data set with its one-hot label, through one
// fold's model; its t-SNE map, and the 5-nearest-neighbour class purity of the embedding itself
// and of the map (1 = classes apart).
struct EmbeddingMap {
  int fold = 0;
  std::vector<double> x, y;  // the map
  std::vector<int> group;    // label index of each point
  double purity_embedding = 0, purity_map = 0;
};
absl::StatusOr<EmbeddingMap> EmbeddingTsne(const EvalData& data, int fold,
                                           const std::string& checkpoint);

// The augmentation study (Table 6). Split: the paper's half-half split, here per class
// alternating over the sequences sorted by id (about 99 train / 98 test; subjects appear in
// both halves, as the paper's counts imply). 50 generated sequences per class from the first
// fold's full model (honest checkpoint), each for a real leader of the class (cycling through
// them) with its one-hot label scaled by a seeded factor in [0.8, 1.2]; half of each class's
// generated sequences join the training half, half the test half. Classifier: the
// discriminator's structure (BiLSTM stack over the follower's motion, flattened, Dense) with N
// class outputs, trained with softmax cross-entropy (RMSprop, length-bucketed batches, seeded).
// Accuracies: original (real train -> real test), augmented (augmented train -> augmented test,
// the paper's protocol) and augmented train -> real test (does augmentation help on real
// motion? the generator has seen some test-half sequences in training, see the report).
struct ClassifierOptions {
  int hidden = 200;  // default 200 per direction (the discriminator's)
  int layers = 2;    // default 2
  int epochs = 100;  // default 100
  uint64_t seed = 1;
};
struct AugmentationStudy {
  int train_original = 0, test_original = 0, train_augmented = 0, test_augmented = 0;
  std::vector<double> original, augmented, augmented_on_real;  // accuracy per class
  double original_all = 0, augmented_all = 0, augmented_on_real_all = 0;
  int fold = 0;  // whose model generated
};
absl::StatusOr<AugmentationStudy> RunAugmentationStudy(const EvalData& data, int fold,
                                                       const std::string& checkpoint,
                                                       const ClassifierOptions& options);

Json FidJson(const FidResult& f);
Json AugmentationJson(const AugmentationStudy& a);
Json MixJson(const MixStudy& m, const std::vector<std::string>& class_names);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_REPRODUCE_STUDIES_H_
