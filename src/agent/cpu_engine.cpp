// The CPU engine (cpu_engine.h): DDPG's update and acting as plain loops and
// BLAS calls on raw float32 arrays, in the reference's order.
//
// Row-major throughout. For a dense layer z = x W^T + b, y = act(z), with
// dL/dz = dz [n, out]:  dW = dz^T x [out, in],  db = column sums of dz,
// dx = dz W [n, in]. Batch norm of a layer's input x [n, c] in train mode:
// x-hat = (x - mean) / sqrt(var + eps) with each column's mean and biased
// variance, y = gamma x-hat + beta, and from dy: dgamma = sum dy x-hat,
// dbeta = sum dy, dx = gamma / sqrt(var + eps) (dy - mean dy - x-hat mean(dy x-hat)).
// The loops are compiled for AVX-512, AVX2 + FMA and
// baseline x86-64 and picked at load time (GCC's target_clones); the BLAS
// picks its own kernels.
#include "ddpg/agent/cpu_engine.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include <torch/torch.h>

#include "ddpg/agent/update_math.h"

#ifdef DDPG_HAVE_BLAS
#include <cblas.h>
#endif

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(DDPG_NO_CLONES)
#define DDPG_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#define DDPG_CLONES_TEXT "AVX-512, AVX2 + FMA and baseline x86-64 loops, chosen at load time"
#else
#define DDPG_CLONES
#define DDPG_CLONES_TEXT "loops for the compiler's default target"
#endif

