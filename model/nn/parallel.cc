#include "model/nn/parallel.h"

namespace mixmatch::nn {
namespace {
thread_local bool parallel_enabled = false;
}  // namespace

bool ParallelEnabled() { return parallel_enabled; }

ParallelScope::ParallelScope(bool enabled) : previous_(parallel_enabled) {
  parallel_enabled = enabled;
}

ParallelScope::~ParallelScope() { parallel_enabled = previous_; }

}  // namespace mixmatch::nn
