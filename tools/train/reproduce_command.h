// `mixmatch-train reproduce ...`: the paper's SBU tables (1 and 4), leave-one-subject-out, for
// every variant, resumable, with a report.
//
//   mixmatch-train reproduce --sbu DIR --out DIR [--folds 1,2,...] [--variants a,b,...]
//                            [--epochs N] [--validate-every E] [--patience P] [--sizes S]
//                            [--config FILE] [--window W] [--lookahead L] [--threads T]
//                            [--commit TEXT] [--no-report] [--no-studies]
//
// Variants (default all): full (the offline model, the paper's "OURS"), online (the causal,
// local-attention variant the server streams: window W, lookahead L), the ablations of Table 4
// (no_d, no_bone, no_cont, no_fc, no_multihot), men2022 (the Men et al. 2022 baseline: no label
// input, binary real/fake head), nn (the nearest-neighbour baseline, no training) and untrained
// (the full model's initial weights: a sanity floor, no training). --config is the base
// TrainConfig (JSON) of every trained variant; --sizes tiny shrinks every network (for smoke
// tests; "reference", the default, keeps the config's sizes).
//
// Each trained (variant, fold) runs `train` in OUT/runs/VARIANT/foldK/ (its log.jsonl,
// checkpoints every E epochs, best.safetensors = best mean validation AFD on held-out training
// subjects) and then writes result.json there. A run with result.json is done and skipped; one
// without resumes from its newest checkpoint, so an interrupted command continues where it
// stopped (rerun it with the same flags). Test AFD per class is computed under two protocols,
// both labelled in every output:
//   honest: the best-validation checkpoint (never looks at the test fold);
//   test-selected: the single checkpoint with the lowest mean test AFD, per class the values
//           there (the reference code's rule, a selection on the test fold; for comparison with
//           the paper only). `mixmatch-train protocol` has the honest protocol that loses no
//           training data (protocol_command.h).
// Intermediate checkpoints are deleted once result.json is written (best and last stay).
//
// Then, when the full model ran and unless --no-studies (reproduce_studies.h): a recognition
// network trained on every real follower (OUT/recognizer.safetensors, reused on a rerun), FID
// per class and recognition accuracy of the full model and the Men et al. baseline (Table 2),
// and the Interaction Mix study (class probabilities of e_a + e_b and e_a - e_b for every pair;
// diversity and accuracy for label scales 0.5 to 1.5), and t-SNE maps of the generator
// embedding of the full model and the baseline (Figures 6 and 7) with class purities, and the
// augmentation study (Table 6: a classifier of the discriminator's structure on the half-half
// split, with and without 300 generated sequences).
// Finally (unless --no-report) OUT/results.json (every number), OUT/report.md (each paper table
// beside ours, targets met or missed), OUT/afd_per_class.svg, OUT/ablations.svg,
// OUT/curves.svg (mean validation AFD per epoch, the first fold run), OUT/mix_scale.svg and
// OUT/tsne_VARIANT.svg.
#ifndef MIXMATCH_TOOLS_TRAIN_REPRODUCE_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_REPRODUCE_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/gan/trainer.h"

namespace mixmatch::tools {

// The variants in report order.
const std::vector<std::string>& ReproduceVariants();

// --sizes: "reference" keeps the config's network sizes, "tiny" shrinks every network (smoke
// tests). InvalidArgument for anything else.
absl::Status ApplySizes(const std::string& sizes, gan::TrainConfig* config);

// The TrainConfig of `variant` from the base config (sizes as given). InvalidArgument for an
// unknown variant or one that does not train (nn, untrained).
absl::StatusOr<gan::TrainConfig> VariantConfig(const gan::TrainConfig& base,
                                               const std::string& variant, int window,
                                               int lookahead);

// argv excludes "reproduce". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunReproduceCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_REPRODUCE_COMMAND_H_
