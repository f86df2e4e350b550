// GCC 12 reports false -W(maybe-)uninitialized inside its own AVX-512 intrinsics when Eigen's
// kernels are inlined (GCC bug 105593); silenced before any header is read. Not about this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/checkpoint.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/util/file.h"
#include "model/util/json.h"

namespace mixmatch::nn {
namespace {

constexpr char kMetadataKey[] = "__metadata__";
// Dimensions and offsets must be exact in a double and far from overflow: 2^40.
constexpr double kMaxIndex = 1099511627776.0;

uint32_t FloatBits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}
float BitsFloat(uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

void PutLe(std::string* out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
uint64_t GetLe(const char* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i)
    v |= static_cast<uint64_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}

absl::Status Bad(const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat("safetensors: ", what));
}

// A JSON number that is a non-negative integer below 2^40.
bool AsIndex(const Json& j, int64_t* out) {
  if (!j.is_number()) return false;
  const double d = j.as_number();
  if (!(d >= 0 && d <= kMaxIndex) || std::floor(d) != d) return false;
  *out = static_cast<int64_t>(d);
  return true;
}

}  // namespace

uint16_t FloatToHalf(float f) {
  const uint32_t x = FloatBits(f);
  const uint32_t sign = (x >> 16) & 0x8000u;
  const uint32_t exp = (x >> 23) & 0xffu;
  uint32_t mant = x & 0x7fffffu;
  if (exp == 0xff) {  // inf or NaN (keep NaN quiet and non-zero)
    return static_cast<uint16_t>(sign | 0x7c00u | (mant != 0 ? 0x200u | (mant >> 13) : 0u));
  }
  const int e = static_cast<int>(exp) - 127 + 15;
  if (e >= 0x1f) return static_cast<uint16_t>(sign | 0x7c00u);  // overflow -> inf
  if (e <= 0) {                                                 // half subnormal or zero
    if (e < -10) return static_cast<uint16_t>(sign);            // below half the smallest subnormal
    mant |= 0x800000u;                                          // implicit leading one
    const int shift = 14 - e;                                   // 14..24
    uint32_t h = mant >> shift;
    const uint32_t rem = mant & ((1u << shift) - 1);
    const uint32_t halfway = 1u << (shift - 1);
    if (rem > halfway || (rem == halfway && (h & 1u))) ++h;  // may carry into the normals
    return static_cast<uint16_t>(sign | h);
  }
  uint32_t h = sign | (static_cast<uint32_t>(e) << 10) | (mant >> 13);
  const uint32_t rem = mant & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1u))) ++h;  // a carry may reach inf: correct
  return static_cast<uint16_t>(h);
}

float HalfToFloat(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1fu;
  const uint32_t mant = h & 0x3ffu;
  if (exp == 0) {
    const float v = std::ldexp(static_cast<float>(mant), -24);  // exact
    return sign != 0 ? -v : v;
  }
  if (exp == 0x1f) return BitsFloat(sign | 0x7f800000u | (mant << 13));
  return BitsFloat(sign | ((exp + 112) << 23) | (mant << 13));
}

const Mat* Checkpoint::Find(absl::string_view name) const {
  for (const auto& [n, m] : tensors) {
    if (n == name) return &m;
  }
  return nullptr;
}

