#include "ddpg/networks.h"

#include <torch/torch.h>

#include "ddpg/cpu_kernels.h"

namespace ddpg {
namespace {

void init_final_layer(torch::nn::Linear& layer, double bound) {
  if (bound <= 0) return;  // keep PyTorch's default, as the report does
  torch::NoGradGuard no_grad;
  layer->weight.uniform_(-bound, bound);
  layer->bias.uniform_(-bound, bound);
}

// Tensors the kernels do not take go through the ATen op, which computes the same bits.
bool fast(const torch::Tensor& t) { return use_cpu_kernels(t); }
float* ptr(const torch::Tensor& t) { return t.data_ptr<float>(); }

// y = x W^T + b into y, as torch::nn::Linear computes it (addmm).
void linear_forward(const torch::nn::Linear& l, const torch::Tensor& x, torch::Tensor& y) {
  sized_buffer(y, x.size(0), l->weight.size(0), x);
  if (fast(x) && fast(l->weight))
    cpu::linear(ptr(x), ptr(l->weight), ptr(l->bias), ptr(y), x.size(0), x.size(1), y.size(1));
  else
    at::addmm_out(y, l->bias, x, l->weight.t());
}

void relu_in_place(torch::Tensor& x) {
  if (fast(x))
    cpu::relu(ptr(x), x.numel());
  else
    x.relu_();
}

void tanh_in_place(torch::Tensor& x) {
  if (fast(x))
    cpu::tanh(ptr(x), x.numel());
  else
    x.tanh_();
}

// out = cat(a, b) along columns.
void cat_columns(const torch::Tensor& a, const torch::Tensor& b, torch::Tensor& out) {
  sized_buffer(out, a.size(0), a.size(1) + b.size(1), a);
  if (fast(a) && fast(b)) {
    cpu::copy_columns(ptr(a), a.size(0), a.size(1), ptr(out), out.size(1), 0);
    cpu::copy_columns(ptr(b), b.size(0), b.size(1), ptr(out), out.size(1), a.size(1));
  } else {
    at::cat_out(out, {a, b}, 1);
  }
}

// Row-major with unit column stride: what the kernels' strided inputs accept.
bool rows_fast(const torch::Tensor& t) {
  return t.device().is_cpu() && t.scalar_type() == torch::kFloat32 && t.stride(1) == 1 && cpu::enabled();
}

// dL/d(pre-activation) of h = relu(x), from dL/dh = d (threshold_backward), into out.
const torch::Tensor& relu_grad(const torch::Tensor& d, const torch::Tensor& h, torch::Tensor& out) {
  sized_buffer(out, h.size(0), h.size(1), h);
  if (rows_fast(d) && fast(h))
    cpu::relu_backward(ptr(d), d.stride(0), ptr(h), ptr(out), h.size(0), h.size(1));
  else
    at::threshold_backward_out(out, d, h, 0);
  return out;
}

// The same for y = tanh(x) (tanh_backward).
const torch::Tensor& tanh_grad(const torch::Tensor& d, const torch::Tensor& y, torch::Tensor& out) {
  sized_buffer(out, y.size(0), y.size(1), y);
  if (rows_fast(d) && fast(y))
    cpu::tanh_backward(ptr(d), d.stride(0), ptr(y), ptr(out), y.size(0), y.size(1));
  else
    at::tanh_backward_out(out, d, y);
  return out;
}

// dL/dx of y = x W^T + b for dL/dy = dy, into dx.
const torch::Tensor& input_grad(const torch::nn::Linear& l, const torch::Tensor& dy, torch::Tensor& dx) {
  sized_buffer(dx, dy.size(0), l->weight.size(1), dy);
  if (fast(dy) && fast(l->weight))
    cpu::linear_input_grad(ptr(dy), ptr(l->weight), ptr(dx), dy.size(0), dx.size(1), dy.size(1));
  else
    at::mm_out(dx, dy, l->weight);
  return dx;
}

// The gradients of y = x W^T + b for dL/dy = dy, computed as autograd's
// addmm backward does (mm_mat2_backward for W, sum_to for b), written
// straight into the parameters' .grad views.
void linear_weight_grads(torch::nn::Linear& l, const torch::Tensor& x, const torch::Tensor& dy) {
  auto& weight_grad = l->weight.mutable_grad();
  auto& bias_grad = l->bias.mutable_grad();
  if (fast(x) && fast(dy) && weight_grad.is_contiguous()) {
    cpu::linear_weight_grads(ptr(x), ptr(dy), ptr(weight_grad), ptr(bias_grad), x.size(0), x.size(1), dy.size(1));
    return;
  }
  at::mm_out(weight_grad, dy.t(), x);
  auto bias_row = bias_grad.view({1, -1});
  at::sum_out(bias_row, dy, {0}, /*keepdim=*/true);
}

}  // namespace

torch::Tensor& sized_buffer(torch::Tensor& t, std::int64_t rows, std::int64_t cols, const torch::Tensor& like) {
  if (!t.defined() || t.size(0) != rows || t.size(1) != cols || t.device() != like.device())
    t = torch::empty({rows, cols}, like.options());
  return t;
}

bool use_cpu_kernels(const torch::Tensor& t) {
  return t.device().is_cpu() && t.scalar_type() == torch::kFloat32 && t.is_contiguous() && cpu::enabled();
}

ActorImpl::ActorImpl(std::int64_t observation_size, std::int64_t action_size,
                     std::vector<std::int64_t> hidden, double final_layer_init) {
  linear1 = register_module("linear1", torch::nn::Linear(observation_size, hidden.at(0)));
  linear2 = register_module("linear2", torch::nn::Linear(hidden.at(0), hidden.at(1)));
  linear3 = register_module("linear3", torch::nn::Linear(hidden.at(1), action_size));
  init_final_layer(linear3, final_layer_init);
}

torch::Tensor ActorImpl::forward(const torch::Tensor& state) {
  auto y = torch::relu(linear1(state));
  y = torch::relu(linear2(y));
  return torch::tanh(linear3(y));
}

void ActorImpl::forward(const torch::Tensor& state, ActorActivations& a) {
  linear_forward(linear1, state, a.h1);
  relu_in_place(a.h1);
  linear_forward(linear2, a.h1, a.h2);
  relu_in_place(a.h2);
  linear_forward(linear3, a.h2, a.action);
  tanh_in_place(a.action);
}

void ActorImpl::backward(const torch::Tensor& state, ActorActivations& a, const torch::Tensor& d_action) {
  const auto& d3 = tanh_grad(d_action, a.action, a.d3);
  linear_weight_grads(linear3, a.h2, d3);
  const auto& d2 = relu_grad(input_grad(linear3, d3, a.dx3), a.h2, a.d2);
  linear_weight_grads(linear2, a.h1, d2);
  const auto& d1 = relu_grad(input_grad(linear2, d2, a.dx2), a.h1, a.d1);
  linear_weight_grads(linear1, state, d1);
}

CriticImpl::CriticImpl(std::int64_t observation_size, std::int64_t action_size,
                       std::vector<std::int64_t> hidden, int action_layer_, double final_layer_init)
    : action_layer(action_layer_) {
  const std::int64_t in1 = observation_size + (action_layer == 1 ? action_size : 0);
  const std::int64_t in2 = hidden.at(0) + (action_layer == 2 ? action_size : 0);
  linear1 = register_module("linear1", torch::nn::Linear(in1, hidden.at(0)));
  linear2 = register_module("linear2", torch::nn::Linear(in2, hidden.at(1)));
  linear3 = register_module("linear3", torch::nn::Linear(hidden.at(1), 1));
  init_final_layer(linear3, final_layer_init);
}

torch::Tensor CriticImpl::forward(const torch::Tensor& state, const torch::Tensor& action) {
  if (action_layer == 1) {
    auto x = torch::relu(linear1(torch::cat({state, action}, 1)));
    x = torch::relu(linear2(x));
    return linear3(x);
  }
  auto x = torch::relu(linear1(state));
  x = torch::relu(linear2(torch::cat({x, action}, 1)));
  return linear3(x);
}

void CriticImpl::forward(const torch::Tensor& state, const torch::Tensor& action, CriticActivations& a) {
  a.action_size = action.size(1);
  if (action_layer == 1) {
    cat_columns(state, action, a.x1);
    linear_forward(linear1, a.x1, a.h1);
    relu_in_place(a.h1);
    a.x2 = a.h1;
  } else {
    a.x1 = state;
    linear_forward(linear1, state, a.h1);
    relu_in_place(a.h1);
    cat_columns(a.h1, action, a.x2);
  }
  linear_forward(linear2, a.x2, a.h2);
  relu_in_place(a.h2);
  linear_forward(linear3, a.h2, a.q);
}

torch::Tensor CriticImpl::backward(CriticActivations& a, const torch::Tensor& d_q, bool weight_grads,
                                   bool action_grad) {
  // The action's columns of the input where it joins: cat(state, action) or cat(h1, action).
  auto action_part = [&](const torch::Tensor& d_input) {
    return d_input.narrow(1, d_input.size(1) - a.action_size, a.action_size);
  };
  // Q = linear3(h2), h2 = relu(linear2(x2))
  if (weight_grads) linear_weight_grads(linear3, a.h2, d_q);
  const auto& d2 = relu_grad(input_grad(linear3, d_q, a.dx3), a.h2, a.d2);
  if (weight_grads) linear_weight_grads(linear2, a.x2, d2);
  const auto& dx2 = input_grad(linear2, d2, a.dx2);
  torch::Tensor d_action;
  if (action_layer == 2 && action_grad) d_action = action_part(dx2);
  // Layer 1 is needed for its weights, or for the action where it joins there.
  if (!weight_grads && !(action_layer == 1 && action_grad)) return d_action;
  // h1 = relu(linear1(x1)); x2 is h1, or cat(h1, action)
  const auto& d1 = relu_grad(action_layer == 1 ? dx2 : dx2.narrow(1, 0, a.h1.size(1)), a.h1, a.d1);
  if (weight_grads) linear_weight_grads(linear1, a.x1, d1);
  if (action_layer == 1 && action_grad) d_action = action_part(input_grad(linear1, d1, a.dx1));
  return d_action;
}

void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau) {
  torch::NoGradGuard no_grad;
  auto t = target.parameters();
  const auto s = source.parameters();
  TORCH_CHECK(t.size() == s.size(), "soft_update: networks differ in shape");
  // Two multi-tensor ops instead of two per tensor; the same arithmetic per element.
  at::_foreach_mul_(t, 1.0 - tau);
  at::_foreach_add_(t, s, tau);
}

