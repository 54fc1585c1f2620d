// Fused gather-multiply-scatter kernels of minklocpp.sparse.FusedCpuBackend (float32; AVX-512 or AVX2 + FMA,
// chosen at run time; on torch's intra-op threads).
//
// Gathering the rows of one kernel offset into a buffer, multiplying it with torch.mm and scatter-adding the
// product moves every row through memory three times. These kernels keep the rows of a few pairs in registers
// from the gather to the scatter-add. JIT-compiled on first use by minklocpp/sparse/fused_backend.py; the
// register-blocked bodies are cpu_kernels_simd.h, compiled here once per instruction set (`#pragma GCC target`),
// so the module itself needs no particular CPU and calls only the variants the CPU has (cpuid).
//
// A convolution is one call over its segments: rows (k, start, end, swap) of an (S, 4) int64 table, the pairs
// p in [start, end) of two index arrays ia, ib; (in, out) = (ia[p], ib[p]), or (ib[p], ia[p]) when swap
// (xor `flip`: the backward pass reads the same table the other way round).
//
//   conv_gemm(x, w, ia, ib, segs, y, flip, isa):  y[out] += x[in] @ w[k]         x (N, C_in), w (K, C_in, C_out)
//   conv_outer(a, b, ia, ib, segs, acc, flip, isa): acc[k] += a[in]^T b[out]    a (N, C_a), b (M, C_b),
//                                                                              acc (K, C_a, C_b)
//   gather_gemm_scatter / gather_outer_add: the same for one list of pairs and a 2-D w / acc.
// C_out (resp. C_b) must be a multiple of 16; the other width is any. Indices are not bounds-checked: they are
// the kernel maps'.
//
// Threads. conv_gemm gives each thread a range of output rows, balanced by pair counts: where a segment's
// output indices are sorted, a binary search finds the pairs of the range; elsewhere they are bucketed by range,
// keeping their order. Every output row is so summed by one thread in the order of the pairs, whatever the
// thread count: y is the same bit for bit at any count. conv_outer cuts the pairs (segments after segments)
// into one equal piece per thread; an acc[k] that one thread alone writes is written in place, others get one
// zeroed buffer per thread, added in thread order at the end. Repeatable bit for bit at a fixed count; across
// counts the sums differ in float32 summation order only. Calls with less work than kMinWorkPerThread
// multiply-adds per thread use fewer threads.

#include <ATen/Parallel.h>
#include <immintrin.h>
#include <torch/extension.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace {

inline void prefetch_row(const float* row, int64_t floats) {
  const char* p = reinterpret_cast<const char*>(row);
  for (int64_t b = 0; b < floats * 4; b += 64) _mm_prefetch(p + b, _MM_HINT_T0);
}

#pragma GCC push_options
#pragma GCC target("avx512f")
namespace isa_avx512 {
using V = __m512;
constexpr int64_t kLane = 16;
constexpr int64_t kBlockVectors = 4;  // column blocks of 64: C_in x 64 weights (32 KB at C_in = 128) stay in L1
// pairs at a time per NV: at most 24 accumulators (gemm) or 24 registers of b (outer) of the 32
constexpr int kGemmR[5] = {0, 12, 12, 8, 6};
constexpr int kOuterR[5] = {0, 8, 8, 8, 6};
inline V vload(const float* p) { return _mm512_loadu_ps(p); }
inline void vstore(float* p, V v) { _mm512_storeu_ps(p, v); }
inline V vfma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
inline V vadd(V a, V b) { return _mm512_add_ps(a, b); }
inline V vzero() { return _mm512_setzero_ps(); }
inline V vset1(float f) { return _mm512_set1_ps(f); }
#include "cpu_kernels_simd.h"
}  // namespace isa_avx512
#pragma GCC pop_options

#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace isa_avx2 {
using V = __m256;
constexpr int64_t kLane = 8;
constexpr int64_t kBlockVectors = 4;  // column blocks of 32
// 16 registers: NV = 2 holds 12 accumulators + 2 weights + 1 broadcast; NV = 4 reads the weights from L1
constexpr int kGemmR[5] = {0, 12, 6, 4, 3};
constexpr int kOuterR[5] = {0, 8, 4, 3, 3};
inline V vload(const float* p) { return _mm256_loadu_ps(p); }
inline void vstore(float* p, V v) { _mm256_storeu_ps(p, v); }
inline V vfma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
inline V vadd(V a, V b) { return _mm256_add_ps(a, b); }
inline V vzero() { return _mm256_setzero_ps(); }
inline V vset1(float f) { return _mm256_set1_ps(f); }
#include "cpu_kernels_simd.h"
}  // namespace isa_avx2
#pragma GCC pop_options

