#include "ddpg/ddpg.h"

#include <torch/torch.h>

#include "ddpg/errors.h"

namespace ddpg {

torch::Tensor td_target(const torch::Tensor& rewards, const torch::Tensor& terminals,
                            const torch::Tensor& next_q, double gamma, bool mask_terminals) {
  if (mask_terminals) return rewards + gamma * (1.0 - terminals) * next_q;
  return rewards + gamma * next_q;
}

DDPG::DDPG(const Config& config, std::int64_t observation_size, std::int64_t action_size, torch::Device device)
    : config_(config), observation_size_(observation_size), action_size_(action_size), device_(device) {
  // Algorithm 1: random mu and Q, then the targets as copies. Built on the CPU
  // so the same seed gives the same initial weights on every device.
  actor = Actor(observation_size, action_size, config.actor_hidden, config.final_layer_init);
  actor_target = Actor(observation_size, action_size, config.actor_hidden, config.final_layer_init);
  critic = Critic(observation_size, action_size, config.critic_hidden, config.critic_action_layer,
                  config.final_layer_init);
  critic_target = Critic(observation_size, action_size, config.critic_hidden, config.critic_action_layer,
                         config.final_layer_init);
  hard_update(*actor_target, *actor);
  hard_update(*critic_target, *critic);
  for (torch::nn::Module* m : {static_cast<torch::nn::Module*>(actor.get()), static_cast<torch::nn::Module*>(actor_target.get()),
                               static_cast<torch::nn::Module*>(critic.get()), static_cast<torch::nn::Module*>(critic_target.get())})
    m->to(device);
  // Targets only ever enter under no_grad.
  for (auto& p : actor_target->parameters()) p.set_requires_grad(false);
  for (auto& p : critic_target->parameters()) p.set_requires_grad(false);
  flatten_networks();

  // Adam over each network's one flat tensor: the same per-element update as
  // over its six tensors, in 1/6 of the ops (BENCHMARKS.md, speed notes).
  actor_optimizer = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{flat_.actor},
                                                         torch::optim::AdamOptions(config.actor_lr));
  critic_optimizer = std::make_unique<torch::optim::Adam>(
      std::vector<torch::Tensor>{flat_.critic},
      torch::optim::AdamOptions(config.critic_lr).weight_decay(config.critic_weight_decay));

  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  critic_loss_sum_ = torch::zeros({}, f);
  actor_loss_sum_ = torch::zeros({}, f);
  q_sum_ = torch::zeros({}, f);
  act_input_ = torch::zeros({1, observation_size}, f);
}

const torch::Tensor& DDPG::one() {
  if (!tape_.one.defined()) tape_.one = torch::ones({}, flat_.actor.options());
  return tape_.one;
}

// d(-mean(q))/dq for n values, as autograd's MeanBackward computes it: (-1) / n.
const torch::Tensor& DDPG::minus_mean_grad(std::int64_t n) {
  if (!tape_.minus_mean.defined() || tape_.minus_mean.size(0) != n)
    tape_.minus_mean = (-one()).expand({n, 1}) / n;
  return tape_.minus_mean;
}

void DDPG::flatten_networks() {
  flatten_parameters(*actor, flat_.actor, &flat_.actor_grad);
  flatten_parameters(*critic, flat_.critic, &flat_.critic_grad);
  flatten_parameters(*actor_target, flat_.actor_target);
  flatten_parameters(*critic_target, flat_.critic_target);
  // Adam reads each flat tensor's .grad: the buffer the layers' .grad views share.
  flat_.actor.mutable_grad() = flat_.actor_grad;
  flat_.critic.mutable_grad() = flat_.critic_grad;
}

void DDPG::act(const float* observation, float* action) {
  // The training forward pass into reused buffers: no allocation per step.
  torch::NoGradGuard no_grad;
  const auto obs = torch::from_blob(const_cast<float*>(observation), {1, observation_size_}, torch::kFloat32);
  if (device_.is_cpu()) {
    actor->forward(obs, tape_.acting);
    std::copy_n(tape_.acting.action.data_ptr<float>(), action_size_, action);
    return;
  }
  act_input_.copy_(obs);
  actor->forward(act_input_, tape_.acting);
  const auto mu = tape_.acting.action.to(torch::kCPU);
  std::copy_n(mu.data_ptr<float>(), action_size_, action);
}

