#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model/nn/checkpoint.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>

#include "gtest/gtest.h"
#include "model/nn/params.h"

namespace mixmatch::nn {
namespace {

Checkpoint Sample() {
  Checkpoint c;
  c.metadata["config"] = R"({"units": 4})";
  Mat a(2, 3), b(1, 4);
  a << 1.5f, -2.25f, 3e-5f, 65504.0f, -0.0f, 1.0f / 3.0f;
  b << 0.1f, 7.0f, -1e-8f, 123.456f;
  c.Add("layer/w", a);
  c.Add("layer/b", b);
  return c;
}

// A file from a raw header string and data bytes.
std::string Raw(const std::string& header, const std::string& data, int64_t length = -1) {
  std::string out;
  const uint64_t n = length >= 0 ? static_cast<uint64_t>(length) : header.size();
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((n >> (8 * i)) & 0xff));
  return out + header + data;
}

TEST(HalfTest, EveryHalfRoundTripsThroughFloat) {
  for (uint32_t h = 0; h < 65536; ++h) {
    const float f = HalfToFloat(static_cast<uint16_t>(h));
    if (std::isnan(f)) {
      EXPECT_TRUE(std::isnan(HalfToFloat(FloatToHalf(f))));
      continue;
    }
    EXPECT_EQ(FloatToHalf(f), h) << h;
  }
}

TEST(HalfTest, RoundsToNearestEven) {
  EXPECT_EQ(FloatToHalf(1.0f), 0x3c00);
  EXPECT_EQ(FloatToHalf(65504.0f), 0x7bff);  // largest half
  EXPECT_EQ(FloatToHalf(65520.0f), 0x7c00);  // halfway to 65536 -> even -> inf
  EXPECT_EQ(FloatToHalf(1e10f), 0x7c00);
  EXPECT_EQ(FloatToHalf(-std::numeric_limits<float>::infinity()), 0xfc00);
  EXPECT_EQ(FloatToHalf(1.0f + 1.0f / 2048), 0x3c00);     // tie between 1 and 1+2^-10 -> even
  EXPECT_EQ(FloatToHalf(1.0f + 3.0f / 2048), 0x3c02);     // tie -> even (up)
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -24)), 0x0001);  // smallest subnormal
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -25)), 0x0000);  // tie -> even (zero)
  EXPECT_EQ(FloatToHalf(std::ldexp(1.5f, -25)), 0x0001);
  EXPECT_EQ(FloatToHalf(std::ldexp(3.0f, -25)), 0x0002);  // tie 1.5 subnormal -> even 2
  EXPECT_TRUE(std::isnan(HalfToFloat(FloatToHalf(std::numeric_limits<float>::quiet_NaN()))));
  // Against brute force: the result is a nearest half, ties to an even mantissa.
  uint32_t seed = 12345;
  for (int k = 0; k < 20000; ++k) {
    seed = seed * 1664525u + 1013904223u;
    float f;
    uint32_t bits = (seed & 0x807fffffu) | ((102u + (seed >> 8) % 41u) << 23);  // |f| < 2^16
    std::memcpy(&f, &bits, 4);
    if (std::abs(f) >= 65520.0f) continue;  // rounds to infinity, checked above
    const uint16_t h = FloatToHalf(f);
    const double err = std::abs(static_cast<double>(HalfToFloat(h)) - f);
    for (int d : {-1, 1}) {
      const uint16_t n = static_cast<uint16_t>(h + d);
      if ((n & 0x7c00) == 0x7c00) continue;
      const double e2 = std::abs(static_cast<double>(HalfToFloat(n)) - f);
      EXPECT_TRUE(err < e2 || (err == e2 && (h & 1) == 0)) << f;
    }
  }
}

TEST(CheckpointTest, F32RoundTripIsExact) {
  const Checkpoint c = Sample();
  absl::StatusOr<std::string> bytes = EncodeSafetensors(c, DType::kF32);
  ASSERT_TRUE(bytes.ok());
  absl::StatusOr<Checkpoint> back = DecodeSafetensors(*bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->tensors.size(), 2u);
  EXPECT_EQ(back->tensors[0].first, "layer/w");
  EXPECT_EQ(back->tensors[0].second, c.tensors[0].second);
  EXPECT_EQ(back->tensors[1].second, c.tensors[1].second);
  EXPECT_EQ(back->metadata.at("config"), c.metadata.at("config"));
  EXPECT_EQ(back->metadata.at(kFormatVersionKey), "1");
  // Header length is a multiple of 8 (safetensors alignment).
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i)
    n |= static_cast<uint64_t>(static_cast<unsigned char>((*bytes)[i])) << (8 * i);
  EXPECT_EQ(n % 8, 0u);
  EXPECT_EQ(bytes->size(), 8 + n + 4 * 10);
}