absl::StatusOr<std::string> EncodeSafetensors(const Checkpoint& ckpt, DType dtype) {
  const int elem = dtype == DType::kF32 ? 4 : 2;
  Json header = Json::Object();
  Json meta = Json::Object();
  for (const auto& [k, v] : ckpt.metadata) meta.set(k, Json(v));
  if (ckpt.metadata.count(kFormatVersionKey) == 0) {
    meta.set(kFormatVersionKey, Json(absl::StrCat(kCheckpointFormatVersion)));
  }
  header.set(kMetadataKey, std::move(meta));
  std::set<std::string> seen;
  int64_t offset = 0;
  for (const auto& [name, m] : ckpt.tensors) {
    if (name.empty() || name == kMetadataKey || !seen.insert(name).second) {
      return Bad(absl::StrCat("bad or duplicate tensor name \"", name, "\""));
    }
    Json t = Json::Object();
    t.set("dtype", Json(dtype == DType::kF32 ? "F32" : "F16"));
    Json shape = Json::Array();
    shape.push_back(Json(static_cast<int64_t>(m.rows())));
    shape.push_back(Json(static_cast<int64_t>(m.cols())));
    t.set("shape", std::move(shape));
    const int64_t end = offset + static_cast<int64_t>(m.size()) * elem;
    Json offsets = Json::Array();
    offsets.push_back(Json(offset));
    offsets.push_back(Json(end));
    t.set("data_offsets", std::move(offsets));
    header.set(name, std::move(t));
    offset = end;
  }
  std::string json = header.Dump();
  while (json.size() % 8 != 0) json.push_back(' ');
  std::string out;
  out.reserve(8 + json.size() + static_cast<size_t>(offset));
  PutLe(&out, json.size(), 8);
  out += json;
  for (const auto& [name, m] : ckpt.tensors) {
    for (int64_t i = 0; i < m.size(); ++i) {
      if (dtype == DType::kF32) {
        PutLe(&out, FloatBits(m.data()[i]), 4);
      } else {
        PutLe(&out, FloatToHalf(m.data()[i]), 2);
      }
    }
  }
  return out;
}

absl::StatusOr<Checkpoint> DecodeSafetensors(absl::string_view bytes,
                                             const DecodeOptions& options) {
  if (bytes.size() < 8) {
    return absl::DataLossError(
        absl::StrFormat("safetensors: truncated: %d bytes, no header length", bytes.size()));
  }
  const uint64_t n = GetLe(bytes.data(), 8);
  if (n > options.max_header_bytes) {
    return Bad(
        absl::StrFormat("header length %d exceeds the limit %d", n, options.max_header_bytes));
  }
  if (n > bytes.size() - 8) {
    return absl::DataLossError(absl::StrFormat(
        "safetensors: truncated: header length %d but only %d bytes follow", n, bytes.size() - 8));
  }
  const absl::string_view data = bytes.substr(8 + n);
  absl::StatusOr<Json> header = Json::Parse(bytes.substr(8, n), options.max_json_depth);
  if (!header.ok()) return Bad(absl::StrCat("header is not JSON: ", header.status().message()));
  if (!header->is_object()) return Bad("header is not a JSON object");

  struct Range {
    int64_t begin, end;
    std::string name;
  };
  std::vector<Range> ranges;
  Checkpoint ckpt;
  for (const auto& [name, t] : header->members()) {
    if (name == kMetadataKey) {
      if (!t.is_object()) return Bad("__metadata__ is not an object");
      for (const auto& [k, v] : t.members()) {
        if (!v.is_string()) return Bad(absl::StrCat("metadata \"", k, "\" is not a string"));
        ckpt.metadata[k] = v.as_string();
      }
      continue;
    }
    const std::string where = absl::StrCat("tensor \"", name, "\": ");
    if (!t.is_object()) return Bad(where + "entry is not an object");
    const Json* dtype = t.find("dtype");
    const Json* shape = t.find("shape");
    const Json* offsets = t.find("data_offsets");
    if (dtype == nullptr || shape == nullptr || offsets == nullptr) {
      return Bad(where + "needs dtype, shape and data_offsets");
    }
    if (!dtype->is_string()) return Bad(where + "dtype is not a string");
    int elem;
    if (dtype->as_string() == "F32") {
      elem = 4;
    } else if (dtype->as_string() == "F16") {
      elem = 2;
    } else {
      return Bad(where + "unsupported dtype " + dtype->as_string());
    }
    if (!shape->is_array() || shape->items().size() > 2) {
      return Bad(where + "shape must be an array of rank <= 2");
    }
    int64_t dims[2] = {1, 1};
    const size_t rank = shape->items().size();
    for (size_t i = 0; i < rank; ++i) {
      if (!AsIndex(shape->items()[i], &dims[2 - rank + i])) {
        return Bad(where + "shape has a negative, fractional or huge dimension");
      }
    }
    if (!offsets->is_array() || offsets->items().size() != 2) {
      return Bad(where + "data_offsets must be [begin, end]");
    }
    int64_t begin, end;
    if (!AsIndex(offsets->items()[0], &begin) || !AsIndex(offsets->items()[1], &end)) {
      return Bad(where + "data_offsets are not non-negative integers");
    }
    if (begin > end) return Bad(where + "data_offsets reversed");
    if (static_cast<uint64_t>(end) > data.size()) {
      return absl::DataLossError(absl::StrFormat(
          "safetensors: %sdata_offsets end %d beyond the %d data bytes (truncated file?)", where,
          end, data.size()));
    }
    // dims < 2^40 each; compare without overflow: rows * cols * elem == end - begin.
    const int64_t bytes_len = end - begin;
    if (dims[0] != 0 &&
        (dims[1] > bytes_len / elem / dims[0] || dims[0] * dims[1] * elem != bytes_len)) {
      return Bad(where + "shape does not match the size of its data");
    }
    if (dims[0] == 0 && bytes_len != 0) return Bad(where + "shape does not match its data");
    ranges.push_back({begin, end, name});
    Mat m(dims[0], dims[1]);
    const char* p = data.data() + begin;
    for (int64_t i = 0; i < m.size(); ++i) {
      m.data()[i] = elem == 4 ? BitsFloat(static_cast<uint32_t>(GetLe(p + 4 * i, 4)))
                              : HalfToFloat(static_cast<uint16_t>(GetLe(p + 2 * i, 2)));
    }
    ckpt.tensors.emplace_back(name, std::move(m));
  }
  std::sort(ranges.begin(), ranges.end(),
            [](const Range& a, const Range& b) { return a.begin < b.begin; });
  for (size_t i = 1; i < ranges.size(); ++i) {
    if (ranges[i].begin < ranges[i - 1].end) {
      return Bad(absl::StrCat("tensors \"", ranges[i - 1].name, "\" and \"", ranges[i].name,
                              "\" overlap"));
    }
  }
  return ckpt;
}

