// Opt-in intra-op parallelism of the engine on two threads.
//
// While a ParallelScope(true) is alive on a thread, the engine functions called on that thread
// that have independent halves run them concurrently: BiLstmForward and BiLstmBackward run the
// backward direction on a second thread. The work of each half is the same code on the same
// data as serially, so results are bit-identical with and without a scope.
//
// Thread safety: the flag is thread-local; the helper threads run without it (no nesting).
#ifndef MIXMATCH_MODEL_NN_PARALLEL_H_
#define MIXMATCH_MODEL_NN_PARALLEL_H_

#include <future>
#include <utility>

namespace mixmatch::nn {

// True inside a ParallelScope(true) on this thread.
bool ParallelEnabled();

// RAII: sets the calling thread's flag for its lifetime, restores the previous value after.
class ParallelScope {
 public:
  explicit ParallelScope(bool enabled);
  ~ParallelScope();
  ParallelScope(const ParallelScope&) = delete;
  ParallelScope& operator=(const ParallelScope&) = delete;

 private:
  bool previous_;
};

// Runs a() and b(): concurrently (b on a second thread) when ParallelEnabled(), else a then b.
// Both must touch disjoint data.
template <typename A, typename B>
void RunPair(A&& a, B&& b) {
  if (!ParallelEnabled()) {
    a();
    b();
    return;
  }
  auto f = std::async(std::launch::async, std::forward<B>(b));
  a();
  f.get();
}

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_PARALLEL_H_