TEST(CheckpointTest, F16RoundTripWithinHalfPrecision) {
  const Checkpoint c = Sample();
  absl::StatusOr<std::string> bytes = EncodeSafetensors(c, DType::kF16);
  ASSERT_TRUE(bytes.ok());
  absl::StatusOr<Checkpoint> back = DecodeSafetensors(*bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  for (int k = 0; k < 2; ++k) {
    const Mat& a = c.tensors[k].second;
    const Mat& b = back->tensors[k].second;
    for (int64_t i = 0; i < a.size(); ++i) {
      // Half keeps 11 significant bits: relative error <= 2^-11 for normals; absolute error
      // <= 2^-25 below the normal range (6.1e-5).
      EXPECT_LE(std::abs(a.data()[i] - b.data()[i]),
                std::max(std::abs(a.data()[i]) * std::ldexp(1.0f, -11), std::ldexp(1.0f, -25)))
          << a.data()[i];
    }
  }
}

TEST(CheckpointTest, FileRoundTripAndVersionCheck) {
  const std::string path = ::testing::TempDir() + "/nn_ckpt_test.safetensors";
  ASSERT_TRUE(WriteCheckpoint(path, Sample(), DType::kF32).ok());
  absl::StatusOr<Checkpoint> back = ReadCheckpoint(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->tensors[0].second, Sample().tensors[0].second);

  Checkpoint newer = Sample();
  newer.metadata[kFormatVersionKey] = "99";
  ASSERT_TRUE(WriteCheckpoint(path, newer, DType::kF32).ok());
  EXPECT_EQ(ReadCheckpoint(path).status().code(), absl::StatusCode::kFailedPrecondition);

  // A foreign safetensors file without format_version.
  FILE* f = std::fopen(path.c_str(), "wb");
  const std::string raw =
      Raw(R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", std::string(4, '\0'));
  std::fwrite(raw.data(), 1, raw.size(), f);
  std::fclose(f);
  EXPECT_TRUE(DecodeSafetensors(raw).ok());
  EXPECT_EQ(ReadCheckpoint(path).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(ReadCheckpoint(path + ".missing").status().code(), absl::StatusCode::kNotFound);
  std::remove(path.c_str());
}

TEST(CheckpointTest, AcceptsRankZeroAndOneAndEmptyTensors) {
  const std::string raw = Raw(R"({"s":{"dtype":"F32","shape":[],"data_offsets":[0,4]},)"
                              R"("v":{"dtype":"F16","shape":[2],"data_offsets":[4,8]},)"
                              R"("e":{"dtype":"F32","shape":[0,3],"data_offsets":[8,8]}})",
                              std::string("\x00\x00\x80\x3f\x00\x3c\x00\xc0", 8));
  absl::StatusOr<Checkpoint> c = DecodeSafetensors(raw);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->Find("s")->rows(), 1);
  EXPECT_EQ((*c->Find("s"))(0, 0), 1.0f);
  EXPECT_EQ(c->Find("v")->cols(), 2);
  EXPECT_EQ((*c->Find("v"))(0, 1), -2.0f);
  EXPECT_EQ(c->Find("e")->size(), 0);
}

struct Malformed {
  const char* what;
  std::string bytes;
};

TEST(CheckpointTest, EveryMalformedFileReturnsAnError) {
  const std::string d8(8, '\0');
  const std::string ok_t = R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]})";
  const std::vector<Malformed> cases = {
      {"empty file", ""},
      {"shorter than the length field", std::string("\x05\x00\x00", 3)},
      {"header length beyond the file", Raw("{}", "", 1000)},
      {"huge header length", Raw("{}", "", std::numeric_limits<int64_t>::max())},
      {"header length just above the limit", Raw("{}", "", (100 << 20) + 1)},
      {"non-JSON header", Raw("{not json", d8)},
      {"header cut inside the JSON", Raw("{\"a\":{\"dtype\"", "")},
      {"header is an array", Raw("[1,2]", "")},
      {"entry is not an object", Raw(R"({"a":3})", d8)},
      {"missing data_offsets", Raw(R"({"a":{"dtype":"F32","shape":[2]}})", d8)},
      {"missing dtype", Raw(R"({"a":{"shape":[2],"data_offsets":[0,8]}})", d8)},
      {"unknown dtype", Raw(R"({"a":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})", d8)},
      {"dtype not a string", Raw(R"({"a":{"dtype":4,"shape":[2],"data_offsets":[0,8]}})", d8)},
      {"shape/offset size mismatch",
       Raw(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", d8)},
      {"F16 size mismatch", Raw(R"({"a":{"dtype":"F16","shape":[2],"data_offsets":[0,8]}})", d8)},
      {"offsets beyond the data",
       Raw(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", d8)},
      {"truncated data", Raw("{" + ok_t + "}", d8.substr(0, 5))},
      {"reversed offsets", Raw(R"({"a":{"dtype":"F32","shape":[0],"data_offsets":[8,0]}})", d8)},
      {"overlapping tensors", Raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                                  R"("b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                                  d8)},
      {"negative dimension", Raw(R"({"a":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", d8)},
      {"fractional dimension",
       Raw(R"({"a":{"dtype":"F32","shape":[1.5],"data_offsets":[0,8]}})", d8)},
      {"huge dimensions that overflow when multiplied",
       Raw(R"({"a":{"dtype":"F32","shape":[1099511627776,1099511627776],"data_offsets":[0,8]}})",
           d8)},
      {"dimension beyond 2^40",
       Raw(R"({"a":{"dtype":"F32","shape":[1e300],"data_offsets":[0,8]}})", d8)},
      {"rank 3", Raw(R"({"a":{"dtype":"F32","shape":[1,1,2],"data_offsets":[0,8]}})", d8)},
      {"shape not an array", Raw(R"({"a":{"dtype":"F32","shape":2,"data_offsets":[0,8]}})", d8)},
      {"one offset", Raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8]}})", d8)},
      {"negative offset", Raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[-8,0]}})", d8)},
      {"metadata not an object", Raw(R"({"__metadata__":[],)" + ok_t + "}", d8)},
      {"metadata value not a string", Raw(R"({"__metadata__":{"v":1},)" + ok_t + "}", d8)},
      {"duplicate tensor name", Raw("{" + ok_t + "," + ok_t + "}", d8)},
      {"deeply nested header", Raw(std::string(200, '[') + std::string(200, ']'), "")},
  };
  for (const Malformed& m : cases) {
    absl::StatusOr<Checkpoint> c = DecodeSafetensors(m.bytes);
    EXPECT_FALSE(c.ok()) << m.what;
  }
  // A valid file cut at every length, and with every byte of its header corrupted, never
  // crashes (the sanitizer build checks for out-of-bounds reads here).
  const std::string good = *EncodeSafetensors(Sample(), DType::kF16);
  for (size_t len = 0; len < good.size(); ++len) {
    EXPECT_FALSE(DecodeSafetensors(good.substr(0, len)).ok()) << "cut at " << len;
  }
  for (size_t i = 0; i < good.size(); ++i) {
    for (int x : {0x00, 0xff, 0x22, 0x39, 0x2d}) {  // NUL, 0xff, '"', '9', '-'
      std::string bad = good;
      bad[i] = static_cast<char>(x);
      (void)DecodeSafetensors(bad);  // may or may not parse; must not crash
    }
  }
}

