// The kernels' start-up checks. cpu::matches_aten(): each kernel against its
// ATen op once, on inputs shaped to reach vector tails and every branch of the
// cascade sum (about a millisecond, the first time the kernels are asked for).
// cpu::linear_one_exact(): acting's one-row layer against the BLAS, per shape.
#include <torch/torch.h>

#include <cstring>
#include <functional>

#include "ddpg/cpu_kernels.h"
#include "ddpg/ddpg.h"

namespace ddpg::cpu {
namespace {

// Pseudo-random values in [-scale, scale) that leave LibTorch's generator alone.
torch::Tensor values(std::initializer_list<std::int64_t> sizes, float scale = 2.0f) {
  static std::uint64_t state = 0x2545F4914F6CDD1Dull;
  auto t = torch::empty(sizes);
  float* p = t.data_ptr<float>();
  for (std::int64_t i = 0; i < t.numel(); ++i) {
    state ^= state >> 12, state ^= state << 25, state ^= state >> 27;
    p[i] = scale * (static_cast<float>((state * 0x2545F4914F6CDD1Dull) >> 40) / 8388608.0f - 1.0f);
  }
  return t;
}

bool same(const torch::Tensor& expected, const torch::Tensor& actual) {
  const auto e = expected.contiguous(), a = actual.contiguous();
  return e.numel() == a.numel() &&
         std::memcmp(e.data_ptr<float>(), a.data_ptr<float>(), sizeof(float) * static_cast<std::size_t>(e.numel())) == 0;
}

float* p(const torch::Tensor& t) { return t.data_ptr<float>(); }

}  // namespace

std::string matches_aten() {
  torch::NoGradGuard no_grad;
  const std::int64_t rows = 37, in = 5, out = 45, n = rows * out;
  const auto x = values({rows, in}), W = values({out, in}), b = values({out}), dy = values({rows, out});
  auto y = torch::empty({rows, out}), dW = torch::empty({out, in}), db = torch::empty({out}), dx = torch::empty({rows, in});
  linear(p(x), p(W), p(b), p(y), rows, in, out);
  if (!same(at::addmm(b, x, W.t()), y)) return "linear";
  linear_weight_grads(p(x), p(dy), p(dW), p(db), rows, in, out);
  if (!same(dy.t().mm(x), dW) || !same(dy.sum(0), db)) return "linear_weight_grads";
  linear_input_grad(p(dy), p(W), p(dx), rows, in, out);
  if (!same(dy.mm(W), dx)) return "linear_input_grad";

  const auto big = values({1000}, 50.0f);
  if (!same(big.sum(), torch::tensor(sum(p(big), big.numel())))) return "sum";
  for (const auto& m : {dy, values({300, 3}), values({20, 40})}) {
    auto sums = torch::empty({m.size(1)});
    column_sums(p(m), m.size(0), m.size(1), p(sums));
    if (!same(m.sum(0), sums)) return "column_sums";
  }

  auto h = y.clone();
  relu(p(h), n);
  if (!same(torch::relu(y), h)) return "relu";
  auto t = y.clone();
  tanh(p(t), n);
  if (!same(torch::tanh(y), t)) return "tanh";
  auto grad = torch::empty({rows, out});
  relu_backward(p(dy), out, p(h), p(grad), rows, out);
  if (!same(at::threshold_backward(dy, h, 0), grad)) return "relu_backward";
  tanh_backward(p(dy), out, p(t), p(grad), rows, out);
  if (!same(at::tanh_backward(dy, t), grad)) return "tanh_backward";

  const auto r = values({rows, 1}, 8.0f), q = values({rows, 1}, 40.0f), terminal = (values({rows, 1}) > 1.0f).to(torch::kFloat32);
  auto target = torch::empty({rows, 1}), dq = torch::empty({rows, 1});
  for (bool mask : {false, true}) {
    td_target(p(r), p(terminal), p(q), p(target), rows, 0.99, mask);
    if (!same(ddpg::td_target(r, terminal, q, 0.99, mask), target)) return "td_target";
  }
  const float loss = mse_loss_and_grad(p(q), p(target), p(dq), rows);
  if (!same(torch::mse_loss(q, target), torch::tensor(loss)) ||
      !same(at::mse_loss_backward(torch::ones({}), q, target, at::Reduction::Mean), dq))
    return "mse_loss_and_grad";

  for (double decay : {0.0, 0.01}) {
    auto param = values({n}), mine = param.clone(), m = torch::zeros({n}), v = torch::zeros({n});
    torch::optim::Adam adam({param}, torch::optim::AdamOptions(1e-3).weight_decay(decay));
    for (std::int64_t step = 1; step <= 2; ++step) {
      const auto g = values({n});
      param.mutable_grad() = g.clone();
      adam.step();
      cpu::adam(p(mine), p(g), p(m), p(v), n, {1e-3, 0.9, 0.999, 1e-8, decay, step});
    }
    if (!same(param, mine)) return "adam";
  }
  auto soft = values({n}), expected = soft.clone();
  const auto source = values({n});
  expected.mul_(1.0 - 0.001).add_(source, 0.001);
  soft_update(p(soft), p(source), n, 0.001);
  if (!same(expected, soft)) return "soft_update";
  return "";
}

bool linear_one_exact(Index in, Index out) {
  if (!available()) return false;
  const auto W = values({out, in}), b = values({out});
  auto WT = torch::empty({in, out}), y_blas = torch::empty({out}), y_one = torch::empty({out});
  transpose(p(W), p(WT), out, in);
  for (int trial = 0; trial < 4; ++trial) {
    const auto x = values({in});
    linear(p(x), p(W), p(b), p(y_blas), 1, in, out);
    linear_one(p(x), p(WT), p(b), p(y_one), in, out, /*relu=*/false);
    if (!same(y_blas, y_one)) return false;
  }
  return true;
}

}  // namespace ddpg::cpu
