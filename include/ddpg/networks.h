#pragma once
// The actor mu(s) and critic Q(s, a) of DDPG (Lillicrap et al. 2015, sec. 3),
// shaped like the report's Python classes: layers registered as linear1,
// linear2, linear3, so state_dict keys match model.py's Actor and Critic.
//
// This is the one home of the network math. forward() is the report's code;
// layers() describes the same network to the CPU engine (cpu_engine.h), which
// computes it without autograd. A change to a network changes both, here, side
// by side; tests/cpu_engine_test.cpp fails when they disagree.
#include <cstdint>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>

namespace ddpg {

// One dense layer as the engine sees it: y = act(x W^T + b).
enum class Activation { kNone, kRelu, kTanh };
struct DenseLayer {
  torch::nn::Linear linear;
  Activation activation;
};
// A feed-forward network: its dense layers in order. A second input (the
// critic's action) may join by concatenation after the input of layer
// `second_input_layer` (0 = the network's own input); -1: there is none.
struct LayerStack {
  std::vector<DenseLayer> layers;
  int second_input_layer = -1;
};

// Linear(obs, h1) - ReLU - Linear(h1, h2) - ReLU - Linear(h2, act) - tanh.
// Output in [-1, 1]; the trainer decides whether to scale it to the env bounds.
struct ActorImpl : torch::nn::Module {
  // final_layer_init > 0 draws linear3's weight and bias from U(+-value)
  // (the paper's 3e-3); 0 keeps PyTorch's default init (the report's).
  ActorImpl(std::int64_t observation_size, std::int64_t action_size,
            std::vector<std::int64_t> hidden = {256, 64}, double final_layer_init = 0.0);
  torch::Tensor forward(const torch::Tensor& state);
  LayerStack layers() const;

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
  LayerStack layers() const;

  torch::nn::Linear linear1{nullptr}, linear2{nullptr}, linear3{nullptr};
  int action_layer;
};
TORCH_MODULE(Critic);

// theta' <- tau * theta + (1 - tau) * theta', parameter by parameter.
void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau);
// theta' <- theta (targets start as copies).
void hard_update(torch::nn::Module& target, const torch::nn::Module& source);

}  // namespace ddpg
