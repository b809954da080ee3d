#include "ddpg/ddpg.h"

#include <torch/torch.h>

#include "ddpg/cpu_kernels.h"
#include "ddpg/errors.h"

namespace ddpg {
namespace {

bool fast(const torch::Tensor& t) { return use_cpu_kernels(t); }
float* ptr(const torch::Tensor& t) { return t.data_ptr<float>(); }

// optimizer.step() on the one flat tensor it holds, through cpu::adam where
// the kernels run. The first step is Adam's own: it creates the state.
void adam_step(torch::optim::Adam& optimizer, torch::Tensor& flat) {
  auto& state = optimizer.state();
  const auto& o = static_cast<const torch::optim::AdamOptions&>(optimizer.param_groups().front().options());
  if (!fast(flat) || state.size() != 1 || o.amsgrad()) {
    optimizer.step();
    return;
  }
  auto& s = static_cast<torch::optim::AdamParamState&>(*state.begin()->second);
  s.step(s.step() + 1);
  cpu::adam(ptr(flat), ptr(flat.grad()), ptr(s.exp_avg()), ptr(s.exp_avg_sq()), flat.numel(),
            {o.lr(), std::get<0>(o.betas()), std::get<1>(o.betas()), o.eps(), o.weight_decay(), s.step()});
  flat.unsafeGetTensorImpl()->bump_version();  // written behind ATen's back; acting keys on it
}

}  // namespace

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
    tape_.minus_mean = ((-one()).expand({n, 1}) / n).contiguous();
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
  torch::NoGradGuard no_grad;
  if (device_.is_cpu() && cpu::enabled()) {
    act_with_kernels(observation, action);
    return;
  }
  // The training forward pass into reused buffers: no allocation per step.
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

void DDPG::act_with_kernels(const float* observation, float* action) {
  // The weights transposed, so that one vector lane per output keeps
  // OpenBLAS's order; re-transposed only when the actor changed, which the
  // parameters' version counters (bumped by every in-place write) tell.
  const torch::nn::Linear* layers[] = {&actor->linear1, &actor->linear2, &actor->linear3};
  auto& a = acting_;
  std::vector<std::int64_t>& key = a.key_now;
  key.assign({static_cast<std::int64_t>(flat_.actor._version()),
              reinterpret_cast<std::intptr_t>(flat_.actor.data_ptr())});
  for (const auto* l : layers)
    for (const auto* p : {&(*l)->weight, &(*l)->bias})
      key.insert(key.end(), {static_cast<std::int64_t>(p->_version()), reinterpret_cast<std::intptr_t>(p->data_ptr())});
  if (key != a.key) {
    for (int i = 0; i < 3; ++i) {
      const auto& w = (*layers[i])->weight;
      a.wt[i].resize(static_cast<std::size_t>(w.numel()));
      cpu::transpose(w.data_ptr<float>(), a.wt[i].data(), w.size(0), w.size(1));
    }
    if (a.exact.empty())
      for (const auto* l : layers) a.exact.push_back(cpu::linear_one_exact((*l)->weight.size(1), (*l)->weight.size(0)));
    a.h1.resize(static_cast<std::size_t>(actor->linear1->weight.size(0)));
    a.h2.resize(static_cast<std::size_t>(actor->linear2->weight.size(0)));
    a.key = key;
  }
  // Each layer by linear_one, or by the BLAS where that would not give its bits.
  auto layer = [&](int i, const float* x, float* y, bool relu) {
    const auto& l = *layers[i];
    const auto in = l->weight.size(1), out = l->weight.size(0);
    if (a.exact[i]) {
      cpu::linear_one(x, a.wt[i].data(), l->bias.data_ptr<float>(), y, in, out, relu);
      return;
    }
    cpu::linear(x, l->weight.data_ptr<float>(), l->bias.data_ptr<float>(), y, 1, in, out);
    if (relu) cpu::relu(y, out);
  };
  layer(0, observation, a.h1.data(), /*relu=*/true);
  layer(1, a.h1.data(), a.h2.data(), /*relu=*/true);
  layer(2, a.h2.data(), action, /*relu=*/false);
  cpu::tanh(action, action_size_);
}

void DDPG::update(const Batch& b) {
  // No autograd graph: each network's backward pass is written out in
  // networks.cpp with the kernels autograd would call, so the gradients are
  // the same bits, in under half the ATen calls; on the CPU every step runs as
  // plain loops (cpu_kernels.h), the same bits again (BENCHMARKS.md, speed notes).
  torch::NoGradGuard no_grad;

  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  actor_target->forward(b.next_states, tape_.next_actor);
  critic_target->forward(b.next_states, tape_.next_actor.action, tape_.next_critic);
  const auto& y = critic_targets(b, tape_.next_critic.q);

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2
  critic->forward(b.states, b.actions, tape_.critic);
  const auto& d_q = critic_loss_grad(tape_.critic.q, y);
  critic->backward(tape_.critic, d_q, /*weight_grads=*/true, /*action_grad=*/false);
  adam_step(*critic_optimizer, flat_.critic);

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s))
  // against the just-updated critic, chaining dQ/da into the actor. The
  // critic's weights get no gradient here: the reference computes them, but
  // its next zero_grad discards them.
  actor->forward(b.states, tape_.actor);
  critic->forward(b.states, tape_.actor.action, tape_.actor_critic);
  const auto d_action = critic->backward(tape_.actor_critic, minus_mean_grad(b.states.size(0)),
                                         /*weight_grads=*/false, /*action_grad=*/true);
  actor->backward(b.states, tape_.actor, d_action);
  adam_step(*actor_optimizer, flat_.actor);

  // Update the target networks
  soft_update(flat_.actor_target, flat_.actor, config_.tau);
  soft_update(flat_.critic_target, flat_.critic, config_.tau);

  add_update_stats(tape_.critic.q, tape_.actor_critic.q);
}