void soft_update(torch::Tensor& target, const torch::Tensor& source, double tau) {
  torch::NoGradGuard no_grad;
  if (fast(target) && fast(source)) {
    cpu::soft_update(ptr(target), ptr(source), target.numel(), tau);
    target.unsafeGetTensorImpl()->bump_version();  // written behind ATen's back
    return;
  }
  target.mul_(1.0 - tau);
  target.add_(source, tau);
}

void flatten_parameters(torch::nn::Module& net, torch::Tensor& values, torch::Tensor* grads) {
  torch::NoGradGuard no_grad;
  auto params = net.parameters();
  TORCH_CHECK(!params.empty(), "flatten_parameters: the network has no parameters");
  std::int64_t n = 0;
  for (const auto& p : params) n += p.numel();
  const auto options = params.front().options();
  if (!values.defined() || values.numel() != n) values = torch::empty({n}, options);
  if (grads && (!grads->defined() || grads->numel() != n)) *grads = torch::zeros({n}, options);
  std::int64_t offset = 0;
  for (auto& p : params) {
    auto slice = values.narrow(0, offset, p.numel());
    slice.copy_(p.reshape({-1}));
    p.set_data(slice.view(p.sizes()));
    if (grads) p.mutable_grad() = grads->narrow(0, offset, p.numel()).view(p.sizes());
    offset += p.numel();
  }
}

void hard_update(torch::nn::Module& target, const torch::nn::Module& source) {
  torch::NoGradGuard no_grad;
  auto t = target.parameters();
  const auto s = source.parameters();
  TORCH_CHECK(t.size() == s.size(), "hard_update: networks differ in shape");
  for (std::size_t i = 0; i < t.size(); ++i) t[i].copy_(s[i]);
}

}  // namespace ddpg