namespace ddpg {

std::string cpu_engine_build_description() {
#ifdef DDPG_HAVE_BLAS
  return std::string("cblas_sgemm from ") + DDPG_BLAS_NAME + ", " + DDPG_CLONES_TEXT;
#else
  return "not built: no BLAS with cblas.h was found at configure time (install libopenblas-dev)";
#endif
}

namespace cpu {
namespace {

void resize(std::vector<float>& v, Index n) {
  if (static_cast<Index>(v.size()) != n) v.resize(static_cast<std::size_t>(n));
}

// c [m, n] = a [m, k] (or a^T) times b [k, n] (or b^T), plus beta c; row-major.
void gemm(bool trans_a, bool trans_b, Index m, Index n, Index k, const float* a, Index lda, const float* b, Index ldb,
          float beta, float* c, Index ldc) {
#ifdef DDPG_HAVE_BLAS
  cblas_sgemm(CblasRowMajor, trans_a ? CblasTrans : CblasNoTrans, trans_b ? CblasTrans : CblasNoTrans,
              static_cast<blasint>(m), static_cast<blasint>(n), static_cast<blasint>(k), 1.0f, a,
              static_cast<blasint>(lda), b, static_cast<blasint>(ldb), beta, c, static_cast<blasint>(ldc));
#else
  // No BLAS: the same product as a plain triple loop, so that the engine's
  // tests still run (DDPG does not use the engine in such a build).
  for (Index i = 0; i < m; ++i)
    for (Index j = 0; j < n; ++j) {
      float s = 0.0f;
      for (Index p = 0; p < k; ++p) s += (trans_a ? a[p * lda + i] : a[i * lda + p]) * (trans_b ? b[j * ldb + p] : b[p * ldb + j]);
      c[i * ldc + j] = s + (beta == 0.0f ? 0.0f : beta * c[i * ldc + j]);
    }
#endif
}

DDPG_CLONES void activate(float* __restrict y, Index n, Activation a) {
  if (a == Activation::kRelu)
    for (Index i = 0; i < n; ++i) y[i] = relu(y[i]);
  else if (a == Activation::kTanh)
    for (Index i = 0; i < n; ++i) y[i] = std::tanh(y[i]);
}

// dz = d act'(z), written through the activation's output h; d's rows are d_stride apart.
DDPG_CLONES void activation_grad(const float* __restrict d, Index d_stride, const float* __restrict h,
                                 float* __restrict dz, Index rows, Index cols, Activation a) {
  for (Index r = 0; r < rows; ++r) {
    const float* dr = d + r * d_stride;
    const float* hr = h + r * cols;
    float* out = dz + r * cols;
    if (a == Activation::kRelu)
      for (Index c = 0; c < cols; ++c) out[c] = relu_grad(dr[c], hr[c]);
    else if (a == Activation::kTanh)
      for (Index c = 0; c < cols; ++c) out[c] = tanh_grad(dr[c], hr[c]);
    else
      std::copy_n(dr, cols, out);
  }
}

// Summed in double: a bias gradient is often a small difference of large terms,
// and Adam magnifies its error where it is near eps (LibTorch's sum is a cascade,
// as accurate; a float32 running sum over 256 rows was not, and showed in training).
DDPG_CLONES void column_sums(const float* __restrict x, Index rows, Index cols, double* __restrict acc,
                             float* __restrict out) {
  std::fill_n(acc, cols, 0.0);
  for (Index r = 0; r < rows; ++r) {
    const float* xr = x + r * cols;
    for (Index c = 0; c < cols; ++c) acc[c] += xr[c];
  }
  for (Index c = 0; c < cols; ++c) out[c] = static_cast<float>(acc[c]);
}

// Copies x [rows, cols] into columns [col, col + cols) of out, whose rows are out_cols wide.
void copy_columns(const float* x, Index x_stride, Index rows, Index cols, float* out, Index out_cols, Index col) {
  for (Index r = 0; r < rows; ++r) std::copy_n(x + r * x_stride, cols, out + r * out_cols + col);
}

DDPG_CLONES void adam_loop(float* __restrict p, const float* __restrict g, float* __restrict m, float* __restrict v,
                           Index n, float lr_over_bc1, float one_over_sqrt_bc2, float beta1, float beta2, float eps,
                           float weight_decay) {
  const float c1 = 1.0f - beta1, c2 = 1.0f - beta2;
  for (Index i = 0; i < n; ++i) {
    const float gi = g[i] + weight_decay * p[i];
    m[i] = beta1 * m[i] + c1 * gi;
    v[i] = beta2 * v[i] + c2 * gi * gi;
    p[i] -= lr_over_bc1 * m[i] / (std::sqrt(v[i]) * one_over_sqrt_bc2 + eps);
  }
}

DDPG_CLONES void soft_update_loop(float* __restrict target, const float* __restrict source, Index n, float tau) {
  const float keep = 1.0f - tau;
  for (Index i = 0; i < n; ++i) target[i] = ddpg::soft_update(target[i], source[i], keep, tau);
}

// y = b + x W^T for one input row, from WT = W^T [in, out]: outputs in
// blocks held in registers, one multiply-add per output and input.
template <long B>
inline void dense_one_block(const float* __restrict x, const float* __restrict WT, const float* __restrict b,
                            float* __restrict y, Index in, Index out, Index o) {
  float acc[B];
  for (long j = 0; j < B; ++j) acc[j] = b[o + j];
  for (Index i = 0; i < in; ++i) {
    const float xi = x[i];
    const float* w = WT + i * out + o;
    for (long j = 0; j < B; ++j) acc[j] += xi * w[j];
  }
  for (long j = 0; j < B; ++j) y[o + j] = acc[j];
}

DDPG_CLONES void dense_one(const float* __restrict x, const float* __restrict WT, const float* __restrict b,
                           float* __restrict y, Index in, Index out) {
  Index o = 0;
  for (; o + 64 <= out; o += 64) dense_one_block<64>(x, WT, b, y, in, out, o);
  for (; o + 8 <= out; o += 8) dense_one_block<8>(x, WT, b, y, in, out, o);
  for (; o < out; ++o) dense_one_block<1>(x, WT, b, y, in, out, o);
}

// WT [in, out] = W [out, in]^T, in tiles that stay in cache.
DDPG_CLONES void transpose(const float* __restrict W, float* __restrict WT, Index out, Index in) {
  constexpr Index T = 16;
  for (Index o0 = 0; o0 < out; o0 += T)
    for (Index i0 = 0; i0 < in; i0 += T)
      for (Index o = o0; o < std::min(o0 + T, out); ++o)
        for (Index i = i0; i < std::min(i0 + T, in); ++i) WT[i * out + o] = W[o * in + i];
}

// Batch norm in train mode on x [n, c]: each column's mean and biased variance over the rows, in
// double as LibTorch's CPU kernel accumulates them; y = gamma x-hat + beta. The running statistics
// move by the momentum, the variance's unbiased (BatchNorm1d's update), and the batch count by one.
DDPG_CLONES void norm_batch(const float* __restrict x, Index n, Index c, Mlp::Norm& norm, double* __restrict mean,
                            double* __restrict var, float* __restrict xhat, float* __restrict inv_std,
                            float* __restrict y) {
  std::fill_n(mean, c, 0.0);
  std::fill_n(var, c, 0.0);
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) mean[j] += x[r * c + j];
  for (Index j = 0; j < c; ++j) mean[j] /= static_cast<double>(n);
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) {
      const double d = x[r * c + j] - mean[j];
      var[j] += d * d;
    }
  const double m = norm.momentum;
  for (Index j = 0; j < c; ++j) {
    const double biased = var[j] / static_cast<double>(n);
    inv_std[j] = static_cast<float>(1.0 / std::sqrt(biased + norm.eps));
    norm.running_mean[j] = static_cast<float>(m * mean[j] + (1 - m) * norm.running_mean[j]);
    const double unbiased = n > 1 ? var[j] / static_cast<double>(n - 1) : biased;
    norm.running_var[j] = static_cast<float>(m * unbiased + (1 - m) * norm.running_var[j]);
  }
  ++*norm.batches_tracked;
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) {
      const float h = static_cast<float>(x[r * c + j] - mean[j]) * inv_std[j];
      xhat[r * c + j] = h;
      y[r * c + j] = h * norm.gamma[j] + norm.beta[j];
    }
}