const torch::Tensor& DDPG::critic_targets(const Batch& b, const torch::Tensor& next_q) {
  if (!fast(b.rewards) || !fast(b.terminals) || !fast(next_q)) {
    tape_.y = td_target(b.rewards, b.terminals, next_q, config_.gamma, config_.mask_terminals);
    return tape_.y;
  }
  const auto& y = sized_buffer(tape_.y, b.rewards.size(0), 1, b.rewards);
  cpu::td_target(ptr(b.rewards), ptr(b.terminals), ptr(next_q), ptr(y), y.size(0), config_.gamma,
                 config_.mask_terminals);
  return y;
}

const torch::Tensor& DDPG::critic_loss_grad(const torch::Tensor& q, const torch::Tensor& y) {
  if (!fast(q) || !fast(y)) {
    critic_loss_sum_.add_(torch::mse_loss(q, y));  // stays on the device: no sync per update
    tape_.d_q = at::mse_loss_backward(one(), q, y, at::Reduction::Mean);
    return tape_.d_q;
  }
  const auto& d_q = sized_buffer(tape_.d_q, q.size(0), 1, q);
  *ptr(critic_loss_sum_) += cpu::mse_loss_and_grad(ptr(q), ptr(y), ptr(d_q), q.size(0));
  return d_q;
}

void DDPG::add_update_stats(const torch::Tensor& q, const torch::Tensor& q_of_actions) {
  // float32 sums either way: the same bits.
  if (fast(q) && fast(q_of_actions)) {
    *ptr(actor_loss_sum_) += -cpu::mean(ptr(q_of_actions), q_of_actions.size(0));
    *ptr(q_sum_) += cpu::mean(ptr(q), q.size(0));
  } else {
    actor_loss_sum_.add_(-q_of_actions.mean());
    q_sum_.add_(q.mean());
  }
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