using PairsFn = void (*)(const float*, int64_t, const float*, const int64_t*, const int64_t*, int64_t, float*,
                         int64_t);

struct Isa {
  const char* name;
  PairsFn gemm;
  PairsFn outer;
};

// indexed by the `isa` argument of the calls; -1 picks the best one the CPU has
const Isa kIsas[] = {
    {"avx2", &isa_avx2::gemm_pairs, &isa_avx2::outer_pairs},
    {"avx512", &isa_avx512::gemm_pairs, &isa_avx512::outer_pairs},
};
constexpr int64_t kNumIsas = 2;

bool cpu_has(int64_t isa) {
  __builtin_cpu_init();
  switch (isa) {
    case 0: return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case 1: return __builtin_cpu_supports("avx512f");
    default: return false;
  }
}

const Isa& pick(int64_t isa) {
  if (isa < 0) {
    for (int64_t i = kNumIsas - 1; i >= 0; --i) {
      if (cpu_has(i)) return kIsas[i];
    }
    TORCH_CHECK(false, "this CPU has neither AVX-512 nor AVX2 + FMA: the fused kernels cannot run here");
  }
  TORCH_CHECK(isa < kNumIsas, "isa must be -1 (best), 0 (avx2) or 1 (avx512), got ", isa);
  TORCH_CHECK(cpu_has(isa), "this CPU does not support the ", kIsas[isa].name, " kernels");
  return kIsas[isa];
}

// multiply-adds below which one more thread costs more than it saves (~5 us of one core)
constexpr int64_t kMinWorkPerThread = int64_t(1) << 18;

int64_t threads_for(int64_t work) {
  if (at::in_parallel_region()) return 1;
  const int64_t n = at::get_num_threads();
  return std::max<int64_t>(1, std::min<int64_t>(n, work / kMinWorkPerThread));
}

struct Seg {
  int64_t k;
  const int64_t* in;
  const int64_t* out;
  int64_t n;
};

void check_pairs(const torch::Tensor& i, const torch::Tensor& j) {
  TORCH_CHECK(i.device().is_cpu() && j.device().is_cpu(), "pair indices must be CPU tensors");
  TORCH_CHECK(i.scalar_type() == torch::kInt64 && j.scalar_type() == torch::kInt64, "pair indices must be int64");
  TORCH_CHECK(i.dim() == 1 && i.is_contiguous() && j.dim() == 1 && j.is_contiguous() && i.numel() == j.numel(),
              "pair indices must be two contiguous 1-D tensors of one length");
}

void check_matrix(const torch::Tensor& t, const char* name, int64_t dim = 2) {
  TORCH_CHECK(t.device().is_cpu() && t.scalar_type() == torch::kFloat32 && t.dim() == dim && t.is_contiguous(), name,
              " must be a contiguous ", dim, "-D float32 CPU tensor");
}

std::vector<Seg> segments(const torch::Tensor& ia, const torch::Tensor& ib, const torch::Tensor& segs, int64_t k_max,
                          bool flip) {
  check_pairs(ia, ib);
  TORCH_CHECK(segs.device().is_cpu() && segs.scalar_type() == torch::kInt64 && segs.dim() == 2 && segs.size(1) == 4 &&
                  segs.is_contiguous(),
              "segs must be a contiguous (S, 4) int64 CPU tensor of (k, start, end, swap)");
  const int64_t* s = segs.data_ptr<int64_t>();
  const int64_t* a = ia.data_ptr<int64_t>();
  const int64_t* b = ib.data_ptr<int64_t>();
  std::vector<Seg> out;
  out.reserve(segs.size(0));
  for (int64_t r = 0; r < segs.size(0); ++r, s += 4) {
    const int64_t k = s[0], start = s[1], end = s[2];
    TORCH_CHECK(0 <= k && k < k_max, "segment ", r, ": offset ", k, " outside [0, ", k_max, ")");
    TORCH_CHECK(0 <= start && start <= end && end <= ia.numel(), "segment ", r, ": pairs [", start, ", ", end,
                ") outside [0, ", ia.numel(), ")");
    const bool swap = (s[3] != 0) != flip;
    out.push_back({k, (swap ? b : a) + start, (swap ? a : b) + start, end - start});
  }
  return out;
}