// Batch norm in eval mode: y = (x - running mean) gamma / sqrt(running var + eps) + beta.
DDPG_CLONES void norm_running(const float* __restrict x, Index n, Index c, const Mlp::Norm& norm,
                              float* __restrict scale, float* __restrict y) {
  for (Index j = 0; j < c; ++j)
    scale[j] = static_cast<float>(norm.gamma[j] / std::sqrt(static_cast<double>(norm.running_var[j]) + norm.eps));
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) y[r * c + j] = (x[r * c + j] - norm.running_mean[j]) * scale[j] + norm.beta[j];
}

// Batch norm's backward in train mode from dy [n, c] (rows d_stride apart): dgamma and dbeta (where
// given), and dx [n, c] (where given). Column sums in double, as column_sums().
DDPG_CLONES void norm_backward(const float* __restrict d, Index d_stride, Index n, Index c,
                               const float* __restrict xhat, const float* __restrict inv_std,
                               const float* __restrict gamma, double* __restrict s1, double* __restrict s2,
                               float* __restrict dgamma, float* __restrict dbeta, float* __restrict dx) {
  std::fill_n(s1, c, 0.0);
  std::fill_n(s2, c, 0.0);
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) {
      const float dy = d[r * d_stride + j];
      s1[j] += dy;
      s2[j] += static_cast<double>(dy) * xhat[r * c + j];
    }
  if (dgamma)
    for (Index j = 0; j < c; ++j) {
      dgamma[j] = static_cast<float>(s2[j]);
      dbeta[j] = static_cast<float>(s1[j]);
    }
  if (!dx) return;
  const double inv_n = 1.0 / static_cast<double>(n);
  for (Index j = 0; j < c; ++j) {  // s1, s2 become the means of dy and of dy x-hat
    s1[j] *= inv_n;
    s2[j] *= inv_n;
  }
  for (Index r = 0; r < n; ++r)
    for (Index j = 0; j < c; ++j) {
      const float centred = d[r * d_stride + j] - static_cast<float>(s1[j]) - xhat[r * c + j] * static_cast<float>(s2[j]);
      dx[r * c + j] = gamma[j] * inv_std[j] * centred;
    }
}

float* ptr(const torch::Tensor& t) { return t.data_ptr<float>(); }

}  // namespace

