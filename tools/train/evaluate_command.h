// `mixmatch-train evaluate ...`: the metrics of issue 5 for a trained generator on one fold.
//
//   mixmatch-train evaluate --checkpoint FILE (--sbu DIR --fold K | --synthetic)
//                           [--split validation|test] [--recognizer FILE] [--json]
//                           [--pictures DIR]
//
// Data as `train` uses it (the checkpoint's classes, raw SBU units after the reference
// normalisation, leave-one-subject-out fold K; --synthetic: the seeded synthetic set and its
// fixed split). The split (default test) is printed with every number. Metrics (model/eval):
// AFD per class (the paper's units, with the paper's numbers beside them for the six SBU
// classes), AFD in m^2 and MPJPE in mm, bone-length error, foot sliding and interpenetration
// (generated and, for reference, real followers), and with --recognizer (a checkpoint of
// `mixmatch-train recognizer`): FID per class and overall, recognition accuracy, diversity and
// multimodality of generated and real followers. --pictures DIR: PNG strips of the best, median
// and worst sequence of each class by AFD (tools/train/strips.h), listed in the report.
#ifndef MIXMATCH_TOOLS_TRAIN_EVALUATE_COMMAND_H_
#define MIXMATCH_TOOLS_TRAIN_EVALUATE_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/data/motion.h"
#include "model/data/normalize.h"
#include "model/data/splits.h"
#include "model/eval/physical.h"
#include "model/util/json.h"

namespace mixmatch::tools {

// Sequences for evaluation: normalised (in their own units) with the transforms kept, so that
// metric poses can be recovered; the split of a fold.
struct EvalData {
  std::vector<MotionSequence> seqs;                     // normalised
  std::vector<std::vector<FrameTransform>> transforms;  // per sequence
  Split split;
  bool raw_units = true;  // SBU raw units (else metres: synthetic data)
};

// SBU (raw units, classes class_ids, LOSO fold) or, when synthetic, the synthetic set with the
// interleaved 70/15/15 split of `train --synthetic`.
absl::StatusOr<EvalData> LoadEvalData(const std::string& sbu_dir, bool synthetic, int fold,
                                      const std::vector<int>& class_ids);

// The physical metrics as JSON (millimetres for bone lengths, metres and m/s otherwise), as
// `evaluate --json` and the reproduce report's results.json write them.
Json PhysicalJson(const eval::PhysicalSummary& p);

// argv excludes "evaluate". Returns the exit code (0 ok, 1 failure, 2 usage).
int RunEvaluateCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_EVALUATE_COMMAND_H_
