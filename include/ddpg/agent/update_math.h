#pragma once
// The per-element formulas of the DDPG update, once, for every path: T is a
// float (the CPU engine's loops) or a torch::Tensor (the reference and the
// batched agent, whose autograd differentiates them). Where one text cannot
// serve both arithmetics (tanh: libm against ATen's vectorized kernel), the two
// forms stand side by side here. tests/update_math_test.cpp holds every path
// to these (the conformance table); cpu_engine_test.cpp and
// batched_ddpg_test.cpp hold whole agents to the reference.
#include <cmath>

#include <torch/types.h>


namespace ddpg {

// A layer's activation (networks.h): the hidden layers' ReLU, the actor's output tanh, the critic's none.
enum class Activation { kNone, kRelu, kTanh };

// The critic's regression target: y = r + gamma * Q'(s', mu'(s')), times (1 - terminated) when
// masking true terminals. The report's code never masks (mask_terminals = false).
template <typename T, typename Scalar>
T td_target(const T& reward, const T& terminal, const T& next_q, Scalar gamma, bool mask_terminals) {
  if (mask_terminals) return reward + gamma * (1.0 - terminal) * next_q;
  return reward + gamma * next_q;
}
inline float td_target(float reward, float terminal, float next_q, float gamma, bool mask_terminals) {
  if (mask_terminals) return reward + gamma * (1.0f - terminal) * next_q;
  return reward + gamma * next_q;
}

// The critic's loss is the mean over the minibatch of (Q(s, a) - y)^2 (MSE); its gradient
// with respect to Q(s_i, a_i) is 2 (Q - y) / N.
inline float squared_error(float q, float y) {
  const float e = q - y;
  return e * e;
}
inline torch::Tensor squared_error(const torch::Tensor& q, const torch::Tensor& y) { return (q - y).pow(2); }
inline float squared_error_grad(float q, float y, float inv_n) { return 2.0f * (q - y) * inv_n; }

// A hidden or output layer's activation, and its derivative from the activation's output h
// (relu: 1 where h > 0; tanh: 1 - h^2), as the engine's backward pass uses it.
inline torch::Tensor activate(const torch::Tensor& z, Activation a) {
  if (a == Activation::kRelu) return torch::relu(z);
  if (a == Activation::kTanh) return torch::tanh(z);
  return z;
}
inline float relu(float z) { return z > 0.0f ? z : 0.0f; }
inline float relu_grad(float d, float h) { return h > 0.0f ? d : 0.0f; }
inline float tanh_grad(float d, float h) { return d * (1.0f - h * h); }

// The soft update of one target value: theta' <- tau theta + (1 - tau) theta', written as the
// engine computes it (`keep` = 1 - tau). networks.h's soft_update() is the same for modules, and the
// batched agent's lerp the same per agent.
inline float soft_update(float target, float source, float keep, float tau) { return keep * target + tau * source; }

}  // namespace ddpg