Mlp::Mlp(const NetworkImpl& network, bool trained)
    : join(network.spec.second_input_layer),
      second_size(join >= 0 ? network.spec.second_input_size : 0),
      batch_statistics(network.is_training()) {
  const NetworkSpec& spec = network.spec;
  for (std::size_t l = 0; l < spec.layer_count(); ++l) {
    Layer layer;
    layer.activation = spec.activation(l);
    layer.out = spec.layer_output(l);
    layer.in = spec.layer_in(l);
    const torch::nn::Linear& linear = network.linear.at(l);
    TORCH_CHECK(linear->weight.size(0) == layer.out && linear->weight.size(1) == layer.in,
                "the CPU engine: a layer's weight does not have its spec's shape");
    layer.W = ptr(linear->weight);  // the parameters' memory, which never moves (agent_state.h)
    layer.b = ptr(linear->bias);
    if (trained) {
      layer.dW.resize(static_cast<std::size_t>(layer.out * layer.in));
      layer.db.resize(static_cast<std::size_t>(layer.out));
    }
    if (spec.normalizes(l)) {
      const torch::nn::BatchNorm1d& bn = network.norm.at(l);
      const auto& o = bn->options;
      TORCH_CHECK(o.affine() && o.track_running_stats() && o.momentum().has_value(),
                  "the CPU engine: batch norm without scale and shift, running statistics or a momentum");
      TORCH_CHECK(!trained || batch_statistics, "the CPU engine: a trained network's batch norm is in eval mode");
      Norm& norm = layer.norm;
      norm.size = spec.layer_input(l);
      norm.gamma = ptr(bn->weight);
      norm.beta = ptr(bn->bias);
      norm.running_mean = ptr(bn->running_mean);
      norm.running_var = ptr(bn->running_var);
      norm.batches_tracked = bn->num_batches_tracked.data_ptr<std::int64_t>();
      norm.eps = o.eps();
      norm.momentum = *o.momentum();
      if (trained) {
        norm.dgamma.resize(static_cast<std::size_t>(norm.size));
        norm.dbeta.resize(static_cast<std::size_t>(norm.size));
      }
    }
    layers.push_back(std::move(layer));
  }
}

void Mlp::forward(const float* x, const float* second, Index n, Tape& t) {
  const std::size_t L = layers.size();
  t.input.resize(L);
  t.output.resize(L);
  t.normed.resize(L);
  t.xhat.resize(L);
  t.inv_std.resize(L);
  const float* in = x;
  for (std::size_t l = 0; l < L; ++l) {
    Layer& layer = layers[l];
    if (Norm& norm = layer.norm; norm.size > 0) {  // normalize the state path, before the second input joins
      const Index c = norm.size;
      resize(t.normed[l], n * c);
      resize(t.inv_std[l], c);
      if (batch_statistics) {
        resize(t.xhat[l], n * c);
        t.mean.resize(static_cast<std::size_t>(c));
        t.var.resize(static_cast<std::size_t>(c));
        norm_batch(in, n, c, norm, t.mean.data(), t.var.data(), t.xhat[l].data(), t.inv_std[l].data(),
                   t.normed[l].data());
      } else {
        norm_running(in, n, c, norm, t.inv_std[l].data(), t.normed[l].data());
      }
      in = t.normed[l].data();
    }
    if (static_cast<int>(l) == join) {
      const Index own = layer.in - second_size;
      resize(t.joined, n * layer.in);
      copy_columns(in, own, n, own, t.joined.data(), layer.in, 0);
      copy_columns(second, second_size, n, second_size, t.joined.data(), layer.in, own);
      in = t.joined.data();
    }
    t.input[l] = in;
    resize(t.output[l], n * layer.out);
    float* y = t.output[l].data();
    for (Index r = 0; r < n; ++r) std::copy_n(layer.b, layer.out, y + r * layer.out);  // b, then += x W^T
    gemm(false, true, n, layer.out, layer.in, in, layer.in, layer.W, layer.in, 1.0f, y, layer.out);
    activate(y, n * layer.out, layer.activation);
    in = y;
  }
}