absl::Status WriteCheckpoint(const std::string& path, const Checkpoint& ckpt, DType dtype) {
  absl::StatusOr<std::string> bytes = EncodeSafetensors(ckpt, dtype);
  if (!bytes.ok()) return bytes.status();
  return WriteFileAtomic(path, *bytes);
}

absl::StatusOr<Checkpoint> ReadCheckpoint(const std::string& path, const DecodeOptions& options) {
  absl::StatusOr<std::string> bytes = ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  return DecodeCheckpoint(*bytes, path, options);
}

absl::StatusOr<Checkpoint> DecodeCheckpoint(absl::string_view bytes, absl::string_view path,
                                            const DecodeOptions& options) {
  absl::StatusOr<Checkpoint> ckpt = DecodeSafetensors(bytes, options);
  if (!ckpt.ok()) {
    return absl::Status(ckpt.status().code(), absl::StrCat(path, ": ", ckpt.status().message()));
  }
  auto it = ckpt->metadata.find(kFormatVersionKey);
  int version = 0;
  if (it == ckpt->metadata.end() || !absl::SimpleAtoi(it->second, &version) || version < 1) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": not a mixmatch checkpoint (no valid format_version)"));
  }
  if (version > kCheckpointFormatVersion) {
    return absl::FailedPreconditionError(
        absl::StrFormat("%s: format_version %d is newer than this build (%d)", path, version,
                        kCheckpointFormatVersion));
  }
  return ckpt;
}

}  // namespace mixmatch::nn