TEST(CheckpointTest, EncodeRejectsBadNames) {
  Checkpoint c = Sample();
  c.Add("layer/w", Mat::Zero(1, 1));
  EXPECT_FALSE(EncodeSafetensors(c, DType::kF32).ok());
  Checkpoint d;
  d.Add("__metadata__", Mat::Zero(1, 1));
  EXPECT_FALSE(EncodeSafetensors(d, DType::kF32).ok());
}

TEST(CheckpointTest, RegistryLoadChecksNamesAndShapes) {
  Mat w = Mat::Constant(2, 3, 1.0f), gw, b = Mat::Constant(1, 4, 2.0f), gb;
  ParamRegistry reg;
  ASSERT_TRUE(reg.Add("layer/w", &w, &gw).ok());
  ASSERT_TRUE(reg.Add("layer/b", &b, &gb).ok());
  EXPECT_FALSE(reg.Add("layer/b", &b, &gb).ok());  // duplicate
  ASSERT_TRUE(reg.LoadFrom(Sample()).ok());
  EXPECT_EQ(w, Sample().tensors[0].second);

  Mat extra = Mat::Zero(1, 1), gextra;
  ParamRegistry reg2;
  ASSERT_TRUE(reg2.Add("layer/w", &w, &gw).ok());
  ASSERT_TRUE(reg2.Add("other", &extra, &gextra).ok());
  const Mat before = w;
  EXPECT_EQ(reg2.LoadFrom(Sample()).code(), absl::StatusCode::kNotFound);

  Mat wrong = Mat::Zero(3, 2), gwrong;
  ParamRegistry reg3;
  ASSERT_TRUE(reg3.Add("layer/w", &wrong, &gwrong).ok());
  EXPECT_EQ(reg3.LoadFrom(Sample()).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(wrong, Mat::Zero(3, 2));  // untouched on failure
}

}  // namespace
}  // namespace mixmatch::nn