void Mlp::backward(const Tape& t, const float* d_out, Index n, bool weight_grads, float* d_second, Scratch& s) {
  const int L = static_cast<int>(layers.size());
  s.dz.resize(static_cast<std::size_t>(L));
  s.dx.resize(static_cast<std::size_t>(L));
  s.dn.resize(static_cast<std::size_t>(L));
  const float* d = d_out;  // dL/d(this layer's output), rows d_stride apart
  Index d_stride = layers.back().out;
  for (int l = L - 1; l >= 0; --l) {
    const auto i = static_cast<std::size_t>(l);
    Layer& layer = layers[i];
    auto& dz = s.dz[i];
    resize(dz, n * layer.out);
    activation_grad(d, d_stride, t.output[i].data(), dz.data(), n, layer.out, layer.activation);
    if (weight_grads) {
      gemm(true, false, layer.out, layer.in, n, dz.data(), layer.out, t.input[i], layer.in, 0.0f, layer.dW.data(),
           layer.in);
      s.sums.resize(static_cast<std::size_t>(layer.out));
      column_sums(dz.data(), n, layer.out, s.sums.data(), layer.db.data());
    }
    const bool second_here = d_second && l == join;
    const bool more_below = l > 0 && (weight_grads || (d_second && l > join));
    const bool norm_grads = weight_grads && layer.norm.size > 0;  // batch norm's scale and shift
    if (!second_here && !more_below && !norm_grads) return;
    auto& dx = s.dx[i];
    resize(dx, n * layer.in);
    gemm(false, false, n, layer.in, layer.out, dz.data(), layer.out, layer.W, layer.in, 0.0f, dx.data(), layer.in);
    if (second_here)  // the second input joins after batch norm: its gradient is dx's last columns
      copy_columns(dx.data() + (layer.in - second_size), layer.in, n, second_size, d_second, second_size, 0);
    d = dx.data();  // its first columns are dL/d(the previous layer's output), or of its batch norm's
    d_stride = layer.in;
    if (Norm& norm = layer.norm; norm.size > 0 && (more_below || norm_grads)) {
      TORCH_CHECK(batch_statistics, "the CPU engine: backward through batch norm in eval mode");
      const Index c = norm.size;
      auto& dn = s.dn[i];
      if (more_below) resize(dn, n * c);
      s.sums.resize(static_cast<std::size_t>(c));
      s.sums2.resize(static_cast<std::size_t>(c));
      norm_backward(d, d_stride, n, c, t.xhat[i].data(), t.inv_std[i].data(), norm.gamma, s.sums.data(),
                    s.sums2.data(), norm_grads ? norm.dgamma.data() : nullptr,
                    norm_grads ? norm.dbeta.data() : nullptr, more_below ? dn.data() : nullptr);
      d = dn.data();
      d_stride = c;
    }
    if (!more_below) return;
  }
}

void Mlp::forward_one(const float* x, float* y) {
  // The weights transposed, so that outputs sit side by side in vector lanes;
  // redone after every change of the weights (weights_changed()).
  const std::size_t L = layers.size();
  if (one_stale_) {
    one_wt_.resize(L);
    for (std::size_t l = 0; l < L; ++l) {
      resize(one_wt_[l], layers[l].in * layers[l].out);
      transpose(layers[l].W, one_wt_[l].data(), layers[l].out, layers[l].in);
    }
    one_stale_ = false;
  }
  const float* in = x;
  for (std::size_t l = 0; l < L; ++l) {
    const Layer& layer = layers[l];
    if (const Norm& norm = layer.norm; norm.size > 0) {  // acting: batch norm with the running statistics
      resize(one_n_, 2 * norm.size);
      norm_running(in, 1, norm.size, norm, one_n_.data(), one_n_.data() + norm.size);
      in = one_n_.data() + norm.size;
    }
    float* out = y;
    if (l + 1 < L) {
      resize(one_h_[l % 2], layer.out);
      out = one_h_[l % 2].data();
    }
    dense_one(in, one_wt_[l].data(), layer.b, out, layer.in, layer.out);
    activate(out, layer.out, layer.activation);
    in = out;
  }
}