// y[out] += x[in] @ w[k] over the segments; every thread owns a range of output rows (see the file's comment).
void run_gemm(const Isa& isa, const float* x, int64_t cin, const float* w, const std::vector<Seg>& segs, float* y,
              int64_t rows, int64_t cout) {
  const int64_t wk = cin * cout;
  int64_t total = 0;
  for (const Seg& s : segs) total += s.n;
  const int64_t nt = std::min(threads_for(total * cin * cout), std::max<int64_t>(rows, 1));
  if (nt <= 1) {
    for (const Seg& s : segs) isa.gemm(x, cin, w + s.k * wk, s.in, s.out, s.n, y, cout);
    return;
  }
  // pair counts in bins of output rows, then thread ranges [bound[t], bound[t + 1]) at bin edges
  const int64_t bins = std::min<int64_t>(rows, 64 * nt);
  std::vector<int64_t> edge(bins + 1), count(bins, 0);
  for (int64_t j = 0; j <= bins; ++j) edge[j] = rows * j / bins;
  std::vector<char> sorted(segs.size());
  for (size_t i = 0; i < segs.size(); ++i) {
    const Seg& s = segs[i];
    sorted[i] = std::is_sorted(s.out, s.out + s.n);
    if (sorted[i]) {
      int64_t before = 0;
      for (int64_t j = 1; j <= bins; ++j) {
        const int64_t at = std::lower_bound(s.out, s.out + s.n, edge[j]) - s.out;
        count[j - 1] += at - before;
        before = at;
      }
    } else {
      for (int64_t p = 0; p < s.n; ++p) {
        count[std::upper_bound(edge.begin(), edge.end(), s.out[p]) - edge.begin() - 1] += 1;
      }
    }
  }
  std::vector<int64_t> bound(nt + 1, rows);
  bound[0] = 0;
  int64_t cum = 0, t = 1;
  for (int64_t j = 0; j < bins && t < nt; ++j) {
    cum += count[j];
    while (t < nt && cum * nt >= total * t) bound[t++] = edge[j + 1];
  }
  // unsorted segments: their pairs bucketed by thread range, in order
  std::vector<std::vector<int64_t>> bucket_in(segs.size()), bucket_out(segs.size()), bucket_start(segs.size());
  for (size_t i = 0; i < segs.size(); ++i) {
    if (sorted[i]) continue;
    const Seg& s = segs[i];
    std::vector<int64_t> owner(s.n), start(nt + 1, 0);
    for (int64_t p = 0; p < s.n; ++p) {
      owner[p] = std::upper_bound(bound.begin(), bound.end(), s.out[p]) - bound.begin() - 1;
      start[owner[p] + 1] += 1;
    }
    for (int64_t u = 0; u < nt; ++u) start[u + 1] += start[u];
    std::vector<int64_t> fill(start.begin(), start.end() - 1), in(s.n), out(s.n);
    for (int64_t p = 0; p < s.n; ++p) {
      const int64_t at = fill[owner[p]]++;
      in[at] = s.in[p];
      out[at] = s.out[p];
    }
    bucket_in[i] = std::move(in);
    bucket_out[i] = std::move(out);
    bucket_start[i] = std::move(start);
  }
  at::parallel_for(0, nt, 1, [&](int64_t t0, int64_t t1) {
    for (int64_t u = t0; u < t1; ++u) {
      for (size_t i = 0; i < segs.size(); ++i) {
        const Seg& s = segs[i];
        if (sorted[i]) {
          const int64_t lo = std::lower_bound(s.out, s.out + s.n, bound[u]) - s.out;
          const int64_t hi = std::lower_bound(s.out, s.out + s.n, bound[u + 1]) - s.out;
          isa.gemm(x, cin, w + s.k * wk, s.in + lo, s.out + lo, hi - lo, y, cout);
        } else {
          const int64_t lo = bucket_start[i][u], hi = bucket_start[i][u + 1];
          isa.gemm(x, cin, w + s.k * wk, bucket_in[i].data() + lo, bucket_out[i].data() + lo, hi - lo, y, cout);
        }
      }
    }
  });
}

