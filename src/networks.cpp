#include "ddpg/networks.h"

#include <torch/torch.h>

namespace ddpg {
namespace {

void init_final_layer(torch::nn::Linear& layer, double bound) {
  if (bound <= 0) return;  // keep PyTorch's default, as the report does
  torch::NoGradGuard no_grad;
  layer->weight.uniform_(-bound, bound);
  layer->bias.uniform_(-bound, bound);
}

}  // namespace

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

LayerStack ActorImpl::layers() const {
  return {{{linear1, Activation::kRelu}, {linear2, Activation::kRelu}, {linear3, Activation::kTanh}}};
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

LayerStack CriticImpl::layers() const {
  return {{{linear1, Activation::kRelu}, {linear2, Activation::kRelu}, {linear3, Activation::kNone}},
          /*second_input_layer=*/action_layer - 1};
}

void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau) {
  torch::NoGradGuard no_grad;
  auto t = target.parameters();
  const auto s = source.parameters();
  TORCH_CHECK(t.size() == s.size(), "soft_update: networks differ in shape");
  for (std::size_t i = 0; i < t.size(); ++i) {
    t[i].mul_(1.0 - tau);
    t[i].add_(s[i], tau);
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
