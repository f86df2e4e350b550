// Shared helpers of the libFuzzer targets: tiny models written as real checkpoints (built once
// per process, in LLVMFuzzerInitialize), the shipped model's folder, a splitter of one fuzz
// input into several messages, and the seed-writing mode that scripts/fuzz.sh uses.
//
// Thread safety: none needed; libFuzzer calls a target from one thread.
#ifndef MIXMATCH_FUZZ_FUZZ_UTIL_H_
#define MIXMATCH_FUZZ_FUZZ_UTIL_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "model/nn/checkpoint.h"
#include "server/model_registry.h"

namespace mixmatch::fuzz {

// A fresh empty folder /tmp/mixmatch_fuzz_<name>_<pid>, removed when the process exits.
std::string TempDir(const std::string& name);

// Tiny generators (hidden 6, random weights, 15 SBU joints, 6 classes), as the server tests'.
//   kMetric: online, metres, robust heading, exact bones (model version 2's geometry).
//   kRaw: online with lookahead 1, SBU raw units, the reference heading (version 1's).
//   kOffline: offline (bidirectional), raw units: Generate only, not streamable.
//   kAxis: kMetric facing the follower (heading axis, version 3's): needs follower_start.
enum class TinyKind { kMetric, kRaw, kOffline, kAxis };
nn::Checkpoint TinyCheckpoint(TinyKind kind);
// Writes the checkpoint as <root>/<name>/<version>/model.safetensors (+ card.md); returns the
// version folder. Aborts on failure (a broken fuzz set-up, not a finding).
std::string WriteTinyModel(const std::string& root, const std::string& name,
                           const std::string& version, TinyKind kind);
// LoadModelVersion of a tiny model written once per process and kind.
std::shared_ptr<const server::LoadedModel> TinyModel(TinyKind kind);

// Loads the generator of `ckpt` as the server does (serving::LoadGenerator, a GeneratorStepper for
// an online model) and runs three frames through GeneratorForward and the stepper. Errors
// return quietly; memory errors, undefined behaviour and hangs are the findings.
void ExerciseGenerator(const nn::Checkpoint& ckpt);

// The shipped default model's folder (models/sbu-online/6 of the source tree).
std::string ShippedModelDir();

// Splits a fuzz input into messages: each is a 2-byte little-endian length and that many
// bytes; a length beyond the end takes the rest. At most `max_messages`.
std::vector<absl::string_view> SplitMessages(const uint8_t* data, size_t size, size_t max_messages);
// The inverse, for writing seeds.
std::string JoinMessages(const std::vector<std::string>& messages);

// Seed-writing mode: when $MIXMATCH_FUZZ_WRITE_SEEDS names a folder, calls `write` with it and
// exits (0 on success). scripts/fuzz.sh uses it to add seeds that only the project's own code
// can make (tiny checkpoints, serialised protos). Call from LLVMFuzzerInitialize.
void MaybeWriteSeeds(const std::function<bool(const std::string& dir)>& write);
// Writes one seed file; false on failure.
bool WriteSeed(const std::string& dir, const std::string& name, absl::string_view bytes);

// Silences protobuf's log lines (every string field with invalid UTF-8 logs one, which buries
// libFuzzer's output). Call from LLVMFuzzerInitialize.
void QuietProtobufLogs();

// Aborts with a message when `ok` is false: a set-up failure in LLVMFuzzerInitialize.
void Require(bool ok, absl::string_view what);

}  // namespace mixmatch::fuzz

#endif  // MIXMATCH_FUZZ_FUZZ_UTIL_H_