// acc[k] += a[in]^T b[out] over the segments; one equal piece of the pairs per thread (see the file's comment).
void run_outer(const Isa& isa, const float* a, int64_t ca, const float* b, int64_t cb, const std::vector<Seg>& segs,
               float* acc, int64_t k_max) {
  const int64_t ak = ca * cb;
  int64_t total = 0;
  for (const Seg& s : segs) total += s.n;
  const int64_t nt = threads_for(total * ca * cb);
  if (nt <= 1) {
    for (const Seg& s : segs) isa.outer(a, ca, b, s.in, s.out, s.n, acc + s.k * ak, cb);
    return;
  }
  struct Piece {
    size_t seg;
    int64_t lo, hi;
  };
  std::vector<std::vector<Piece>> pieces(nt);
  std::vector<int64_t> owner(k_max, -1);
  std::vector<char> shared(k_max, 0);
  int64_t first = 0;  // index of the segment's first pair in the concatenation
  for (size_t i = 0; i < segs.size(); ++i) {
    const Seg& s = segs[i];
    for (int64_t u = 0; u < nt; ++u) {
      const int64_t lo = std::max<int64_t>(total * u / nt, first) - first;
      const int64_t hi = std::min<int64_t>(total * (u + 1) / nt, first + s.n) - first;
      if (hi <= lo) continue;
      pieces[u].push_back({i, lo, hi});
      if (owner[s.k] == -1) {
        owner[s.k] = u;
      } else if (owner[s.k] != u) {
        shared[s.k] = 1;
      }
    }
    first += s.n;
  }
  std::vector<int64_t> slot(nt * k_max, -1);
  int64_t slots = 0;
  for (int64_t u = 0; u < nt; ++u) {
    for (const Piece& q : pieces[u]) {
      const int64_t k = segs[q.seg].k;
      if (shared[k] && slot[u * k_max + k] < 0) slot[u * k_max + k] = slots++;
    }
  }
  std::vector<float> buffer(slots * ak, 0.0f);
  at::parallel_for(0, nt, 1, [&](int64_t t0, int64_t t1) {
    for (int64_t u = t0; u < t1; ++u) {
      for (const Piece& q : pieces[u]) {
        const Seg& s = segs[q.seg];
        float* dst = shared[s.k] ? buffer.data() + slot[u * k_max + s.k] * ak : acc + s.k * ak;
        isa.outer(a, ca, b, s.in + q.lo, s.out + q.lo, q.hi - q.lo, dst, cb);
      }
    }
  });
  for (int64_t k = 0; k < k_max; ++k) {
    if (!shared[k]) continue;
    float* dst = acc + k * ak;
    for (int64_t u = 0; u < nt; ++u) {  // in thread order: the same sums at a fixed thread count
      if (slot[u * k_max + k] < 0) continue;
      const float* src = buffer.data() + slot[u * k_max + k] * ak;
      for (int64_t e = 0; e < ak; ++e) dst[e] += src[e];
    }
  }
}

void check_width(int64_t width, const char* name) {
  TORCH_CHECK(width % 16 == 0 && width > 0, name, " must be a positive multiple of 16, got ", width);
}

}  // namespace

void conv_gemm(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& ia, const torch::Tensor& ib,
               const torch::Tensor& segs, torch::Tensor& y, bool flip, int64_t isa) {
  check_matrix(x, "x");
  check_matrix(w, "w", 3);
  check_matrix(y, "y");
  TORCH_CHECK(w.size(1) == x.size(1) && y.size(1) == w.size(2),
              "shapes: x (N, C_in), w (K, C_in, C_out), y (M, C_out)");
  check_width(w.size(2), "C_out");
  const Isa& kernels = pick(isa);
  const std::vector<Seg> sg = segments(ia, ib, segs, w.size(0), flip);
  run_gemm(kernels, x.data_ptr<float>(), x.size(1), w.data_ptr<float>(), sg, y.data_ptr<float>(), y.size(0),
           w.size(2));
}