void adam(float* p, const float* g, float* m, float* v, Index n, const torch::optim::AdamOptions& o, std::int64_t step) {
  const double b1 = std::get<0>(o.betas()), b2 = std::get<1>(o.betas());
  const double bias_correction1 = 1.0 - std::pow(b1, static_cast<double>(step));
  const double bias_correction2 = 1.0 - std::pow(b2, static_cast<double>(step));
  adam_loop(p, g, m, v, n, static_cast<float>(o.lr() / bias_correction1),
            static_cast<float>(1.0 / std::sqrt(bias_correction2)), static_cast<float>(b1), static_cast<float>(b2),
            static_cast<float>(o.eps()), static_cast<float>(o.weight_decay()));
}

void soft_update(float* target, const float* source, Index n, float tau) { soft_update_loop(target, source, n, tau); }

}  // namespace cpu

std::string CpuEngine::declines(const NetworkSpec& actor, const NetworkSpec& critic, const torch::Device& device) {
#ifndef DDPG_HAVE_BLAS
  (void)actor, (void)critic, (void)device;
  return "this build has no BLAS for it (install libopenblas-dev and reconfigure)";
#else
  if (!device.is_cpu()) return "it runs on the CPU only, and the device is " + device.str();
  (void)actor, (void)critic;
  return "";
#endif
}

struct CpuEngine::Impl {
  // A trained network with its Adam state: per parameter its memory, gradient and moments.
  struct Trained {
    cpu::Mlp net;
    AdamState& adam;
    struct Slot {
      float *p, *g, *m, *v;
      cpu::Index n;
    };
    std::vector<Slot> slots;

    Trained(cpu::Mlp mlp, AdamState& a) : net(std::move(mlp)), adam(a) {
      // The module's parameters() order: each layer's weight and bias, then its batch norm's scale and shift.
      std::size_t i = 0;
      const auto add = [&](float* p, float* g, cpu::Index n) {
        const torch::Tensor& m = adam.exp_avg.at(i), &v = adam.exp_avg_sq.at(i);
        TORCH_CHECK(m.numel() == n && v.numel() == n, "the CPU engine: Adam's state does not match its parameter");
        slots.push_back({p, g, m.data_ptr<float>(), v.data_ptr<float>(), n});
        ++i;
      };
      for (auto& l : net.layers) {
        add(l.W, l.dW.data(), l.out * l.in);
        add(l.b, l.db.data(), l.out);
        if (l.norm.size == 0) continue;
        add(l.norm.gamma, l.norm.dgamma.data(), l.norm.size);
        add(l.norm.beta, l.norm.dbeta.data(), l.norm.size);
      }
      TORCH_CHECK(i == adam.exp_avg.size(), "the CPU engine: Adam's state has other parameters than the network");
    }
    // optimizer.step(): Adam on each parameter, the step count shared.
    void step() {
      const auto options = torch::optim::AdamOptions(adam.lr).weight_decay(adam.weight_decay);
      ++adam.step;
      for (auto& s : slots) cpu::adam(s.p, s.g, s.m, s.v, s.n, options, adam.step);
    }
  };

  AgentState& state;
  Trained actor, critic;
  cpu::Mlp actor_target, critic_target;
  cpu::Mlp::Tape next_actor, next_critic, critic_tape, actor_tape, actor_critic;
  cpu::Mlp::Scratch scratch;
  std::vector<float> y, d_q, d_action;
  std::uint64_t seen_version;

  explicit Impl(AgentState& s)
      : state(s),
        actor{cpu::Mlp(*s.actor_, true), s.actor_adam_},
        critic{cpu::Mlp(*s.critic_, true), s.critic_adam_},
        actor_target(*s.actor_target_, false),
        critic_target(*s.critic_target_, false),
        seen_version(s.version()) {}

  static void soft_update(cpu::Mlp& target, const cpu::Mlp& source, float tau) {
    for (std::size_t l = 0; l < target.layers.size(); ++l) {
      auto& t = target.layers[l];
      const auto& s = source.layers[l];
      cpu::soft_update(t.W, s.W, t.out * t.in, tau);
      cpu::soft_update(t.b, s.b, t.out, tau);
      if (t.norm.size == 0) continue;  // batch norm: its scale and shift, and its running statistics
      for (auto [to, from] : {std::pair{t.norm.gamma, s.norm.gamma}, std::pair{t.norm.beta, s.norm.beta},
                              std::pair{t.norm.running_mean, s.norm.running_mean},
                              std::pair{t.norm.running_var, s.norm.running_var}})
        cpu::soft_update(to, from, t.norm.size, tau);
    }
  }

