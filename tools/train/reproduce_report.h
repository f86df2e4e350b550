// The reproduce command's results and report (tools/train/reproduce_command.cc runs the folds):
// one run's result (OUT/runs/VARIANT/foldK/result.json), a variant's runs pooled over the
// folds, and the report written from them (report.md, results.json and the SVG pictures).
#ifndef MIXMATCH_TOOLS_TRAIN_REPRODUCE_REPORT_H_
#define MIXMATCH_TOOLS_TRAIN_REPRODUCE_REPORT_H_

#include <limits>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/gan/trainer.h"
#include "model/util/json.h"
#include "tools/train/reproduce_studies.h"

namespace mixmatch::tools {

inline constexpr int kNumClasses = 6;

struct VariantInfo {
  const char* name;
  const char* label;      // in the report
  const char* paper_row;  // Table 4 row, or nullptr
  bool trains;
};

// Every variant, in report order; the one named `name` (nullptr when unknown).
const std::vector<VariantInfo>& Infos();
const VariantInfo* FindInfo(const std::string& name);

// The number at j, or `def` when j is absent or not a number.
double NumOr(const Json* j, double def);
// The numbers of the array at j (NaN for a non-number entry); empty when j is not an array.
std::vector<double> VecFrom(const Json* j);

struct RunResult {
  std::string variant;
  int fold = 0;
  int epochs = 0;  // trained
  bool converged = false;
  double wall_seconds = 0;  // of the training (all sessions)
  std::string honest_checkpoint;
  int honest_epoch = 0;
  std::vector<double> honest_afd;  // per class (NaN without test sequences)
  std::vector<int> count;          // test sequences per class
  double honest_mean = 0;
  std::vector<double> paper_afd;  // per class at the test-selected checkpoint
  std::vector<double> paper_epoch;
  std::vector<std::pair<int, double>> curve;  // (epoch, mean validation AFD)

  Json ToJson() const;
  // InvalidArgument for a result.json without variant, honest or six classes.
  static absl::StatusOr<RunResult> FromJson(const Json& j);
};

// The honest protocol's figures of an evaluation.
void SetHonest(const gan::Evaluation& e, RunResult* r);

struct Pooled {
  std::vector<double> afd, paper_afd;  // per class, pooled over the folds' test sequences
  double mean = std::numeric_limits<double>::quiet_NaN();
  double paper_mean = std::numeric_limits<double>::quiet_NaN();
  std::vector<int> folds;
  int epochs_min = 0, epochs_max = 0;
  double wall_seconds = 0;
};

// The mean over the finite entries (NaN when none): the tables' mean of class means.
double MeanOfClasses(const std::vector<double>& v);
// A variant's runs pooled: per class the test sequences of every fold together.
Pooled Pool(const std::vector<RunResult>& runs);

struct ReportInput {
  std::vector<std::string> class_names;
  std::map<std::string, std::vector<RunResult>> runs;  // variant -> per fold
  std::string command, commit;
  double wall_seconds = 0;
  int epochs = 0, validate_every = 0, patience = 0;
  std::string sizes;
  // The studies (absent when not run).
  std::map<std::string, FidResult> fid;  // variant -> FID
  std::optional<MixStudy> mix;
  std::map<std::string, EmbeddingMap> maps;  // variant -> t-SNE of its embedding
  std::optional<AugmentationStudy> augmentation;
  std::string recognizer_note;
  std::string strips;  // Markdown of strips/ (the full model's best, median, worst per class)
};

// report.md's text.
std::string Report(const ReportInput& in, const std::map<std::string, Pooled>& pooled);
// report.md, results.json and the pictures in out_dir.
absl::Status WriteOutputs(const std::string& out_dir, const ReportInput& in);

}  // namespace mixmatch::tools

#endif  // MIXMATCH_TOOLS_TRAIN_REPRODUCE_REPORT_H_
