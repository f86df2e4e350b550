// Benchmarks of the nn engine at the reference sizes, each next to the Eigen GEMM rate of the
// same matrix shapes ("gemm" rows run exactly the GEMMs of the layer and nothing else).
//
//   ninja -C build nn_bench && ./build/bench/nn_bench [--benchmark_min_time=0.3]
//
// FLOPs counted are the layer's GEMM FLOPs (2 m n k per product); element-wise work (gates,
// attention scores) is extra time not credited, so "fused / gemm" is the fraction of the GEMM
// rate the layer reaches. Eigen runs single-threaded (the library is built without OpenMP).
// A summary table printed at the end pairs every layer with its GEMM-only row.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 + Eigen AVX-512, see dense.cc
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "benchmark/benchmark.h"
#include "model/gan/generator.h"
#include "model/gan/generator_stepper.h"
#include "model/nn/attention_decoder.h"
#include "model/nn/causal_core.h"
#include "model/nn/lstm.h"
#include "model/nn/packed.h"

namespace mixmatch::nn {
namespace {

constexpr int kT = 46, kB = 16;

Mat Random(int64_t r, int64_t c, Rng* rng) {
  Mat m(r, c);
  UniformInit(&m, -0.5, 0.5, rng);
  return m;
}

void SetFlops(benchmark::State& state, double flops) {
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// --- Machine GEMM rate -----------------------------------------------------------------------
void BM_Gemm(benchmark::State& state) {
  const int64_t m = state.range(0), k = state.range(1), n = state.range(2);
  Rng rng(1);
  const Mat a = Random(m, k, &rng), b = Random(k, n, &rng);
  Mat c(m, n);
  for (auto _ : state) {
    c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
  }
  SetFlops(state, 2.0 * m * k * n);
}

// The same product with the weights packed once (nn::PackedMatrix, the steppers' GEMMs).
void BM_PackedGemm(benchmark::State& state) {
  const int64_t m = state.range(0), k = state.range(1), n = state.range(2);
  Rng rng(1);
  const Mat a = Random(m, k, &rng), b = Random(k, n, &rng);
  const PackedMatrix packed(b);
  Mat c(m, n);
  for (auto _ : state) {
    packed.Multiply(a, &c);
    benchmark::DoNotOptimize(c.data());
  }
  SetFlops(state, 2.0 * m * k * n);
}

// --- LSTM forward + backward ----------------------------------------------------------------
struct LstmShape {
  int in, hidden, count;  // count = number of one-direction LSTMs of this shape
};

double LstmFlops(const LstmShape& s) {
  // Forward (T*B, C+H) x (C+H, 4H); backward twice that (input and weight gradients).
  return s.count * 3.0 * 2.0 * kT * kB * (s.in + s.hidden) * 4.0 * s.hidden;
}

void LstmGemmsOnly(const LstmParams<float>& p, const Mat& x, Mat* g, Mat* hs, Mat* dz,
                   LstmParams<float>* grads, Mat* dx) {
  const int H = p.hidden();
  g->noalias() = x * p.wx;
  for (int t = 0; t < kT; ++t) {
    g->middleRows(t * kB, kB).noalias() += hs->middleRows(t * kB, kB) * p.wh;
  }
  Mat dh(kB, H);
  for (int t = kT - 1; t >= 0; --t) {
    dh.noalias() = dz->middleRows(t * kB, kB) * p.wh.transpose();
    grads->wh.noalias() += hs->middleRows(t * kB, kB).transpose() * dz->middleRows(t * kB, kB);
  }
  grads->wx.noalias() += x.transpose() * *dz;
  dx->noalias() = *dz * p.wx.transpose();
  benchmark::DoNotOptimize(dh.data());
}

void BM_Lstm(benchmark::State& state, std::vector<LstmShape> shapes, bool fused) {
  Rng rng(2);
  struct One {
    LstmParams<float> p, g;
    Mat x, y, dy, dx, gates, hs, dz;
    LstmCache<float> cache;
  };
  std::vector<One> ls;
  for (const auto& s : shapes) {
    for (int i = 0; i < s.count; ++i) {
      One o;
      o.p = LstmParams<float>::Init(s.in, s.hidden, &rng);
      o.g = LstmParams<float>::Zeros(s.in, s.hidden);
      o.x = Random(kT * kB, s.in, &rng);
      o.dy = Random(kT * kB, s.hidden, &rng);
      o.gates = Mat(kT * kB, 4 * s.hidden);
      o.hs = Random(kT * kB, s.hidden, &rng);
      o.dz = Random(kT * kB, 4 * s.hidden, &rng);
      o.dx = Mat(kT * kB, s.in);
      ls.push_back(std::move(o));
    }
  }
  const std::vector<int> lengths(kB, kT);
  for (auto _ : state) {
    for (One& o : ls) {
      if (fused) {
        (void)LstmForward<float>(o.p, o.x, lengths, nullptr, nullptr, &o.y, &o.cache);
        LstmBackward<float>(o.p, o.x, o.cache, o.dy, nullptr, nullptr, &o.g, &o.dx, nullptr,
                            nullptr);
      } else {
        LstmGemmsOnly(o.p, o.x, &o.gates, &o.hs, &o.dz, &o.g, &o.dx);
      }
      benchmark::DoNotOptimize(o.dx.data());
    }
  }
  double flops = 0;
  for (const auto& s : shapes) flops += LstmFlops(s);
  SetFlops(state, flops);
}

// --- Attention decoder forward + backward (global attention, as the reference) ---------------
constexpr int kE = 480, kD = 480, kA = 480;

double DecoderFlops() {
  const double fwd = 2.0 * kT * kB * kE * kA +                                   // keys
                     kT * 2.0 * kB * (kD * kA + kD * 4.0 * kD + kE * 4.0 * kD);  // q, z
  return 3 * fwd;
}

void BM_Decoder(benchmark::State& state, bool fused) {
  Rng rng(3);
  const AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Init(kE, kD, kA, &rng);
  AttentionDecoderParams<float> g = AttentionDecoderParams<float>::Zeros(kE, kD, kA);
  const Mat enc = Random(kT * kB, kE, &rng), dy = Random(kT * kB, kD, &rng);
  const std::vector<int> lengths(kB, kT);
  Mat y, denc;
  AttentionDecoderCache<float> cache;
  Mat uh(kT * kB, kA), s = Random(kB, kD, &rng), q(kB, kA), z(kB, 4 * kD),
                       ctx = Random(kB, kE, &rng), dz = Random(kB, 4 * kD, &rng), ds(kB, kD),
                       dctx(kB, kE), dq = Random(kB, kA, &rng), duh = Random(kT * kB, kA, &rng);
  for (auto _ : state) {
    if (fused) {
      (void)AttentionDecoderForward<float>(p, {}, enc, lengths, nullptr, nullptr, &y, &cache);
      AttentionDecoderBackward<float>(p, enc, cache, dy, &g, &denc, nullptr, nullptr);
    } else {
      uh.noalias() = enc * p.ua;
      for (int t = 0; t < kT; ++t) {
        q.noalias() = s * p.wa;
        z.noalias() = s * p.us;
        z.noalias() += ctx * p.cc;
      }
      for (int t = 0; t < kT; ++t) {
        ds.noalias() = dz * p.us.transpose();
        g.us.noalias() += s.transpose() * dz;
        g.cc.noalias() += ctx.transpose() * dz;
        dctx.noalias() = dz * p.cc.transpose();
        g.wa.noalias() += s.transpose() * dq;
        ds.noalias() += dq * p.wa.transpose();
      }
      g.ua.noalias() += enc.transpose() * duh;
      denc.noalias() = duh * p.ua.transpose();
    }
    benchmark::DoNotOptimize(denc.data());
  }
  SetFlops(state, DecoderFlops());
}

// --- Streaming: decoder step and the causal core's batched step -----------------------------
CausalCoreConfig ReferenceCore() { return CausalCoreConfig{}; }  // 6 streams, 480, W = 10

double CoreStepFlops(const CausalCoreConfig& c) {
  double f = 0;
  for (int d : c.stream_dims) {
    f += 2.0 * d * c.dense_dim + 2.0 * (c.dense_dim + c.encoder_units) * 4 * c.encoder_units;
  }
  const double E = c.enc_dim(), D = c.decoder_units, A = c.attn_dim;
  f += 2 * E * A + 2 * D * (A + 4 * D) + 2 * E * 4 * D + 2 * D * c.out_dim;
  return f;
}

void BM_CoreStep(benchmark::State& state, int n, bool fused) {
  const CausalCoreConfig c = ReferenceCore();
  Rng rng(4);
  const CausalCoreParams<float> p = CausalCoreParams<float>::Init(c, &rng);
  absl::StatusOr<CausalCoreStepper> stepper = CausalCoreStepper::Create(p, c);
  std::vector<CausalCoreState> states(n, stepper->InitialState());
  std::vector<CausalCoreState*> ptrs;
  for (auto& s : states) ptrs.push_back(&s);
  std::vector<Mat> frames;
  for (int d : c.stream_dims) frames.push_back(Random(n, d, &rng));
  CausalCoreScratch scratch;
  Mat y;
  // GEMM-only operands of the same shapes.
  struct G {
    Mat a, b, c;
  };
  std::vector<G> gemms;
  auto add = [&](int k, int m) {
    gemms.push_back({Random(n, k, &rng), Random(k, m, &rng), Mat(n, m)});
  };
  for (int d : c.stream_dims) {
    add(d, c.dense_dim);
    add(c.dense_dim + c.encoder_units, 4 * c.encoder_units);
  }
  add(c.enc_dim(), c.attn_dim);
  add(c.decoder_units, c.attn_dim + 4 * c.decoder_units);
  add(c.enc_dim(), 4 * c.decoder_units);
  add(c.decoder_units, c.out_dim);
  for (auto _ : state) {
    if (fused) {
      (void)stepper->StepBatch(frames, ptrs, &scratch, &y);
      benchmark::DoNotOptimize(y.data());
    } else {
      for (G& g : gemms) {
        g.c.noalias() = g.a * g.b;
        benchmark::DoNotOptimize(g.c.data());
      }
    }
  }
  SetFlops(state, n * CoreStepFlops(c));
  state.counters["time/stream"] = benchmark::Counter(
      n, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

void BM_DecoderStep(benchmark::State& state, bool fused) {
  Rng rng(5);
  const AttentionDecoderParams<float> p = AttentionDecoderParams<float>::Init(kE, kD, kA, &rng);
  absl::StatusOr<DecoderStepper> stepper = DecoderStepper::Create(p, {10, 0});
  DecoderState st = stepper->InitialState();
  DecoderState* one[1] = {&st};
  DecoderScratch scratch;
  const Mat h = Random(1, kE, &rng);
  Mat y;
  Mat v1 = Random(1, kE, &rng), v2 = Random(1, kD, &rng), o1(1, kA), o2(1, kA + 4 * kD),
      o3(1, 4 * kD);
  const Mat ua = Random(kE, kA, &rng), wsq = Random(kD, kA + 4 * kD, &rng),
            cc = Random(kE, 4 * kD, &rng);
  for (auto _ : state) {
    if (fused) {
      (void)stepper->PushBatch(h, one, &scratch);
      (void)stepper->StepBatch(one, &scratch, &y);
      benchmark::DoNotOptimize(y.data());
    } else {
      o1.noalias() = v1 * ua;
      o2.noalias() = v2 * wsq;
      o3.noalias() = v1 * cc;
      benchmark::DoNotOptimize(o3.data());
    }
  }
  SetFlops(state, 2.0 * kE * kA + 2.0 * kD * (kA + 4 * kD) + 2.0 * kE * 4 * kD);
}

// The whole online generator (gan::GeneratorStepper, the shipped model's sizes: 6 causal
// LSTM(80) streams, decoder 480) stepped one frame for one stream at window W and lookahead L:
// the per-frame compute of a streaming session (its latency adds L frames of delay).
void BM_GeneratorStep(benchmark::State& state, int window, int lookahead) {
  gan::GeneratorConfig c = gan::GeneratorConfig::Online(window, lookahead);
  Rng rng(6);
  const gan::GeneratorParams<float> p = gan::GeneratorParams<float>::Init(c, &rng);
  absl::StatusOr<gan::GeneratorStepper> stepper = gan::GeneratorStepper::Create(c, p);
  if (!stepper.ok()) {
    state.SkipWithError(std::string(stepper.status().message()).c_str());
    return;
  }
  Mat label = Mat::Zero(1, c.num_classes);
  label(0, 1) = 1;
  gan::GeneratorState st = stepper->InitialState(label);
  gan::GeneratorScratch scratch;
  const Mat frame = Random(1, 3 * c.num_joints, &rng);
  Mat y;
  for (int i = 0; i < 64; ++i) {  // past the window: the steady state of a long stream
    (void)stepper->Push(absl::MakeConstSpan(frame.data(), frame.size()), &st, &scratch, &y);
  }
  for (auto _ : state) {
    (void)stepper->Push(absl::MakeConstSpan(frame.data(), frame.size()), &st, &scratch, &y);
    benchmark::DoNotOptimize(y.data());
  }
}

// Collects the results to print a "layer vs GEMM" table after the console output.
class Reporter : public benchmark::ConsoleReporter {
 public:
  Reporter() : ConsoleReporter(OO_Tabular) {}  // no colour codes (output goes to logs)
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      auto it = r.counters.find("GFLOP/s");
      results_[r.benchmark_name()] = {r.GetAdjustedCPUTime(),
                                      it != r.counters.end() ? it->second.value : 0.0};
    }
  }
  void Summary() const {
    std::printf("\n%-28s %12s %12s %10s %12s %12s\n", "layer", "CPU time", "GEMM time", "GFLOP/s",
                "GEMM GFLOP/s", "of GEMM rate");
    for (const auto& [name, fused] : results_) {
      const std::string suffix = "/fused";
      if (name.size() < suffix.size() ||
          name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
        continue;
      }
      const std::string base = name.substr(0, name.size() - suffix.size());
      auto g = results_.find(base + "/gemm");
      if (g == results_.end()) continue;
      std::printf("%-28s %12.1f %12.1f %10.2f %12.2f %11.0f%%\n", base.c_str(), fused.time,
                  g->second.time, fused.gflops, g->second.gflops,
                  100.0 * fused.gflops / g->second.gflops);
    }
    std::printf(
        "(CPU times per iteration in the benchmark's unit; 'of GEMM rate' = CPU time of "
        "the GEMMs alone / CPU time of the layer)\n");
  }

 private:
  struct Result {
    double time, gflops;
  };
  std::map<std::string, Result> results_;
};

void Register() {
  for (auto shape : std::vector<std::vector<int64_t>>{
           {512, 512, 512}, {736, 59, 160}, {736, 480, 1920}, {16, 480, 2400}, {256, 480, 2400}}) {
    benchmark::RegisterBenchmark("gemm_rate", BM_Gemm)
        ->Args(shape)
        ->ArgNames({"m", "k", "n"})
        ->Unit(benchmark::kMicrosecond);
  }
  // The decoder step's [wa | us] product at batch m.
  for (int64_t m : {1, 2, 3, 5, 7, 8, 9, 10, 13, 16, 20, 40}) {
    for (auto* f : {&BM_Gemm, &BM_PackedGemm}) {
      benchmark::RegisterBenchmark(f == &BM_Gemm ? "step_gemm/eigen" : "step_gemm/packed", f)
          ->Args({m, 480, 2400})
          ->ArgNames({"m", "k", "n"})
          ->Unit(benchmark::kMicrosecond);
    }
  }
  for (int w : {4, 8, 16, 32}) {
    for (int l : {0, 2, 4}) {
      benchmark::RegisterBenchmark(
          ("generator_online_step/W" + std::to_string(w) + "/L" + std::to_string(l)).c_str(),
          BM_GeneratorStep, w, l)
          ->Unit(benchmark::kMicrosecond);
    }
  }
  const std::vector<LstmShape> encoder = {{59, 40, 12}};              // 6 streams x 2 directions
  const std::vector<LstmShape> disc = {{45, 200, 2}, {400, 200, 2}};  // 2 stacked BiLSTM(200)
  for (bool fused : {true, false}) {
    const char* tag = fused ? "/fused" : "/gemm";
    benchmark::RegisterBenchmark((std::string("encoder_6xbilstm40_fb") + tag).c_str(), BM_Lstm,
                                 encoder, fused)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark((std::string("disc_2xbilstm200_fb") + tag).c_str(), BM_Lstm, disc,
                                 fused)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark((std::string("decoder480_global_fb") + tag).c_str(), BM_Decoder,
                                 fused)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark((std::string("decoder480_step_N1") + tag).c_str(), BM_DecoderStep,
                                 fused)
        ->Unit(benchmark::kMicrosecond);
    for (int n : {1, 10, 16, 64, 256}) {
      benchmark::RegisterBenchmark((std::string("core_step_N") + std::to_string(n) + tag).c_str(),
                                   BM_CoreStep, n, fused)
          ->Unit(benchmark::kMicrosecond);
    }
  }
}

}  // namespace
}  // namespace mixmatch::nn

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  std::printf("Eigen %d.%d.%d, SIMD: %s, threads: %d\n", EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION,
              EIGEN_MINOR_VERSION, Eigen::SimdInstructionSetsInUse(), Eigen::nbThreads());
  mixmatch::nn::Register();
  mixmatch::nn::Reporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.Summary();
  benchmark::Shutdown();
  return 0;
}
