// Process-wide allocator tuning for training.
//
// Training allocates and frees matrices of 0.1-3 MB many times per batch (caches, gradients,
// temporaries). With glibc's default malloc, the top of the heap is trimmed back to the kernel
// after frees and regrown on the next batch, so every batch pays page faults and the kernel's
// zeroing of fresh pages: measured at about a third of the training CPU time on SBU (README,
// "Training speed"). TuneAllocatorForTraining keeps freed memory in the process instead
// (glibc: mallopt M_MMAP_THRESHOLD 32 MB, M_TRIM_THRESHOLD 1 GB, M_TOP_PAD 64 MB); memory
// use then stays at its peak. Results are unchanged (only where memory comes from).
//
// Thread safety: call once at program start, before other threads allocate. A no-op on other
// C libraries (and under sanitizers' allocators, which ignore mallopt).
#ifndef MIXMATCH_MODEL_NN_ALLOCATOR_H_
#define MIXMATCH_MODEL_NN_ALLOCATOR_H_

namespace mixmatch::nn {

// True when the settings were applied.
bool TuneAllocatorForTraining();

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_ALLOCATOR_H_
