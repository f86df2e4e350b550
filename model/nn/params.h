// Parameter registry, gradient clipping and optimisers (RMSprop with Keras semantics, Adam).
//
// The registry names every trainable tensor of a model together with its gradient (same
// shape, same layout: the layers' gradient structs are the parameter structs). It is the one
// place that zeroes gradients, clips them, feeds the optimiser and builds checkpoints.
// It does not own the tensors: they live in the model's parameter and gradient structs, which
// must outlive the registry and not be reallocated while registered.
//
// Thread safety: none; a registry and its optimiser belong to one training loop.
#ifndef MIXMATCH_MODEL_NN_PARAMS_H_
#define MIXMATCH_MODEL_NN_PARAMS_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "model/nn/checkpoint.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

class ParamRegistry {
 public:
  struct Entry {
    std::string name;
    Mat* value;  // (rows, cols)
    Mat* grad;   // (rows, cols)
  };

  // Registers one tensor. An empty grad is resized to zeros of value's shape.
  // InvalidArgument on a duplicate name or a grad of another shape.
  absl::Status Add(std::string name, Mat* value, Mat* grad);
  // Registers every tensor of a layer's parameter struct (anything with Tensors()) as
  // "<prefix>/<tensor name>", paired with the same tensor of the gradient struct.
  template <typename P>
  absl::Status AddLayer(const std::string& prefix, P* params, P* grads) {
    auto ps = params->Tensors();
    auto gs = grads->Tensors();
    for (size_t i = 0; i < ps.size(); ++i) {
      if (auto s = Add(prefix + "/" + ps[i].name, ps[i].tensor, gs[i].tensor); !s.ok()) return s;
    }
    return absl::OkStatus();
  }

  const std::vector<Entry>& entries() const { return entries_; }
  const Entry* Find(const std::string& name) const;
  int64_t NumParameters() const;

  void ZeroGrad();
  // sqrt(sum of squares of all gradients), accumulated in double.
  double GradNorm() const;
  // When the global norm exceeds max_norm, scales every gradient by max_norm / norm (as
  // tf.clip_by_global_norm). Returns the norm before clipping.
  double ClipGradNorm(double max_norm);

  // Checkpoint of the values (tensor names as registered) with the given metadata.
  Checkpoint ToCheckpoint(std::map<std::string, std::string> metadata = {}) const;
  // Copies every registered tensor from the checkpoint. NotFound for a missing tensor,
  // InvalidArgument for a shape mismatch; nothing is modified unless all tensors match.
  // Tensors of the checkpoint that are not registered (e.g. optimiser state) are ignored.
  absl::Status LoadFrom(const Checkpoint& ckpt);

 private:
  std::vector<Entry> entries_;
  absl::flat_hash_map<std::string, size_t> index_;
};

// An optimiser updates the registered values from their gradients. Its state (moments, step
// count) is keyed by parameter name and can be exported into a checkpoint and restored, so
// that training resumes bit-identically (store it as F32).
class Optimizer {
 public:
  virtual ~Optimizer() = default;
  // One update of every registered tensor from its gradient. State for a name is created (zero)
  // on first use. InvalidArgument when a tensor changed shape.
  virtual absl::Status Step(const ParamRegistry& params) = 0;
  // Appends the state as tensors "optimizer/<param name>/<slot>" and metadata "optimizer.*".
  virtual void ExportState(Checkpoint* ckpt) const = 0;
  // Restores state written by ExportState of the same optimiser type. InvalidArgument on a
  // type or shape mismatch; NotFound when a registered parameter has no state.
  virtual absl::Status ImportState(const Checkpoint& ckpt, const ParamRegistry& params) = 0;
  virtual int64_t steps() const = 0;
  // The step size of the next Step() calls (a schedule sets it between steps; not state: a
  // resumed run sets it again from its epoch).
  virtual float learning_rate() const = 0;
  virtual void set_learning_rate(float lr) = 0;
};

struct RmsPropOptions {
  float learning_rate = 1e-3f;  // default 1e-3 (the reference code; the paper says 1e-2)
  float rho = 0.9f;             // default 0.9 (Keras)
  float epsilon = 1e-7f;        // default 1e-7 (Keras)
};

// Keras RMSprop (no momentum, not centred):
//   acc = rho * acc + (1 - rho) * g^2
//   p  -= lr * g / (sqrt(acc) + epsilon)
class RmsProp : public Optimizer {
 public:
  explicit RmsProp(RmsPropOptions options = {}) : options_(options) {}
  absl::Status Step(const ParamRegistry& params) override;
  void ExportState(Checkpoint* ckpt) const override;
  absl::Status ImportState(const Checkpoint& ckpt, const ParamRegistry& params) override;
  int64_t steps() const override { return steps_; }
  float learning_rate() const override { return options_.learning_rate; }
  void set_learning_rate(float lr) override { options_.learning_rate = lr; }

 private:
  RmsPropOptions options_;
  int64_t steps_ = 0;
  std::map<std::string, Mat> acc_;
};

struct AdamOptions {
  float learning_rate = 1e-3f;  // default 1e-3
  float beta1 = 0.9f;           // default 0.9
  float beta2 = 0.999f;         // default 0.999
  float epsilon = 1e-7f;        // default 1e-7 (Keras)
};

// Keras Adam:
//   m = b1 m + (1 - b1) g;  v = b2 v + (1 - b2) g^2;  t += 1
//   p -= lr * sqrt(1 - b2^t) / (1 - b1^t) * m / (sqrt(v) + epsilon)
class Adam : public Optimizer {
 public:
  explicit Adam(AdamOptions options = {}) : options_(options) {}
  absl::Status Step(const ParamRegistry& params) override;
  void ExportState(Checkpoint* ckpt) const override;
  absl::Status ImportState(const Checkpoint& ckpt, const ParamRegistry& params) override;
  int64_t steps() const override { return steps_; }
  float learning_rate() const override { return options_.learning_rate; }
  void set_learning_rate(float lr) override { options_.learning_rate = lr; }

 private:
  AdamOptions options_;
  int64_t steps_ = 0;
  std::map<std::string, Mat> m_, v_;
};

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_PARAMS_H_
