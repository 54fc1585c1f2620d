// Fused gather-multiply-scatter kernels of minklocpp.sparse.FusedCpuBackend (float32, AVX-512, one thread).
//
// Gathering the rows of one kernel offset into a buffer, multiplying it with torch.mm and scatter-adding the
// product moves every row through memory three times. These kernels keep the rows of a few pairs in registers
// from the gather to the scatter-add. JIT-compiled on first use by minklocpp/sparse/fused_backend.py.
//
//   gather_gemm_scatter(x, w, in, out, y):  y[out[p]] += x[in[p]] @ w         x (N_in, C_in), w (C_in, C_out)
//   gather_outer_add(a, b, ia, ib, acc):    acc += sum_p a[ia[p]]^T b[ib[p]]   a (N_a, C_a), b (N_b, C_b),
//                                                                              acc (C_a, C_b)
// C_out (resp. C_b) must be a multiple of 16; the other width is any. Pairs are processed in order, so
// an output row may repeat among the pairs of one call. Indices are not bounds-checked: they are the kernel maps'.

#include <immintrin.h>
#include <torch/extension.h>

#include <algorithm>
#include <cstdint>

namespace {

constexpr int kLane = 16;  // floats per AVX-512 register

inline void prefetch_row(const float* row, int64_t floats) {
  const char* p = reinterpret_cast<const char*>(row);
  for (int64_t b = 0; b < floats * 4; b += 64) _mm_prefetch(p + b, _MM_HINT_T0);
}

// NV = C_out / 16 registers per output row; R pairs at a time, so R * NV accumulators stay in registers.
// ``w`` and ``y`` are column blocks of NV * 16 columns whose rows are ``ld`` floats apart.
template <int NV, int R>
void gemm_scatter_rows(const float* x, int64_t cin, const float* w, const int64_t* in, const int64_t* out,
                       int64_t pairs, float* y, int64_t ld) {
  constexpr int64_t kCout = NV * kLane;
  int64_t p = 0;
  for (; p + R <= pairs; p += R) {
    __m512 acc[R][NV];
    const float* xr[R];
    for (int r = 0; r < R; ++r) {
      xr[r] = x + in[p + r] * cin;
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
    }
    const int64_t ahead = std::min<int64_t>(R, pairs - p - R);  // the next block's rows
    for (int r = 0; r < ahead; ++r) {
      prefetch_row(x + in[p + R + r] * cin, cin);
      prefetch_row(y + out[p + R + r] * ld, kCout);
    }
    for (int64_t c = 0; c < cin; ++c) {
      __m512 wv[NV];
      for (int v = 0; v < NV; ++v) wv[v] = _mm512_loadu_ps(w + c * ld + kLane * v);
      for (int r = 0; r < R; ++r) {
        const __m512 s = _mm512_set1_ps(xr[r][c]);
        for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_fmadd_ps(s, wv[v], acc[r][v]);
      }
    }
    for (int r = 0; r < R; ++r) {  // in order: a row repeated within the block gets both sums
      float* yr = y + out[p + r] * ld;
      for (int v = 0; v < NV; ++v) {
        _mm512_storeu_ps(yr + kLane * v, _mm512_add_ps(_mm512_loadu_ps(yr + kLane * v), acc[r][v]));
      }
    }
  }
  for (; p < pairs; ++p) {
    __m512 acc[NV];
    for (int v = 0; v < NV; ++v) acc[v] = _mm512_setzero_ps();
    const float* xr = x + in[p] * cin;
    for (int64_t c = 0; c < cin; ++c) {
      const __m512 s = _mm512_set1_ps(xr[c]);
      for (int v = 0; v < NV; ++v) acc[v] = _mm512_fmadd_ps(s, _mm512_loadu_ps(w + c * ld + kLane * v), acc[v]);
    }
    float* yr = y + out[p] * ld;
    for (int v = 0; v < NV; ++v) {
      _mm512_storeu_ps(yr + kLane * v, _mm512_add_ps(_mm512_loadu_ps(yr + kLane * v), acc[v]));
    }
  }
}

// NV = C_b / 16 registers per row of b; R rows of b held in registers while every row of acc is updated.
// ``b`` and ``acc`` are column blocks of NV * 16 columns whose rows are ``ld`` floats apart.
template <int NV, int R>
void outer_add_rows(const float* a, int64_t ca, const float* b, const int64_t* ia, const int64_t* ib, int64_t pairs,
                    float* acc, int64_t ld) {
  constexpr int64_t kCb = NV * kLane;
  int64_t p = 0;
  for (; p + R <= pairs; p += R) {
    __m512 bv[R][NV];
    const float* ar[R];
    for (int r = 0; r < R; ++r) {
      ar[r] = a + ia[p + r] * ca;
      const float* br = b + ib[p + r] * ld;
      for (int v = 0; v < NV; ++v) bv[r][v] = _mm512_loadu_ps(br + kLane * v);
    }
    const int64_t ahead = std::min<int64_t>(R, pairs - p - R);
    for (int r = 0; r < ahead; ++r) {
      prefetch_row(a + ia[p + R + r] * ca, ca);
      prefetch_row(b + ib[p + R + r] * ld, kCb);
    }
    for (int64_t c = 0; c < ca; ++c) {
      float* row = acc + c * ld;
      for (int v = 0; v < NV; ++v) {
        __m512 s = _mm512_loadu_ps(row + kLane * v);
        for (int r = 0; r < R; ++r) s = _mm512_fmadd_ps(_mm512_set1_ps(ar[r][c]), bv[r][v], s);
        _mm512_storeu_ps(row + kLane * v, s);
      }
    }
  }
  for (; p < pairs; ++p) {
    const float* ar = a + ia[p] * ca;
    const float* br = b + ib[p] * ld;
    for (int64_t c = 0; c < ca; ++c) {
      const __m512 s = _mm512_set1_ps(ar[c]);
      float* row = acc + c * ld;
      for (int v = 0; v < NV; ++v) {
        _mm512_storeu_ps(row + kLane * v, _mm512_fmadd_ps(s, _mm512_loadu_ps(br + kLane * v), _mm512_loadu_ps(row + kLane * v)));
      }
    }
  }
}

using KernelFn = void (*)(const float*, int64_t, const float*, const int64_t*, const int64_t*, int64_t, float*,
                         int64_t);

// Column blocks of at most 64 (4 registers): the weight block a gemm pass reads for every few pairs, and the
// accumulator block an outer pass updates, stay within L1 (C_in x 64 floats: 32 KB at C_in = 128).
constexpr int64_t kBlock = 4 * kLane;

// R per block width: at most 24 accumulators (gemm) or 24 registers of b (outer), at most 12 (8) pairs
KernelFn gemm_kernel(int64_t width) {
  switch (width / kLane) {
    case 1: return &gemm_scatter_rows<1, 12>;
    case 2: return &gemm_scatter_rows<2, 12>;
    case 3: return &gemm_scatter_rows<3, 8>;
    case 4: return &gemm_scatter_rows<4, 6>;
    default: return nullptr;
  }
}

KernelFn outer_kernel(int64_t width) {
  switch (width / kLane) {
    case 1: return &outer_add_rows<1, 8>;
    case 2: return &outer_add_rows<2, 8>;
    case 3: return &outer_add_rows<3, 8>;
    case 4: return &outer_add_rows<4, 6>;
    default: return nullptr;
  }
}

// Runs ``kernel(width)`` over the column blocks of a ``width``-column operand (w / y, or b / acc).
template <KernelFn (*Pick)(int64_t)>
void by_column_blocks(const float* x, int64_t cin, const float* w, const int64_t* in, const int64_t* out,
                      int64_t pairs, float* y, int64_t width) {
  for (int64_t col = 0; col < width; col += kBlock) {
    Pick(std::min(kBlock, width - col))(x, cin, w + col, in, out, pairs, y + col, width);
  }
}

void check_pairs(const torch::Tensor& i, const torch::Tensor& j) {
  TORCH_CHECK(i.device().is_cpu() && j.device().is_cpu(), "pair indices must be CPU tensors");
  TORCH_CHECK(i.scalar_type() == torch::kInt64 && j.scalar_type() == torch::kInt64, "pair indices must be int64");
  TORCH_CHECK(i.dim() == 1 && i.is_contiguous() && j.dim() == 1 && j.is_contiguous() && i.numel() == j.numel(),
              "pair indices must be two contiguous 1-D tensors of one length");
}

void check_matrix(const torch::Tensor& t, const char* name) {
  TORCH_CHECK(t.device().is_cpu() && t.scalar_type() == torch::kFloat32 && t.dim() == 2 && t.is_contiguous(), name,
              " must be a contiguous 2-D float32 CPU tensor");
}

}  // namespace

