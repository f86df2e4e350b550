#include "model/nn/allocator.h"

#include <cstdlib>  // defines __GLIBC__ on glibc

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace mixmatch::nn {

bool TuneAllocatorForTraining() {
#if defined(__GLIBC__)
  // 32 MB is glibc's largest accepted mmap threshold on 64-bit (HEAP_MAX_SIZE / 2).
  const bool a = mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1;
  const bool b = mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1;
  const bool c = mallopt(M_TOP_PAD, 64 << 20) == 1;
  return a && b && c;
#else
  return false;
#endif
}

}  // namespace mixmatch::nn
