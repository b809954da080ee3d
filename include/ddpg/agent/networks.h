#pragma once
// The actor mu(s) and critic Q(s, a) of DDPG (Lillicrap et al. 2015, sec. 3),
// shaped like the report's Python classes: layers registered as linear1,
// linear2, linear3, so state_dict keys match model.py's Actor and Critic.
//
// A NetworkSpec says what a network is: its layer sizes (any number of hidden
// layers), where the critic's action joins, the activations, the output
// bound, batch normalization. It is the one source of the networks' shapes:
// the torch::nn modules compute it (forward(), the reference), the CPU engine
// (cpu_engine.h) and the batched agent (batched_ddpg.h) read it beside the
// modules' parameters and decline what they do not compute, the TorchScript
// export (policy.h) writes it out, and BatchedDDPG::device_bytes counts it.
// The per-element formulas are update_math.h's.
#include <cstdint>
#include <string>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/linear.h>

#include "ddpg/agent/update_math.h"

namespace ddpg {

struct Config;

// A feed-forward network of dense layers: layer l computes act(W_l x_l + b_l).
struct NetworkSpec {
  std::int64_t input_size = 0;         // the state
  std::int64_t second_input_size = 0;  // the critic's action
  // The layer whose input is concat(its own input, the second input) (0: the first); -1: none.
  int second_input_layer = -1;
  std::vector<std::int64_t> hidden;  // hidden layer sizes
  std::int64_t output_size = 0;
  Activation hidden_activation = Activation::kRelu;
  Activation output_activation = Activation::kNone;  // tanh: the actor's output in [-1, 1]
  // The paper's batch normalization (sec. 3, 7): layer l normalizes its state-path input x_l (for
  // l = 0 the state itself) with a BatchNorm1d, for every layer of the actor and for the critic's
  // layers up to the one the action joins (its own part of that layer's input, before the action
  // is concatenated).
  bool batch_norm = false;
  double final_layer_init = 0.0;  // > 0: the last layer's weight and bias from U(+-x) (the paper's 3e-3)

  std::size_t layer_count() const { return hidden.size() + 1; }
  std::int64_t layer_input(std::size_t l) const;  // the state-path input size of layer l
  std::int64_t layer_in(std::size_t l) const;     // its Linear's input: the state path, and the second input where it joins
  std::int64_t layer_output(std::size_t l) const;
  Activation activation(std::size_t l) const;     // the hidden activation, or the output's for the last layer
  bool normalizes(std::size_t l) const;  // whether layer l has a BatchNorm on its input
  std::int64_t parameter_count() const;  // weights, biases and batch norm's scale and shift
};

// The specs of a config's networks, for observation and action sizes.
NetworkSpec actor_spec(const Config& config, std::int64_t observation_size, std::int64_t action_size);
NetworkSpec critic_spec(const Config& config, std::int64_t observation_size, std::int64_t action_size);

// A network as its spec says: linear1..N and, with batch norm, bn1..N (bn_l normalizes linear_l's
// input). Train mode normalizes with each minibatch's statistics and updates the running ones;
// eval mode (acting, testing, the export) uses the running statistics.
struct NetworkImpl : torch::nn::Module {
  explicit NetworkImpl(NetworkSpec spec);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& second = {});

  NetworkSpec spec;
  std::vector<torch::nn::Linear> linear;      // linear1..N
  std::vector<torch::nn::BatchNorm1d> norm;   // bn1..N, empty ones where a layer has none
};

// The report's: Linear(obs, h1) - ReLU - Linear(h1, h2) - ReLU - Linear(h2, act) - tanh (model.py's
// Actor.linear1..3). Output in [-1, 1]; the trainer decides whether to scale it to the env bounds.
struct ActorImpl : NetworkImpl {
  explicit ActorImpl(const NetworkSpec& spec);
  torch::Tensor forward(const torch::Tensor& state) { return NetworkImpl::forward(state); }
};
TORCH_MODULE(Actor);

// critic_action_layer 1 (the report): Linear(obs + act, h1) on concat(state, action).
// critic_action_layer 2 (the paper): the action joins at the second layer,
// Linear(h1 + act, h2) on concat(relu(linear1(state)), action).
struct CriticImpl : NetworkImpl {
  explicit CriticImpl(const NetworkSpec& spec);
  torch::Tensor forward(const torch::Tensor& state, const torch::Tensor& action) {
    return NetworkImpl::forward(state, action);
  }
};
TORCH_MODULE(Critic);

// theta' <- tau * theta + (1 - tau) * theta', parameter by parameter, and the
// same for batch norm's running mean and variance.
void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau);
// theta' <- theta, buffers too (targets start as copies).
void hard_update(torch::nn::Module& target, const torch::nn::Module& source);

}  // namespace ddpg
