#include "ddpg/agent/networks.h"

#include <torch/torch.h>

#include "ddpg/agent/update_math.h"
#include "ddpg/base/config.h"

namespace ddpg {

std::int64_t NetworkSpec::layer_input(std::size_t l) const {
  return l == 0 ? input_size : hidden.at(l - 1);
}

std::int64_t NetworkSpec::layer_in(std::size_t l) const {
  return layer_input(l) + (static_cast<int>(l) == second_input_layer ? second_input_size : 0);
}

std::int64_t NetworkSpec::layer_output(std::size_t l) const {
  return l + 1 == layer_count() ? output_size : hidden.at(l);
}

Activation NetworkSpec::activation(std::size_t l) const {
  return l + 1 == layer_count() ? output_activation : hidden_activation;
}

std::int64_t NetworkSpec::parameter_count() const {
  std::int64_t n = 0;
  for (std::size_t l = 0; l < layer_count(); ++l)
    n += layer_in(l) * layer_output(l) + layer_output(l) + (normalizes(l) ? 2 * layer_input(l) : 0);
  return n;
}

bool NetworkSpec::normalizes(std::size_t l) const {
  return batch_norm && (second_input_layer < 0 || static_cast<int>(l) <= second_input_layer);
}

NetworkSpec actor_spec(const Config& c, std::int64_t observation_size, std::int64_t action_size) {
  NetworkSpec s;
  s.input_size = observation_size;
  s.hidden = c.actor_hidden;
  s.output_size = action_size;
  s.output_activation = Activation::kTanh;
  s.batch_norm = c.batch_norm;
  s.final_layer_init = c.final_layer_init;
  return s;
}

NetworkSpec critic_spec(const Config& c, std::int64_t observation_size, std::int64_t action_size) {
  NetworkSpec s;
  s.input_size = observation_size;
  s.second_input_size = action_size;
  s.second_input_layer = c.critic_action_layer - 1;
  s.hidden = c.critic_hidden;
  s.output_size = 1;
  s.batch_norm = c.batch_norm;
  s.final_layer_init = c.final_layer_init;
  return s;
}

NetworkImpl::NetworkImpl(NetworkSpec spec_) : spec(std::move(spec_)) {
  const std::size_t L = spec.layer_count();
  for (std::size_t l = 0; l < L; ++l) {
    // In the report's order: each layer's Linear, then its norm, so that one seed builds the same weights.
    linear.push_back(register_module("linear" + std::to_string(l + 1),
                                     torch::nn::Linear(spec.layer_in(l), spec.layer_output(l))));
    norm.push_back(spec.normalizes(l) ? register_module("bn" + std::to_string(l + 1),
                                                        torch::nn::BatchNorm1d(spec.layer_input(l)))
                                      : torch::nn::BatchNorm1d(nullptr));
  }
  if (spec.final_layer_init > 0) {  // else PyTorch's default init, as the report
    torch::NoGradGuard no_grad;
    linear.back()->weight.uniform_(-spec.final_layer_init, spec.final_layer_init);
    linear.back()->bias.uniform_(-spec.final_layer_init, spec.final_layer_init);
  }
}

torch::Tensor NetworkImpl::forward(const torch::Tensor& x, const torch::Tensor& second) {
  torch::Tensor y = x;
  const std::size_t L = spec.layer_count();
  for (std::size_t l = 0; l < L; ++l) {
    if (norm[l]) y = norm[l]->forward(y);
    if (static_cast<int>(l) == spec.second_input_layer) y = torch::cat({y, second}, 1);
    y = activate(linear[l]->forward(y), spec.activation(l));
  }
  return y;
}

ActorImpl::ActorImpl(const NetworkSpec& spec) : NetworkImpl(spec) {}
CriticImpl::CriticImpl(const NetworkSpec& spec) : NetworkImpl(spec) {}

namespace {

// Parameters, then batch norm's running statistics: what the targets follow.
std::vector<torch::Tensor> followed(const torch::nn::Module& m) {
  std::vector<torch::Tensor> out = m.parameters();
  for (const auto& b : m.named_buffers())
    if (b.key().find("running_") != std::string::npos) out.push_back(b.value());
  return out;
}

}  // namespace

void soft_update(torch::nn::Module& target, const torch::nn::Module& source, double tau) {
  torch::NoGradGuard no_grad;
  auto t = followed(target);
  const auto s = followed(source);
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
  auto tb = target.buffers();
  const auto sb = source.buffers();
  TORCH_CHECK(tb.size() == sb.size(), "hard_update: networks differ in buffers");
  for (std::size_t i = 0; i < tb.size(); ++i) tb[i].copy_(sb[i]);
}

}  // namespace ddpg
