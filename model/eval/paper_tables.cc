#include "model/eval/paper_tables.h"

namespace mixmatch::eval::paper {

const std::vector<Row>& Table1Afd() {
  static const auto* t = new std::vector<Row>{
      {"NN", {0.81, 0.51, 0.48, 0.61, 0.63, 0.56}},
      {"HMM", {0.92, 0.60, 1.41, 0.67, 3.84, 0.66}},
      {"[KZBH12]", {0.65, 0.45, 0.42, 0.48, 0.53, 0.48}},
      {"[HK14]", {0.92, 0.61, 0.54, 0.81, 0.74, 0.66}},
      {"[HFKB15]", {0.67, 0.48, 0.42, 0.47, 0.54, 0.52}},
      {"[MSHL22]", {0.53, 0.52, 0.44, 0.72, 0.45, 0.45}},
      {"OURS", {0.50, 0.43, 0.40, 0.42, 0.40, 0.32}},
  };
  return *t;
}

const std::vector<Row>& Table2Fid() {
  static const auto* t = new std::vector<Row>{
      {"[MSHL22]", {10.8, 20.8, 23.8, 29.5, 16.7, 11.2}},
      {"OURS", {9.3, 16.8, 15.1, 19.3, 11.7, 10.8}},
  };
  return *t;
}

const std::vector<Row>& Table4Ablations() {
  static const auto* t = new std::vector<Row>{
      {"OURS", {0.50, 0.43, 0.40, 0.42, 0.40, 0.32}},
      {"OURS w/o D", {0.53, 0.45, 0.42, 0.49, 0.44, 0.38}},
      {"OURS w/o L_b", {0.45, 0.42, 0.39, 0.40, 0.39, 0.32}},
      {"OURS w/o L_c", {0.59, 0.45, 0.55, 0.46, 0.41, 0.40}},
      {"OURS w/o FC", {0.55, 0.47, 0.46, 0.49, 0.41, 0.40}},
      {"OURS w/o Multi-Hot Embed", {0.51, 0.48, 0.50, 0.66, 0.46, 0.45}},
  };
  return *t;
}

const std::vector<Row>& Table6Accuracy() {
  static const auto* t = new std::vector<Row>{
      {"Original", {0.947368, 0.941176, 0.692308, 0.538462, 0.667367, 0.888889}},
      {"Augmented", {0.996013, 0.877035, 0.705583, 0.640724, 0.881263, 0.911242}},
  };
  return *t;
}

const Row* FindRow(const std::vector<Row>& table, const std::string& method) {
  for (const Row& r : table) {
    if (r.method == method) return &r;
  }
  return nullptr;
}

}  // namespace mixmatch::eval::paper
