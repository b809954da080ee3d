#pragma once
// Plain loops for the CPU update and for acting, on raw float32 arrays.
//
// Each computes the same bits as the ATen op it stands in for (Debian's
// LibTorch 1.13, whose CPU kernels run at AVX2): the same sgemm_ call with the
// same arguments, the same fused multiply-adds, at::sum's cascade order, and
// SLEEF's tanh through the very functions LibTorch calls. What they leave out
// is the dispatcher, TensorIterator and allocation: most of an update's time
// for networks this small (BENCHMARKS.md, speed notes).
// tests/cpu_kernels_test.cpp compares every one with its ATen op, bit for bit.
#include <cstdint>
#include <string>

namespace ddpg::cpu {

using Index = std::int64_t;

// The kernels need LibTorch's own sgemm_ and Sleef_tanhf8_u10 to be reachable
// (Debian's LibTorch links the system's BLAS and libsleef), a CPU with AVX2 and
// FMA, and, checked once per process, to give the same bits as this LibTorch's
// ATen ops on a few inputs (a LibTorch whose kernels run at AVX-512 or fuse
// differently fails it). Elsewhere, and on CUDA, the callers use the ATen ops.
bool available();
// Why available() is false ("" when it is true).
std::string unavailable_reason();
// The check: the first kernel whose bits differ from its ATen op's, "" when none (cpu_kernels_check.cpp).
std::string matches_aten();
// Whether the update and acting use the kernels: available() unless turned
// off (ATen ops instead, e.g. for side-by-side benchmarks and parity tests).
bool enabled();
void set_enabled(bool on);  // on is ignored where !available()

// --- layers ---------------------------------------------------------------
// y[rows, out] = x[rows, in] W^T + b, W [out, in] (at::addmm: b's rows, then sgemm with beta = 1).
void linear(const float* x, const float* W, const float* b, float* y, Index rows, Index in, Index out);
// dW[out, in] = dy^T x and db[out] = dy summed over rows (at::mm, at::sum), dy [rows, out].
void linear_weight_grads(const float* x, const float* dy, float* dW, float* db, Index rows, Index in, Index out);
// dx[rows, in] = dy W (at::mm).
void linear_input_grad(const float* dy, const float* W, float* dx, Index rows, Index in, Index out);

void relu(float* x, Index n);
// out[r, c] = d[r, c] where h[r, c] > 0, else 0 (threshold_backward at 0); d's rows d_stride apart.
void relu_backward(const float* d, Index d_stride, const float* h, float* out, Index rows, Index cols);
void tanh(float* x, Index n);
// out[r, c] = d[r, c] (1 - y[r, c]^2) (tanh_backward); d's rows d_stride apart.
void tanh_backward(const float* d, Index d_stride, const float* y, float* out, Index rows, Index cols);
// Copies a [rows, cols] block into columns [col, col + cols) of out, whose rows are out_cols wide (at::cat).
void copy_columns(const float* x, Index rows, Index cols, float* out, Index out_cols, Index col);

// --- reductions, in at::sum's order ---------------------------------------
float sum(const float* x, Index n);
void column_sums(const float* x, Index rows, Index cols, float* out);
float mean(const float* x, Index n);  // sum / n, as at::mean on the CPU

// --- the update's elementwise steps -----------------------------------------
// y = r + gamma q, or r + gamma (1 - terminal) q when masking (ddpg::td_target).
void td_target(const float* r, const float* terminal, const float* q, float* y, Index n, double gamma, bool mask);
// d(MSE(q, y))/dq for a mean over n (at::mse_loss_backward with grad 1); returns MSE(q, y).
float mse_loss_and_grad(const float* q, const float* y, float* grad, Index n);

// One step of torch::optim::Adam (no amsgrad) on n parameters; `step` counts this one.
struct AdamStep {
  double lr, beta1, beta2, eps, weight_decay;
  std::int64_t step;
};
void adam(float* param, const float* grad, float* exp_avg, float* exp_avg_sq, Index n, const AdamStep& s);
// target <- (1 - tau) target + tau source, as target.mul_(1 - tau).add_(source, tau).
void soft_update(float* target, const float* source, Index n, double tau);

// --- acting ------------------------------------------------------------------
// WT[in, out] = W[out, in]^T.
void transpose(const float* W, float* WT, Index out, Index in);
// y[out] = x[in] W^T + b for one input, from WT = W^T: the bits of at::addmm at batch 1
// here (OpenBLAS: one fused multiply-add chain per output over k in order, then + b).
void linear_one(const float* x, const float* WT, const float* b, float* y, Index in, Index out, bool relu);
// Whether linear_one gives linear()'s bits for this shape on this machine, tried on a few
// pseudo-random inputs. A BLAS may split a long sum into blocks (how long depends on the
// CPU: OpenBLAS here splits at k = 400), which one chain does not reproduce.
bool linear_one_exact(Index in, Index out);

}  // namespace ddpg::cpu