  void update(const Batch& b, bool update_actor) {
    const cpu::Index n = b.states.size(0);
    const Config& c = state.config();
    const float* s = b.states.data_ptr<float>();
    const float* r = b.rewards.data_ptr<float>();
    const float* terminal = b.terminals.data_ptr<float>();
    y.resize(static_cast<std::size_t>(n));
    d_q.resize(static_cast<std::size_t>(n));
    d_action.resize(static_cast<std::size_t>(n * state.action_size()));
    const float inv_n = 1.0f / static_cast<float>(n);
    UpdateSums& sums = state.sums_;

    // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1})), times (1 - terminal) when masking
    actor_target.forward(b.next_states.data_ptr<float>(), nullptr, n, next_actor);
    critic_target.forward(b.next_states.data_ptr<float>(), next_actor.out(), n, next_critic);
    const float gamma = static_cast<float>(c.gamma);
    const float* next_q = next_critic.out();
    for (cpu::Index i = 0; i < n; ++i) y[i] = td_target(r[i], terminal[i], next_q[i], gamma, c.mask_terminals);

    // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2
    critic.net.forward(s, b.actions.data_ptr<float>(), n, critic_tape);
    const float* q = critic_tape.out();
    float loss = 0.0f, q_sum = 0.0f;
    for (cpu::Index i = 0; i < n; ++i) {
      loss += squared_error(q[i], y[i]);
      q_sum += q[i];
      d_q[i] = squared_error_grad(q[i], y[i], inv_n);
    }
    critic.net.backward(critic_tape, d_q.data(), n, /*weight_grads=*/true, nullptr, scratch);
    critic.step();
    *sums.critic_loss.data_ptr<float>() += loss * inv_n;
    *sums.q.data_ptr<float>() += q_sum * inv_n;
    ++sums.count;
    if (!update_actor) return;  // policy_frequency: the actor and the targets wait for their step

    // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s))
    // against the just-updated critic, chaining dQ/da into the actor
    actor.net.forward(s, nullptr, n, actor_tape);
    critic.net.forward(s, actor_tape.out(), n, actor_critic);
    float q_actor_sum = 0.0f;
    for (cpu::Index i = 0; i < n; ++i) q_actor_sum += actor_critic.out()[i];
    std::fill(d_q.begin(), d_q.end(), -inv_n);
    critic.net.backward(actor_critic, d_q.data(), n, /*weight_grads=*/false, d_action.data(), scratch);
    actor.net.backward(actor_tape, d_action.data(), n, /*weight_grads=*/true, nullptr, scratch);
    actor.step();
    actor.net.weights_changed();

    // Update the target networks
    soft_update(actor_target, actor.net, static_cast<float>(c.tau));
    soft_update(critic_target, critic.net, static_cast<float>(c.tau));

    *sums.actor_loss.data_ptr<float>() += -q_actor_sum * inv_n;
    ++sums.actor_count;
  }

  void act(const float* observation, float* action) {
    if (state.version() != seen_version) {  // loaded or assigned since the last call: other weights
      actor.net.weights_changed();
      seen_version = state.version();
    }
    actor.net.forward_one(observation, action);
  }
};

CpuEngine::CpuEngine(AgentState& state)
    : state_(state),
      impl_(std::make_unique<Impl>(state)),
      rows_(state.config().batch_size, state.observation_size(), state.action_size(), torch::kCPU) {}
CpuEngine::~CpuEngine() = default;
void CpuEngine::update(const Batch& batch, bool update_actor) { impl_->update(batch, update_actor); }
void CpuEngine::act_one(const float* observation, float* action) { impl_->act(observation, action); }
void CpuEngine::update(const std::vector<bool>& updating, const std::vector<bool>& actor) {
  if (updating.at(0)) impl_->update(rows_.batch(), actor.empty() || actor[0]);
}
UpdateStats CpuEngine::take_update_stats(std::int64_t) { return take_stats(state_.sums_); }

}  // namespace ddpg
