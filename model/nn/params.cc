// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/params.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch::nn {

absl::Status ParamRegistry::Add(std::string name, Mat* value, Mat* grad) {
  if (index_.contains(name)) {
    return absl::InvalidArgumentError(absl::StrCat("parameter \"", name, "\" registered twice"));
  }
  if (grad->size() == 0) grad->setZero(value->rows(), value->cols());
  if (grad->rows() != value->rows() || grad->cols() != value->cols()) {
    return absl::InvalidArgumentError(
        absl::StrCat("parameter \"", name, "\": gradient shape differs from value"));
  }
  index_[name] = entries_.size();
  entries_.push_back({std::move(name), value, grad});
  return absl::OkStatus();
}

const ParamRegistry::Entry* ParamRegistry::Find(const std::string& name) const {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &entries_[it->second];
}

int64_t ParamRegistry::NumParameters() const {
  int64_t n = 0;
  for (const Entry& e : entries_) n += e.value->size();
  return n;
}

void ParamRegistry::ZeroGrad() {
  for (Entry& e : entries_) e.grad->setZero();
}

double ParamRegistry::GradNorm() const {
  double sum = 0;
  for (const Entry& e : entries_) sum += e.grad->cast<double>().squaredNorm();
  return std::sqrt(sum);
}

double ParamRegistry::ClipGradNorm(double max_norm) {
  const double norm = GradNorm();
  if (norm > max_norm && norm > 0) {
    const float scale = static_cast<float>(max_norm / norm);
    for (Entry& e : entries_) *e.grad *= scale;
  }
  return norm;
}

Checkpoint ParamRegistry::ToCheckpoint(std::map<std::string, std::string> metadata) const {
  Checkpoint ckpt;
  ckpt.metadata = std::move(metadata);
  for (const Entry& e : entries_) ckpt.Add(e.name, *e.value);
  return ckpt;
}

absl::Status ParamRegistry::LoadFrom(const Checkpoint& ckpt) {
  std::vector<const Mat*> found;
  found.reserve(entries_.size());
  for (const Entry& e : entries_) {
    const Mat* m = ckpt.Find(e.name);
    if (m == nullptr) {
      return absl::NotFoundError(absl::StrCat("checkpoint has no tensor \"", e.name, "\""));
    }
    if (m->rows() != e.value->rows() || m->cols() != e.value->cols()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("tensor \"%s\": checkpoint shape (%d, %d), model (%d, %d)", e.name,
                          m->rows(), m->cols(), e.value->rows(), e.value->cols()));
    }
    found.push_back(m);
  }
  for (size_t i = 0; i < entries_.size(); ++i) *entries_[i].value = *found[i];
  return absl::OkStatus();
}