void conv_outer(const torch::Tensor& a, const torch::Tensor& b, const torch::Tensor& ia, const torch::Tensor& ib,
                const torch::Tensor& segs, torch::Tensor& acc, bool flip, int64_t isa) {
  check_matrix(a, "a");
  check_matrix(b, "b");
  check_matrix(acc, "acc", 3);
  TORCH_CHECK(acc.size(1) == a.size(1) && acc.size(2) == b.size(1),
              "shapes: a (N, C_a), b (M, C_b), acc (K, C_a, C_b)");
  check_width(b.size(1), "C_b");
  const Isa& kernels = pick(isa);
  const std::vector<Seg> sg = segments(ia, ib, segs, acc.size(0), flip);
  run_outer(kernels, a.data_ptr<float>(), a.size(1), b.data_ptr<float>(), b.size(1), sg, acc.data_ptr<float>(),
            acc.size(0));
}

torch::Tensor one_segment(const torch::Tensor& i) {
  return torch::tensor({int64_t(0), int64_t(0), int64_t(i.numel()), int64_t(0)}, torch::kInt64).view({1, 4});
}

void gather_gemm_scatter(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& in,
                         const torch::Tensor& out, torch::Tensor& y, int64_t isa) {
  check_matrix(w, "w");
  TORCH_CHECK(w.size(0) == x.size(1) && y.size(1) == w.size(1), "shapes: x (N, C_in), w (C_in, C_out), y (M, C_out)");
  conv_gemm(x, w.unsqueeze(0), in, out, one_segment(in), y, false, isa);
}

void gather_outer_add(const torch::Tensor& a, const torch::Tensor& b, const torch::Tensor& ia, const torch::Tensor& ib,
                      torch::Tensor& acc, int64_t isa) {
  check_matrix(acc, "acc");
  TORCH_CHECK(acc.size(0) == a.size(1) && acc.size(1) == b.size(1), "shapes: a (N, C_a), b (M, C_b), acc (C_a, C_b)");
  torch::Tensor acc3 = acc.unsqueeze(0);
  conv_outer(a, b, ia, ib, one_segment(ia), acc3, false, isa);
}

// how many pieces at::parallel_for runs at once now: torch's thread count where the module was built with OpenMP
// (at::parallel_for is inline: without -fopenmp it runs every piece on the calling thread)
int64_t parallel_threads() {
  std::atomic<int64_t> pieces{0};
  at::parallel_for(0, at::get_num_threads(), 1, [&](int64_t, int64_t) { pieces += 1; });
  return pieces.load();
}

std::vector<std::string> supported_isas() {
  std::vector<std::string> names;
  for (int64_t i = kNumIsas - 1; i >= 0; --i) {
    if (cpu_has(i)) names.push_back(kIsas[i].name);
  }
  return names;
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  using py::arg;
  m.def("conv_gemm", &conv_gemm, "y[out] += x[in] @ w[k] over the segments (k, start, end, swap)", arg("x"),
        arg("w"), arg("ia"), arg("ib"), arg("segs"), arg("y"), arg("flip") = false, arg("isa") = -1,
        py::call_guard<py::gil_scoped_release>());
  m.def("conv_outer", &conv_outer, "acc[k] += a[in]^T b[out] over the segments (k, start, end, swap)", arg("a"),
        arg("b"), arg("ia"), arg("ib"), arg("segs"), arg("acc"), arg("flip") = false, arg("isa") = -1,
        py::call_guard<py::gil_scoped_release>());
  m.def("gather_gemm_scatter", &gather_gemm_scatter, "y[out[p]] += x[in[p]] @ w over the pairs, in order", arg("x"),
        arg("w"), arg("rows_in"), arg("rows_out"), arg("y"), arg("isa") = -1, py::call_guard<py::gil_scoped_release>());
  m.def("gather_outer_add", &gather_outer_add, "acc += sum_p a[ia[p]]^T b[ib[p]]", arg("a"), arg("b"), arg("ia"),
        arg("ib"), arg("acc"), arg("isa") = -1, py::call_guard<py::gil_scoped_release>());
  m.def("supported_isas", &supported_isas, "the kernel variants this CPU runs, best first");
  m.def("parallel_threads", &parallel_threads, "the threads at::parallel_for runs on now");
  m.attr("ISAS") = py::make_tuple("avx2", "avx512");  // the `isa` argument indexes this
  m.attr("MIN_WORK_PER_THREAD") = kMinWorkPerThread;
}