void gather_gemm_scatter(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& in,
                         const torch::Tensor& out, torch::Tensor& y) {
  check_matrix(x, "x");
  check_matrix(w, "w");
  check_matrix(y, "y");
  check_pairs(in, out);
  const int64_t cout = w.size(1);
  TORCH_CHECK(w.size(0) == x.size(1) && y.size(1) == cout, "shapes: x (N, C_in), w (C_in, C_out), y (M, C_out)");
  TORCH_CHECK(cout % kLane == 0 && cout > 0, "C_out must be a positive multiple of 16, got ", cout);
  by_column_blocks<gemm_kernel>(x.data_ptr<float>(), x.size(1), w.data_ptr<float>(), in.data_ptr<int64_t>(),
                                out.data_ptr<int64_t>(), in.numel(), y.data_ptr<float>(), cout);
}

void gather_outer_add(const torch::Tensor& a, const torch::Tensor& b, const torch::Tensor& ia, const torch::Tensor& ib,
                      torch::Tensor& acc) {
  check_matrix(a, "a");
  check_matrix(b, "b");
  check_matrix(acc, "acc");
  check_pairs(ia, ib);
  const int64_t cb = b.size(1);
  TORCH_CHECK(acc.size(0) == a.size(1) && acc.size(1) == cb, "shapes: a (N, C_a), b (M, C_b), acc (C_a, C_b)");
  TORCH_CHECK(cb % kLane == 0 && cb > 0, "C_b must be a positive multiple of 16, got ", cb);
  by_column_blocks<outer_kernel>(a.data_ptr<float>(), a.size(1), b.data_ptr<float>(), ia.data_ptr<int64_t>(),
                                 ib.data_ptr<int64_t>(), ia.numel(), acc.data_ptr<float>(), cb);
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("gather_gemm_scatter", &gather_gemm_scatter, "y[out[p]] += x[in[p]] @ w over the pairs, in order",
        py::call_guard<py::gil_scoped_release>());
  m.def("gather_outer_add", &gather_outer_add, "acc += sum_p a[ia[p]]^T b[ib[p]]",
        py::call_guard<py::gil_scoped_release>());
}