void DDPG::update(const Batch& b) {
  // No autograd graph: each network's backward pass is written out in
  // networks.cpp with the kernels autograd would call, so the gradients are
  // the same bits, in under half the ATen calls (BENCHMARKS.md, speed notes).
  torch::NoGradGuard no_grad;

  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  actor_target->forward(b.next_states, tape_.next_actor);
  critic_target->forward(b.next_states, tape_.next_actor.action, tape_.next_critic);
  const auto y = td_target(b.rewards, b.terminals, tape_.next_critic.q, config_.gamma, config_.mask_terminals);

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2
  critic->forward(b.states, b.actions, tape_.critic);
  const auto& q = tape_.critic.q;
  const auto critic_loss = torch::mse_loss(q, y);
  critic->backward(tape_.critic, at::mse_loss_backward(one(), q, y, at::Reduction::Mean), /*weight_grads=*/true,
                   /*action_grad=*/false);
  critic_optimizer->step();

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s))
  // against the just-updated critic, chaining dQ/da into the actor. The
  // critic's weights get no gradient here: the reference computes them, but
  // its next zero_grad discards them.
  actor->forward(b.states, tape_.actor);
  critic->forward(b.states, tape_.actor.action, tape_.actor_critic);
  const auto actor_loss = -tape_.actor_critic.q.mean();
  const auto d_action = critic->backward(tape_.actor_critic, minus_mean_grad(q.size(0)), /*weight_grads=*/false,
                                         /*action_grad=*/true);
  actor->backward(b.states, tape_.actor, d_action);
  actor_optimizer->step();

  // Update the target networks
  soft_update(flat_.actor_target, flat_.actor, config_.tau);
  soft_update(flat_.critic_target, flat_.critic, config_.tau);

  critic_loss_sum_.add_(critic_loss);
  actor_loss_sum_.add_(actor_loss);
  q_sum_.add_(q.mean());
  ++updates_since_stats_;
}

UpdateStats DDPG::take_update_stats() {
  UpdateStats s;
  s.updates = updates_since_stats_;
  if (s.updates > 0) {
    const double n = static_cast<double>(s.updates);
    s.critic_loss = critic_loss_sum_.item<double>() / n;
    s.actor_loss = actor_loss_sum_.item<double>() / n;
    s.mean_q = q_sum_.item<double>() / n;
  }
  critic_loss_sum_.zero_();
  actor_loss_sum_.zero_();
  q_sum_.zero_();
  updates_since_stats_ = 0;
  return s;
}

torch::Tensor DDPG::update_stats_state() const {
  return torch::stack({critic_loss_sum_.to(torch::kCPU, torch::kFloat64), actor_loss_sum_.to(torch::kCPU, torch::kFloat64),
                       q_sum_.to(torch::kCPU, torch::kFloat64),
                       torch::tensor(static_cast<double>(updates_since_stats_), torch::kFloat64)});
}

void DDPG::set_update_stats_state(const torch::Tensor& state) {
  TORCH_CHECK(state.numel() == 4, "update stats state must have 4 values");
  const auto s = state.to(torch::kCPU, torch::kFloat64);
  torch::NoGradGuard no_grad;
  critic_loss_sum_.fill_(s[0].item<double>());  // exact: the sums are float32 values
  actor_loss_sum_.fill_(s[1].item<double>());
  q_sum_.fill_(s[2].item<double>());
  updates_since_stats_ = static_cast<std::int64_t>(s[3].item<double>());
}

void DDPG::save_networks(torch::serialize::OutputArchive& archive) const {
  const std::pair<const char*, const torch::nn::Module*> nets[] = {
      {"actor", actor.get()}, {"actor_target", actor_target.get()},
      {"critic", critic.get()}, {"critic_target", critic_target.get()}};
  for (const auto& [name, net] : nets) {
    torch::serialize::OutputArchive sub;
    net->save(sub);
    archive.write(name, sub);
  }
}

void DDPG::load_networks(torch::serialize::InputArchive& archive) {
  const std::pair<const char*, torch::nn::Module*> nets[] = {
      {"actor", actor.get()}, {"actor_target", actor_target.get()},
      {"critic", critic.get()}, {"critic_target", critic_target.get()}};
  for (const auto& [name, net] : nets) {
    torch::serialize::InputArchive sub;
    archive.read(name, sub);
    net->load(sub);
  }
  flatten_networks();  // Module::load gave the parameters new storage
}

void DDPG::save(const std::string& path) const {
  torch::serialize::OutputArchive archive;
  save_networks(archive);
  archive.save_to(path);
}

void DDPG::load(const std::string& path) {
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path, device_);
    load_networks(archive);
  } catch (const c10::Error& e) {
    throw Error("cannot load networks from '" + path + "': " + e.what_without_backtrace());
  }
}

}  // namespace ddpg
