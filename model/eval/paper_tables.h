// The numbers the paper reports on SBU (interaction-mix-and-match, Tables 1, 2, 4 and 6), for
// printing beside ours. Every row is in the paper's class order: kick, push, shake hands, hug,
// exchange object, punch (SBU class ids 3..8, label indices 0..5).
#ifndef MIXMATCH_MODEL_EVAL_PAPER_TABLES_H_
#define MIXMATCH_MODEL_EVAL_PAPER_TABLES_H_

#include <array>
#include <string>
#include <vector>

namespace mixmatch::eval::paper {

inline constexpr std::array<int, 6> kSbuClassIds = {3, 4, 5, 6, 7, 8};

struct Row {
  std::string method;
  std::array<double, 6> values;  // per class, paper order
};

// Table 1: AFD (raw SBU units, squared pose distance). Methods: NN, HMM, [KZBH12], [HK14],
// [HFKB15], [MSHL22] (Men et al. 2022), OURS.
const std::vector<Row>& Table1Afd();
// Table 2: FID (the paper's feature extractor is unpublished). Methods: [MSHL22], OURS.
const std::vector<Row>& Table2Fid();
// Table 4: ablations by AFD. Methods: OURS, OURS w/o D, w/o L_b, w/o L_c, w/o FC,
// w/o Multi-Hot Embed.
const std::vector<Row>& Table4Ablations();
// Table 6: recognition accuracy on the half-half split, Original (99 train / 98 test) and
// Augmented (124 / 123).
const std::vector<Row>& Table6Accuracy();

// The row of `table` whose method is `method`, or nullptr.
const Row* FindRow(const std::vector<Row>& table, const std::string& method);

}  // namespace mixmatch::eval::paper

#endif  // MIXMATCH_MODEL_EVAL_PAPER_TABLES_H_
