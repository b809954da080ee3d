#pragma once
// The actor mu(s) and critic Q(s, a) of DDPG (Lillicrap et al. 2015, sec. 3),
// shaped like the report's Python classes: layers registered as linear1,
// linear2, linear3, so state_dict keys match model.py's Actor and Critic.
#include <cstdint>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>

namespace ddpg {

// Linear(obs, h1) - ReLU - Linear(h1, h2) - ReLU - Linear(h2, act) - tanh.
// Output in [-1, 1]; the trainer decides whether to scale it to the env bounds.
struct ActorImpl : torch::nn::Module {
  // final_layer_init > 0 draws linear3's weight and bias from U(+-value)
  // (the paper's 3e-3); 0 keeps PyTorch's default init (the report's).
  ActorImpl(std::int64_t observation_size, std::int64_t action_size,
            std::vector<std::int64_t> hidden = {256, 64}, double final_layer_init = 0.0);
  torch::Tensor forward(const torch::Tensor& state);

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

  torch::nn::Linear linear1{nullptr}, linear2{nullptr}, linear3{nullptr};
  int action_layer;
};
TORCH_MODULE(Critic);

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
