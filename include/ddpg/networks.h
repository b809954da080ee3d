#pragma once
// The actor mu(s) and critic Q(s, a) of DDPG (Lillicrap et al. 2015, sec. 3),
// shaped like the report's Python classes: layers registered as linear1,
// linear2, linear3, so state_dict keys match model.py's Actor and Critic.
#include <cstdint>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>

namespace ddpg {

// What a training forward pass keeps for its backward pass, in buffers reused
// from update to update (reallocated only when the batch size changes).
struct ActorActivations {
  torch::Tensor h1, h2, action;  // relu(linear1), relu(linear2), tanh(linear3)
  torch::Tensor d3, dx3, d2, dx2, d1;  // the backward pass's dL/d(layer output), dL/d(layer input)
};
struct CriticActivations {
  torch::Tensor x1, h1, x2, h2, q;  // inputs of linear1 and linear2 (the cat, where the action joins), relu outputs, Q
  torch::Tensor dx3, d2, dx2, d1, dx1;  // as the actor's
  std::int64_t action_size = 0;
};

// Linear(obs, h1) - ReLU - Linear(h1, h2) - ReLU - Linear(h2, act) - tanh.
// Output in [-1, 1]; the trainer decides whether to scale it to the env bounds.
struct ActorImpl : torch::nn::Module {
  // final_layer_init > 0 draws linear3's weight and bias from U(+-value)
  // (the paper's 3e-3); 0 keeps PyTorch's default init (the report's).
  ActorImpl(std::int64_t observation_size, std::int64_t action_size,
            std::vector<std::int64_t> hidden = {256, 64}, double final_layer_init = 0.0);
  torch::Tensor forward(const torch::Tensor& state);

  // The update's own forward and backward pass (no autograd graph): the same
  // ATen kernels autograd would call, into preallocated buffers. backward()
  // overwrites every parameter's .grad with dL/dtheta for dL/d(action) = d_action.
  void forward(const torch::Tensor& state, ActorActivations& a);
  void backward(const torch::Tensor& state, ActorActivations& a, const torch::Tensor& d_action);

  torch::nn::Linear linear1{nullptr}, linear2{nullptr}, linear3{nullptr};
};
TORCH_MODULE(Actor);

// action_layer 1 (the report): Linear(obs + act, h1) on concat(state, action).
// action_layer 2 (the paper): the action joins at the second layer,
// Linear(h1 + act, h2) on concat(relu(linear1(state)), action).
struct CriticImpl : torch::nn::Module {
  CriticImpl(std::int64_t observation_size, std::int64_t action_size,
             std::vector<std::int64_t> hidden = {256, 64}, int action_layer = 1,
             double final_layer_init = 0.0);
  torch::Tensor forward(const torch::Tensor& state, const torch::Tensor& action);

  // As the actor's. backward() takes dL/dQ; with `weight_grads` it overwrites
  // every parameter's .grad, and it returns dL/d(action) (a view) when `action_grad`.
  void forward(const torch::Tensor& state, const torch::Tensor& action, CriticActivations& a);
  torch::Tensor backward(CriticActivations& a, const torch::Tensor& d_q, bool weight_grads, bool action_grad);

  torch::nn::Linear linear1{nullptr}, linear2{nullptr}, linear3{nullptr};
  int action_layer;
};
TORCH_MODULE(Critic);

// t as a [rows, cols] buffer like `like`, reallocated only when its shape or device changes.
torch::Tensor& sized_buffer(torch::Tensor& t, std::int64_t rows, std::int64_t cols, const torch::Tensor& like);

// Whether t goes to the CPU kernels (cpu_kernels.h) rather than to ATen ops:
// float32, contiguous, on the CPU, with the kernels on.
bool use_cpu_kernels(const torch::Tensor& t);

// theta' <- tau * theta + (1 - tau) * theta', parameter by parameter.
void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau);
// The same on flat parameter tensors (flatten_parameters): two ops in all.
void soft_update(torch::Tensor& target, const torch::Tensor& source, double tau);
// theta' <- theta (targets start as copies).
void hard_update(torch::nn::Module& target, const torch::nn::Module& source);

// Makes every parameter of `net` a view into one contiguous tensor `values`
// (and, given `grads`, every .grad a view into one contiguous `grads`), so
// that Adam and the soft update cost a handful of ops per network instead of a
// handful per tensor. The arithmetic per element is unchanged. Call it again
// after anything replaces the parameters' storage (Module::load does): it
// copies the current values back into `values`, which keeps its identity.
void flatten_parameters(torch::nn::Module& net, torch::Tensor& values, torch::Tensor* grads = nullptr);

}  // namespace ddpg
