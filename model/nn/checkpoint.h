// Checkpoints in the safetensors layout, and IEEE half-precision conversion.
//
// File layout (https://huggingface.co/docs/safetensors):
//   bytes [0, 8)        u64 little-endian N = header length
//   bytes [8, 8 + N)    JSON header, space-padded to a multiple of 8:
//                       {"__metadata__": {string: string},
//                        "<name>": {"dtype": "F32" | "F16", "shape": [rows, cols],
//                                   "data_offsets": [begin, end]}, ...}
//   bytes [8 + N, ...)  raw little-endian data; offsets are relative to this point
// Every tensor of the engine is 2-D (biases are (1, n)); on reading, shape [] means (1, 1) and
// [n] means (1, n). The metadata holds "format_version" (kCheckpointFormatVersion) and, by
// convention, "config": the model configuration as JSON, so that a server rebuilds the
// architecture from the file alone.
//
// Reading a checkpoint with numpy alone (for the README):
//
//   import json, struct, numpy as np
//   def read_checkpoint(path):
//       with open(path, "rb") as f:
//           buf = f.read()
//       (n,) = struct.unpack("<Q", buf[:8])
//       header = json.loads(buf[8:8 + n])
//       meta = header.pop("__metadata__", {})
//       data = buf[8 + n:]
//       dtypes = {"F32": "<f4", "F16": "<f2"}
//       tensors = {}
//       for name, t in header.items():
//           b, e = t["data_offsets"]
//           a = np.frombuffer(data[b:e], dtype=dtypes[t["dtype"]])
//           tensors[name] = a.reshape(t["shape"]).astype(np.float32)
//       return meta, tensors
//   meta, tensors = read_checkpoint("generator.safetensors")
//   config = json.loads(meta["config"])
#ifndef MIXMATCH_MODEL_NN_CHECKPOINT_H_
#define MIXMATCH_MODEL_NN_CHECKPOINT_H_

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/nn/tensor.h"

namespace mixmatch::nn {

inline constexpr int kCheckpointFormatVersion = 1;
inline constexpr char kFormatVersionKey[] = "format_version";

enum class DType { kF32, kF16 };

// IEEE 754 binary16 <-> binary32. FloatToHalf rounds to nearest, ties to even; overflow gives
// infinity, NaN stays NaN (quiet); subnormals are handled exactly. HalfToFloat is exact.
uint16_t FloatToHalf(float f);
float HalfToFloat(uint16_t h);

// An in-memory checkpoint: named float tensors (in file order) and string metadata.
struct Checkpoint {
  std::map<std::string, std::string> metadata;
  std::vector<std::pair<std::string, Mat>> tensors;

  // nullptr when absent.
  const Mat* Find(absl::string_view name) const;
  void Add(std::string name, Mat value) { tensors.emplace_back(std::move(name), std::move(value)); }
};

// Serialises to safetensors bytes. Adds format_version to the metadata when absent.
// InvalidArgument on duplicate or empty names or a name equal to "__metadata__".
absl::StatusOr<std::string> EncodeSafetensors(const Checkpoint& ckpt, DType dtype);

struct DecodeOptions {
  // Headers larger than this are refused before anything is allocated (safetensors' own
  // limit is 100 MB).
  uint64_t max_header_bytes = 100 << 20;  // default 100 MiB
  // JSON nesting allowed in the header (the format needs 3).
  int max_json_depth = 8;
};

// Parses safetensors bytes. Never crashes on hostile input: a truncated file, a header length
// beyond the file or above the limit, a non-JSON or wrongly typed header, an unknown dtype, a
// shape of rank > 2 or with negative / non-integer dimensions, offsets out of range, reversed
// or overlapping, a shape that disagrees with its byte range, duplicate names, or
// non-string metadata all return InvalidArgument or DataLoss (truncation).
absl::StatusOr<Checkpoint> DecodeSafetensors(absl::string_view bytes,
                                             const DecodeOptions& options = {});

// File helpers: write atomically (temporary file + rename); read, decode and check that
// format_version is present and not newer than kCheckpointFormatVersion (FailedPrecondition).
absl::Status WriteCheckpoint(const std::string& path, const Checkpoint& ckpt, DType dtype);
absl::StatusOr<Checkpoint> ReadCheckpoint(const std::string& path,
                                          const DecodeOptions& options = {});
// ReadCheckpoint on bytes already read (e.g. hashed first); `path` names them in errors.
absl::StatusOr<Checkpoint> DecodeCheckpoint(absl::string_view bytes, absl::string_view path,
                                            const DecodeOptions& options = {});

}  // namespace mixmatch::nn

#endif  // MIXMATCH_MODEL_NN_CHECKPOINT_H_