namespace {

// The state slot of a parameter, created as zeros; InvalidArgument when it exists with another
// shape.
absl::StatusOr<Mat*> Slot(std::map<std::string, Mat>* slots, const ParamRegistry::Entry& e) {
  auto [it, inserted] = slots->try_emplace(e.name);
  if (inserted) {
    it->second.setZero(e.value->rows(), e.value->cols());
  } else if (it->second.rows() != e.value->rows() || it->second.cols() != e.value->cols()) {
    return absl::InvalidArgumentError(
        absl::StrCat("optimiser state of \"", e.name, "\" has another shape"));
  }
  return &it->second;
}

std::string StateName(const std::string& param, const char* slot) {
  return absl::StrCat("optimizer/", param, "/", slot);
}

absl::Status ImportSlots(const Checkpoint& ckpt, const ParamRegistry& params, const char* slot,
                         std::map<std::string, Mat>* out) {
  std::map<std::string, Mat> slots;
  for (const auto& e : params.entries()) {
    const Mat* m = ckpt.Find(StateName(e.name, slot));
    if (m == nullptr) {
      return absl::NotFoundError(absl::StrCat("no optimiser state for \"", e.name, "\""));
    }
    if (m->rows() != e.value->rows() || m->cols() != e.value->cols()) {
      return absl::InvalidArgumentError(
          absl::StrCat("optimiser state of \"", e.name, "\" has another shape"));
    }
    slots[e.name] = *m;
  }
  *out = std::move(slots);
  return absl::OkStatus();
}

absl::Status ImportHeader(const Checkpoint& ckpt, const char* type, int64_t* steps) {
  auto t = ckpt.metadata.find("optimizer.type");
  auto s = ckpt.metadata.find("optimizer.steps");
  if (t == ckpt.metadata.end() || t->second != type || s == ckpt.metadata.end() ||
      !absl::SimpleAtoi(s->second, steps) || *steps < 0) {
    return absl::InvalidArgumentError(absl::StrCat("checkpoint holds no ", type, " state"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RmsProp::Step(const ParamRegistry& params) {
  const float rho = options_.rho, lr = options_.learning_rate, eps = options_.epsilon;
  for (const auto& e : params.entries()) {
    absl::StatusOr<Mat*> acc = Slot(&acc_, e);
    if (!acc.ok()) return acc.status();
    auto a = (*acc)->array();
    auto g = e.grad->array();
    a = rho * a + (1.0f - rho) * g.square();
    e.value->array() -= lr * g / (a.sqrt() + eps);
  }
  ++steps_;
  return absl::OkStatus();
}

void RmsProp::ExportState(Checkpoint* ckpt) const {
  ckpt->metadata["optimizer.type"] = "rmsprop";
  ckpt->metadata["optimizer.steps"] = absl::StrCat(steps_);
  for (const auto& [name, m] : acc_) ckpt->Add(StateName(name, "acc"), m);
}

absl::Status RmsProp::ImportState(const Checkpoint& ckpt, const ParamRegistry& params) {
  int64_t steps;
  if (auto s = ImportHeader(ckpt, "rmsprop", &steps); !s.ok()) return s;
  if (auto s = ImportSlots(ckpt, params, "acc", &acc_); !s.ok()) return s;
  steps_ = steps;
  return absl::OkStatus();
}

absl::Status Adam::Step(const ParamRegistry& params) {
  const int64_t t = steps_ + 1;
  const float b1 = options_.beta1, b2 = options_.beta2, eps = options_.epsilon;
  const double correction = std::sqrt(1.0 - std::pow(static_cast<double>(b2), t)) /
                            (1.0 - std::pow(static_cast<double>(b1), t));
  const float lr_t = static_cast<float>(options_.learning_rate * correction);
  for (const auto& e : params.entries()) {
    absl::StatusOr<Mat*> m = Slot(&m_, e);
    if (!m.ok()) return m.status();
    absl::StatusOr<Mat*> v = Slot(&v_, e);
    if (!v.ok()) return v.status();
    auto g = e.grad->array();
    (*m)->array() = b1 * (*m)->array() + (1.0f - b1) * g;
    (*v)->array() = b2 * (*v)->array() + (1.0f - b2) * g.square();
    e.value->array() -= lr_t * (*m)->array() / ((*v)->array().sqrt() + eps);
  }
  steps_ = t;
  return absl::OkStatus();
}

void Adam::ExportState(Checkpoint* ckpt) const {
  ckpt->metadata["optimizer.type"] = "adam";
  ckpt->metadata["optimizer.steps"] = absl::StrCat(steps_);
  for (const auto& [name, m] : m_) ckpt->Add(StateName(name, "m"), m);
  for (const auto& [name, v] : v_) ckpt->Add(StateName(name, "v"), v);
}

absl::Status Adam::ImportState(const Checkpoint& ckpt, const ParamRegistry& params) {
  int64_t steps;
  if (auto s = ImportHeader(ckpt, "adam", &steps); !s.ok()) return s;
  std::map<std::string, Mat> m, v;
  if (auto s = ImportSlots(ckpt, params, "m", &m); !s.ok()) return s;
  if (auto s = ImportSlots(ckpt, params, "v", &v); !s.ok()) return s;
  m_ = std::move(m);
  v_ = std::move(v);
  steps_ = steps;
  return absl::OkStatus();
}

}  // namespace mixmatch::nn
