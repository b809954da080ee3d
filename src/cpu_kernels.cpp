// Built with -ffp-contract=off: a * b + c is two roundings unless written as
// std::fma, exactly where ATen's kernels fuse (tests/cpu_kernels_test.cpp found
// which: add with alpha, addcmul, tanh_backward).
#include "ddpg/cpu_kernels.h"

#include <dlfcn.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define DDPG_X86 1
// Compiled for AVX2 + FMA; only called after available() checked the CPU.
#define KERNEL __attribute__((target("avx2,fma")))
#else
#define DDPG_X86 0
#define KERNEL
#endif

namespace ddpg::cpu {
namespace {

using sgemm_fn = void (*)(const char*, const char*, const int*, const int*, const int*, const float*, const float*,
                          const int*, const float*, const int*, const float*, float*, const int*);

struct Library {
  sgemm_fn sgemm = nullptr;
  void* tanh8 = nullptr;  // __m256 Sleef_tanhf8_u10(__m256)
  bool ok = false;
};

// The symbols LibTorch itself resolved: looked up in the process's global
// scope, where libtorch_cpu's own references to them point.
const Library& library() {
  static const Library lib = [] {
    Library l;
#if DDPG_X86
    l.sgemm = reinterpret_cast<sgemm_fn>(::dlsym(RTLD_DEFAULT, "sgemm_"));
    l.tanh8 = ::dlsym(RTLD_DEFAULT, "Sleef_tanhf8_u10");
    l.ok = l.sgemm && l.tanh8 && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#endif
    return l;
  }();
  return lib;
}

std::atomic<bool> use_kernels{true};

// Column-major sgemm as ATen's cpublas::gemm issues it for row-major tensors.
void sgemm(char ta, char tb, Index m, Index n, Index k, const float* a, Index lda, const float* b, Index ldb,
           float beta, float* c, Index ldc) {
  const int m_ = static_cast<int>(m), n_ = static_cast<int>(n), k_ = static_cast<int>(k);
  const int lda_ = static_cast<int>(lda), ldb_ = static_cast<int>(ldb), ldc_ = static_cast<int>(ldc);
  const float alpha = 1.0f;
  library().sgemm(&ta, &tb, &m_, &n_, &k_, &alpha, a, &lda_, b, &ldb_, &beta, c, &ldc_);
}

// at::sum's cascade (SumKernel.cpp, multi_row_sum) for `width` adjacent
// columns at once, each summed over `rows` rows `stride` floats apart: runs
// of 16 rows are summed, runs of those into the next level, and so on for 4
// levels, so that only partial sums of similar size meet.
KERNEL void cascade(const float* x, Index stride, Index rows, Index width, float* out) {
  constexpr int levels = 4;
  constexpr Index max_width = 32;
  Index log2 = 1;  // utils::CeilLog2
  if (rows > 2) log2 = 64 - __builtin_clzll(static_cast<unsigned long long>(rows - 1));
  const Index level_power = std::max<Index>(4, log2 / levels);
  const Index level_step = Index{1} << level_power;
  const Index level_mask = level_step - 1;
  float acc[levels][max_width] = {};
  Index i = 0;
  while (i + level_step <= rows) {
    for (Index j = 0; j < level_step; ++j, ++i)
      for (Index c = 0; c < width; ++c) acc[0][c] += x[i * stride + c];
    for (int j = 1; j < levels; ++j) {
      for (Index c = 0; c < width; ++c) {
        acc[j][c] += acc[j - 1][c];
        acc[j - 1][c] = 0;
      }
      if ((i & (level_mask << (j * level_power))) != 0) break;
    }
  }
  for (; i < rows; ++i)
    for (Index c = 0; c < width; ++c) acc[0][c] += x[i * stride + c];
  for (int j = 1; j < levels; ++j)
    for (Index c = 0; c < width; ++c) acc[0][c] += acc[j][c];
  std::copy_n(acc[0], width, out);
}

// at::sum's row_sum: four interleaved cascades (rows 4i, 4i+1, ...), the rows
// left over added to the first, then the four added in order.
KERNEL void row_sum(const float* x, Index stride, Index rows, Index width, float* out) {
  constexpr Index max_width = 32;
  float partial[4][max_width];
  const Index quarter = rows / 4;
  for (Index k = 0; k < 4; ++k) cascade(x + k * stride, 4 * stride, quarter, width, partial[k]);
  for (Index r = 4 * quarter; r < rows; ++r)
    for (Index c = 0; c < width; ++c) partial[0][c] += x[r * stride + c];
  for (Index k = 1; k < 4; ++k)
    for (Index c = 0; c < width; ++c) partial[0][c] += partial[k][c];
  std::copy_n(partial[0], width, out);
}

#if DDPG_X86
using tanh8_fn = __m256 (*)(__m256);
#endif

}  // namespace

bool available() {
  // The symbols, then once per process the comparison with ATen's own ops.
  static const bool ok = library().ok && matches_aten().empty();
  return ok;
}

std::string unavailable_reason() {
  if (!library().ok) return "no LibTorch sgemm_/SLEEF symbols, or no AVX2 + FMA";
  const std::string differs = matches_aten();
  return differs.empty() ? "" : "their check against this LibTorch's ATen ops failed (" + differs + ")";
}
bool enabled() { return use_kernels.load(std::memory_order_relaxed) && available(); }
void set_enabled(bool on) { use_kernels = on; }

void linear(const float* x, const float* W, const float* b, float* y, Index rows, Index in, Index out) {
  for (Index r = 0; r < rows; ++r) std::memcpy(y + r * out, b, sizeof(float) * static_cast<std::size_t>(out));
  sgemm('T', 'N', out, rows, in, W, in, x, in, 1.0f, y, out);
}

void linear_weight_grads(const float* x, const float* dy, float* dW, float* db, Index rows, Index in, Index out) {
  sgemm('N', 'T', in, out, rows, x, in, dy, out, 0.0f, dW, in);
  column_sums(dy, rows, out, db);
}

void linear_input_grad(const float* dy, const float* W, float* dx, Index rows, Index in, Index out) {
  sgemm('N', 'N', in, rows, out, W, in, dy, out, 0.0f, dx, in);
}

KERNEL void relu(float* x, Index n) {
  // clamp_min(x, 0): max(0, x) keeps x when both are zero
  for (Index i = 0; i < n; ++i) x[i] = x[i] < 0.0f ? 0.0f : x[i];
}

KERNEL void relu_backward(const float* d, Index d_stride, const float* h, float* out, Index rows, Index cols) {
  for (Index r = 0; r < rows; ++r) {
    const float* dr = d + r * d_stride;
    const float* hr = h + r * cols;
    float* o = out + r * cols;
    for (Index c = 0; c < cols; ++c) o[c] = hr[c] <= 0.0f ? 0.0f : dr[c];
  }
}

KERNEL void tanh(float* x, Index n) {
#if DDPG_X86
  // ATen maps SLEEF's 8-wide tanh over the array, the last part-vector zero-padded.
  const auto tanh8 = reinterpret_cast<tanh8_fn>(library().tanh8);
  Index i = 0;
  for (; i + 8 <= n; i += 8) _mm256_storeu_ps(x + i, tanh8(_mm256_loadu_ps(x + i)));
  if (i < n) {
    alignas(32) float part[8] = {};
    std::copy(x + i, x + n, part);
    _mm256_store_ps(part, tanh8(_mm256_load_ps(part)));
    std::copy(part, part + (n - i), x + i);
  }
#else
  for (Index i = 0; i < n; ++i) x[i] = std::tanh(x[i]);
#endif
}

KERNEL void tanh_backward(const float* d, Index d_stride, const float* y, float* out, Index rows, Index cols) {
  for (Index r = 0; r < rows; ++r) {
    const float* dr = d + r * d_stride;
    const float* yr = y + r * cols;
    float* o = out + r * cols;
    for (Index c = 0; c < cols; ++c) o[c] = dr[c] * std::fma(-yr[c], yr[c], 1.0f);
  }
}

void copy_columns(const float* x, Index rows, Index cols, float* out, Index out_cols, Index col) {
  for (Index r = 0; r < rows; ++r)
    std::memcpy(out + r * out_cols + col, x + r * cols, sizeof(float) * static_cast<std::size_t>(cols));
}

KERNEL float sum(const float* x, Index n) {
  float total = 0.0f;
  if (n < 8) {
    row_sum(x, 1, n, 1, &total);
    return 0.0f + total;  // ATen adds into a zeroed output
  }
  // Eight lanes of vectors x[8i + l], each summed as row_sum does, then the
  // scalar tail and the lanes in order.
  const Index vectors = n / 8;
  float lanes[8];
  row_sum(x, 8, vectors, 8, lanes);
  for (Index k = vectors * 8; k < n; ++k) total += x[k];
  for (float lane : lanes) total += lane;
  return 0.0f + total;
}

KERNEL void column_sums(const float* x, Index rows, Index cols, float* out) {
  if (cols == 1) {
    out[0] = sum(x, rows);
    return;
  }
  // The branches of cascade_sum for a row-major [rows, cols] reduced over rows.
  Index c = 0;
  if (cols >= 8) {
    for (; c + 32 <= cols; c += 32) cascade(x + c, cols, rows, 32, out + c);
    for (; c + 8 <= cols; c += 8) row_sum(x + c, cols, rows, 8, out + c);
  } else {
    for (; c + 4 <= cols; c += 4) cascade(x + c, cols, rows, 4, out + c);
  }
  for (; c < cols; ++c) row_sum(x + c, cols, rows, 1, out + c);
  for (Index k = 0; k < cols; ++k) out[k] = 0.0f + out[k];
}

float mean(const float* x, Index n) { return sum(x, n) / static_cast<float>(n); }

KERNEL void td_target(const float* r, const float* terminal, const float* q, float* y, Index n, double gamma,
                      bool mask) {
  const float g = static_cast<float>(gamma);
  if (mask) {
    for (Index i = 0; i < n; ++i) y[i] = r[i] + ((1.0f - terminal[i]) * g) * q[i];
  } else {
    for (Index i = 0; i < n; ++i) y[i] = r[i] + g * q[i];
  }
}

KERNEL float mse_loss_and_grad(const float* q, const float* y, float* grad, Index n) {
  const float norm = static_cast<float>(2.0 / static_cast<double>(n));
  for (Index i = 0; i < n; ++i) {
    const float diff = q[i] - y[i];
    grad[i] = diff * diff;  // the loss terms first, into grad's memory
  }
  const float loss = mean(grad, n);
  for (Index i = 0; i < n; ++i) grad[i] = norm * (q[i] - y[i]);  // (2/n)(q - y) times dL/dL = 1
  return loss;
}

KERNEL void adam(float* param, const float* grad, float* exp_avg, float* exp_avg_sq, Index n, const AdamStep& s) {
  // torch::optim::Adam::step, op by op:
  //   grad = grad.add(p, weight_decay)
  //   exp_avg.mul_(beta1).add_(grad, 1 - beta1)
  //   exp_avg_sq.mul_(beta2).addcmul_(grad, grad, 1 - beta2)
  //   denom = (exp_avg_sq.sqrt() / sqrt(bias_correction2)).add_(eps)
  //   p.addcdiv_(exp_avg, denom, -lr / bias_correction1)
  const double step = static_cast<double>(s.step);
  const double bias_correction1 = 1 - std::pow(s.beta1, step);
  const double bias_correction2 = 1 - std::pow(s.beta2, step);
  const float wd = static_cast<float>(s.weight_decay);
  const float beta1 = static_cast<float>(s.beta1), one_minus_beta1 = static_cast<float>(1 - s.beta1);
  const float beta2 = static_cast<float>(s.beta2), one_minus_beta2 = static_cast<float>(1 - s.beta2);
  const float root_bc2 = static_cast<float>(std::sqrt(bias_correction2));
  const float eps = static_cast<float>(s.eps);
  const float minus_step_size = static_cast<float>(-(s.lr / bias_correction1));
  const bool decay = s.weight_decay != 0;
  for (Index i = 0; i < n; ++i) {
    const float g = decay ? std::fma(param[i], wd, grad[i]) : grad[i];
    const float m = std::fma(g, one_minus_beta1, exp_avg[i] * beta1);
    const float v = std::fma(one_minus_beta2 * g, g, exp_avg_sq[i] * beta2);
    exp_avg[i] = m;
    exp_avg_sq[i] = v;
    const float denom = std::sqrt(v) / root_bc2 + eps;
    param[i] = param[i] + minus_step_size * m / denom;
  }
}

KERNEL void soft_update(float* target, const float* source, Index n, double tau) {
  const float keep = static_cast<float>(1.0 - tau), take = static_cast<float>(tau);
  for (Index i = 0; i < n; ++i) target[i] = std::fma(source[i], take, target[i] * keep);
}

KERNEL void transpose(const float* W, float* WT, Index out, Index in) {
  Index o0 = 0;
#if DDPG_X86
  // 8x8 tiles through registers; the edges one by one.
  for (; o0 + 8 <= out; o0 += 8) {
    Index k0 = 0;
    for (; k0 + 8 <= in; k0 += 8) {
      __m256 r[8], t[8];
#pragma GCC unroll 8
      for (int i = 0; i < 8; ++i) r[i] = _mm256_loadu_ps(W + (o0 + i) * in + k0);
#pragma GCC unroll 4
      for (int i = 0; i < 8; i += 2) {
        t[i] = _mm256_unpacklo_ps(r[i], r[i + 1]);
        t[i + 1] = _mm256_unpackhi_ps(r[i], r[i + 1]);
      }
#pragma GCC unroll 2
      for (int i = 0; i < 8; i += 4) {
        r[i] = _mm256_shuffle_ps(t[i], t[i + 2], _MM_SHUFFLE(1, 0, 1, 0));
        r[i + 1] = _mm256_shuffle_ps(t[i], t[i + 2], _MM_SHUFFLE(3, 2, 3, 2));
        r[i + 2] = _mm256_shuffle_ps(t[i + 1], t[i + 3], _MM_SHUFFLE(1, 0, 1, 0));
        r[i + 3] = _mm256_shuffle_ps(t[i + 1], t[i + 3], _MM_SHUFFLE(3, 2, 3, 2));
      }
#pragma GCC unroll 4
      for (int i = 0; i < 4; ++i) {
        _mm256_storeu_ps(WT + (k0 + i) * out + o0, _mm256_permute2f128_ps(r[i], r[i + 4], 0x20));
        _mm256_storeu_ps(WT + (k0 + i + 4) * out + o0, _mm256_permute2f128_ps(r[i], r[i + 4], 0x31));
      }
    }
    for (; k0 < in; ++k0)
      for (Index o = o0; o < o0 + 8; ++o) WT[k0 * out + o] = W[o * in + k0];
  }
#endif
  for (; o0 < out; ++o0)
    for (Index k = 0; k < in; ++k) WT[k * out + o0] = W[o0 * in + k];
}

KERNEL void linear_one(const float* x, const float* WT, const float* b, float* y, Index in, Index out, bool relu) {
  Index o = 0;
#if DDPG_X86
  // Eight outputs per vector lane-wise, eight vectors in flight to hide the
  // FMA latency; each lane is still one chain over k in order.
  for (; o + 64 <= out; o += 64) {
    __m256 acc[8];
    for (auto& a : acc) a = _mm256_setzero_ps();
    for (Index k = 0; k < in; ++k) {
      const __m256 xk = _mm256_set1_ps(x[k]);
      const float* w = WT + k * out + o;
      for (int j = 0; j < 8; ++j) acc[j] = _mm256_fmadd_ps(xk, _mm256_loadu_ps(w + 8 * j), acc[j]);
    }
    for (int j = 0; j < 8; ++j) {
      __m256 v = _mm256_add_ps(_mm256_loadu_ps(b + o + 8 * j), acc[j]);
      if (relu) v = _mm256_max_ps(_mm256_setzero_ps(), v);  // keeps a -0 and NaN, as relu()
      _mm256_storeu_ps(y + o + 8 * j, v);
    }
  }
  for (; o + 8 <= out; o += 8) {
    __m256 acc = _mm256_setzero_ps();
    for (Index k = 0; k < in; ++k) acc = _mm256_fmadd_ps(_mm256_set1_ps(x[k]), _mm256_loadu_ps(WT + k * out + o), acc);
    __m256 v = _mm256_add_ps(_mm256_loadu_ps(b + o), acc);
    if (relu) v = _mm256_max_ps(_mm256_setzero_ps(), v);  // keeps a -0 and NaN, as relu()
    _mm256_storeu_ps(y + o, v);
  }
#endif
  for (; o < out; ++o) {
    float acc = 0.0f;
    for (Index k = 0; k < in; ++k) acc = std::fma(x[k], WT[k * out + o], acc);
    const float v = b[o] + acc;
    y[o] = relu && v < 0.0f ? 0.0f : v;
  }
}

}  // namespace ddpg::cpu
