// The register-blocked bodies of the fused kernels, written once for any vector width.
//
// cpu_kernels.cpp includes this file once per instruction set, inside a namespace and a `#pragma GCC target`
// region that give it: the vector type `V`, `kLane` floats per vector, `vload` / `vstore` / `vfma` (a * b + c) /
// `vadd` / `vzero` / `vset1`, and the register budget `kGemmR[NV]` / `kOuterR[NV]` (pairs held at a time for
// NV vectors per row). Nothing here includes a header: the including file has done so.
//
//   gemm_pairs(x, cin, w, in, out, pairs, y, width):  y[out[p]] += x[in[p]] @ w   (w: cin x width, rows width apart)
//   outer_pairs(a, ca, b, ia, ib, pairs, acc, width): acc += sum_p a[ia[p]]^T b[ib[p]]  (acc: ca x width)
// `width` is a multiple of 16. Pairs run in their order, so an output row may repeat among them.

// NV vectors per output row; R pairs at a time, so R * NV accumulators stay in registers.
// `w` and `y` are column blocks of NV * kLane columns whose rows are `ld` floats apart.
template <int NV, int R>
void gemm_rows(const float* x, int64_t cin, const float* w, const int64_t* in, const int64_t* out, int64_t pairs,
               float* y, int64_t ld) {
  constexpr int64_t kCols = NV * kLane;
  int64_t p = 0;
  for (; p + R <= pairs; p += R) {
    V acc[R][NV];
    const float* xr[R];
    for (int r = 0; r < R; ++r) {
      xr[r] = x + in[p + r] * cin;
      for (int v = 0; v < NV; ++v) acc[r][v] = vzero();
    }
    const int64_t ahead = std::min<int64_t>(R, pairs - p - R);  // the next block's rows
    for (int r = 0; r < ahead; ++r) {
      prefetch_row(x + in[p + R + r] * cin, cin);
      prefetch_row(y + out[p + R + r] * ld, kCols);
    }
    for (int64_t c = 0; c < cin; ++c) {
      V wv[NV];
      for (int v = 0; v < NV; ++v) wv[v] = vload(w + c * ld + kLane * v);
      for (int r = 0; r < R; ++r) {
        const V s = vset1(xr[r][c]);
        for (int v = 0; v < NV; ++v) acc[r][v] = vfma(s, wv[v], acc[r][v]);
      }
    }
    for (int r = 0; r < R; ++r) {  // in order: a row repeated within the block gets both sums
      float* yr = y + out[p + r] * ld;
      for (int v = 0; v < NV; ++v) vstore(yr + kLane * v, vadd(vload(yr + kLane * v), acc[r][v]));
    }
  }
  for (; p < pairs; ++p) {  // the tail: the same arithmetic per pair as in a block
    V acc[NV];
    for (int v = 0; v < NV; ++v) acc[v] = vzero();
    const float* xr = x + in[p] * cin;
    for (int64_t c = 0; c < cin; ++c) {
      const V s = vset1(xr[c]);
      for (int v = 0; v < NV; ++v) acc[v] = vfma(s, vload(w + c * ld + kLane * v), acc[v]);
    }
    float* yr = y + out[p] * ld;
    for (int v = 0; v < NV; ++v) vstore(yr + kLane * v, vadd(vload(yr + kLane * v), acc[v]));
  }
}

// NV vectors per row of b; R rows of b held in registers while every row of acc is updated.
// `b` and `acc` are column blocks of NV * kLane columns whose rows are `ld` floats apart.
template <int NV, int R>
void outer_rows(const float* a, int64_t ca, const float* b, const int64_t* ia, const int64_t* ib, int64_t pairs,
                float* acc, int64_t ld) {
  constexpr int64_t kCols = NV * kLane;
  int64_t p = 0;
  for (; p + R <= pairs; p += R) {
    V bv[R][NV];
    const float* ar[R];
    for (int r = 0; r < R; ++r) {
      ar[r] = a + ia[p + r] * ca;
      const float* br = b + ib[p + r] * ld;
      for (int v = 0; v < NV; ++v) bv[r][v] = vload(br + kLane * v);
    }
    const int64_t ahead = std::min<int64_t>(R, pairs - p - R);
    for (int r = 0; r < ahead; ++r) {
      prefetch_row(a + ia[p + R + r] * ca, ca);
      prefetch_row(b + ib[p + R + r] * ld, kCols);
    }
    for (int64_t c = 0; c < ca; ++c) {
      float* row = acc + c * ld;
      V s[R];
      for (int r = 0; r < R; ++r) s[r] = vset1(ar[r][c]);
      for (int v = 0; v < NV; ++v) {
        V t = vload(row + kLane * v);
        for (int r = 0; r < R; ++r) t = vfma(s[r], bv[r][v], t);
        vstore(row + kLane * v, t);
      }
    }
  }
  for (; p < pairs; ++p) {
    const float* ar = a + ia[p] * ca;
    const float* br = b + ib[p] * ld;
    for (int64_t c = 0; c < ca; ++c) {
      const V s = vset1(ar[c]);
      float* row = acc + c * ld;
      for (int v = 0; v < NV; ++v) vstore(row + kLane * v, vfma(s, vload(br + kLane * v), vload(row + kLane * v)));
    }
  }
}

using RowsFn = void (*)(const float*, int64_t, const float*, const int64_t*, const int64_t*, int64_t, float*, int64_t);

template <int NV>
constexpr RowsFn gemm_fn() {
  return &gemm_rows<NV, kGemmR[NV]>;
}

template <int NV>
constexpr RowsFn outer_fn() {
  return &outer_rows<NV, kOuterR[NV]>;
}

// Column blocks of at most kBlockVectors (4) vectors; the last one may be narrower (any multiple of 16 floats).
template <bool Gemm>
RowsFn rows_fn(int64_t vectors) {
  static_assert(kBlockVectors == 4, "blocks of 4 vectors");
  switch (vectors) {
    case 1: return Gemm ? gemm_fn<1>() : outer_fn<1>();
    case 2: return Gemm ? gemm_fn<2>() : outer_fn<2>();
    case 3: return Gemm ? gemm_fn<3>() : outer_fn<3>();
    case 4: return Gemm ? gemm_fn<4>() : outer_fn<4>();
    default: return nullptr;
  }
}

// Runs the kernel over the column blocks of a `width`-column operand (w / y, or b / acc).
template <bool Gemm>
void by_column_blocks(const float* x, int64_t cin, const float* w, const int64_t* in, const int64_t* out,
                      int64_t pairs, float* y, int64_t width) {
  if (pairs <= 0) return;
  constexpr int64_t kBlock = kBlockVectors * kLane;
  for (int64_t col = 0; col < width; col += kBlock) {
    rows_fn<Gemm>(std::min(kBlock, width - col) / kLane)(x, cin, w + col, in, out, pairs, y + col, width);
  }
}

void gemm_pairs(const float* x, int64_t cin, const float* w, const int64_t* in, const int64_t* out, int64_t pairs,
                float* y, int64_t width) {
  by_column_blocks<true>(x, cin, w, in, out, pairs, y, width);
}

void outer_pairs(const float* a, int64_t ca, const float* b, const int64_t* ia, const int64_t* ib, int64_t pairs,
                 float* acc, int64_t width) {
  by_column_blocks<false>(a, ca, b, ia, ib, pairs, acc, width);
}
