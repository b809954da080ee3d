#include "ddpg/agent/batched_ddpg.h"

#include <cmath>
#include <numeric>
#include <iostream>

#include <torch/torch.h>

#include "ddpg/agent/cuda_graph.h"
#include "ddpg/agent/update_math.h"
#include "ddpg/base/errors.h"

namespace ddpg {

void masked_adam(torch::Tensor& p, const torch::Tensor& grad, torch::Tensor& exp_avg, torch::Tensor& exp_avg_sq,
                 torch::Tensor& step, const torch::Tensor& update, const torch::Tensor& agent_of,
                 const torch::Tensor& lr, const torch::optim::AdamOptions& o) {
  torch::NoGradGuard no_grad;
  const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
  step.add_(update.to(step.scalar_type()));
  // Each agent's step size and 1 / sqrt(1 - beta2^t), in double as torch::optim::Adam has them
  // (1 - 0.999^t in float32 loses a third of its digits early on), then per element.
  const auto step_size = (lr / (1 - torch::pow(beta1, step))).to(p.scalar_type()).index_select(0, agent_of);
  const auto correction2 = (1 / (1 - torch::pow(beta2, step)).sqrt()).to(p.scalar_type()).index_select(0, agent_of);
  const auto on = update.index_select(0, agent_of);
  const auto g = o.weight_decay() != 0 ? grad + o.weight_decay() * p : grad;
  const auto m = exp_avg * beta1 + g * (1 - beta1);
  const auto v = exp_avg_sq * beta2 + g * g * (1 - beta2);
  const auto stepped = p - step_size * m / (v.sqrt() * correction2 + o.eps());
  // where(), not a product with the flag: an agent with no steps yet divides by a zero bias correction.
  p.copy_(torch::where(on, stepped, p));
  exp_avg.copy_(torch::where(on, m, exp_avg));
  exp_avg_sq.copy_(torch::where(on, v, exp_avg_sq));
}

namespace {

// Each layer's weight, then its bias: a network's parameters in the order make_net() lays them out.
std::vector<torch::Tensor> layer_parameters(const NetworkImpl& net) {
  std::vector<torch::Tensor> out;
  for (const auto& l : net.linear) {
    out.push_back(l->weight);
    out.push_back(l->bias);
  }
  return out;
}

}  // namespace

BatchedDDPG::BatchedDDPG(const std::vector<const AgentState*>& starts, torch::Device device, GraphOptions graphs)
    : k_(static_cast<std::int64_t>(starts.size())), device_(device) {
  if (starts.empty()) throw std::invalid_argument("a batch of agents needs at least one");
  const AgentState& first = *starts.front();
  const Config& c = first.config();
  if (const std::string why = declines(first.actor()->spec, first.critic()->spec); !why.empty())
    throw std::invalid_argument("BatchedDDPG: " + why);
  obs_ = first.observation_size();
  act_ = first.action_size();
  batch_size_ = c.batch_size;
  gamma_ = c.gamma;
  mask_terminals_ = c.mask_terminals;

  actor_ = make_net(first.actor()->spec, true);
  critic_ = make_net(first.critic()->spec, true);
  actor_target_ = make_net(first.actor_target()->spec, false);
  critic_target_ = make_net(first.critic_target()->spec, false);
  critic_.options = torch::optim::AdamOptions().weight_decay(c.critic_weight_decay);
  // What may differ per agent: the learning rates and tau, one value per agent as [K] tensors.
  std::vector<double> tau;
  for (const AgentState* s : starts) {
    actor_lr_.push_back(s->config().actor_lr);
    critic_lr_.push_back(s->config().critic_lr);
    tau.push_back(s->config().tau);
  }
  const auto per_agent = [&](const std::vector<double>& v, torch::Dtype dtype) {
    return torch::tensor(v, torch::kFloat64).to(torch::TensorOptions().dtype(dtype).device(device_));
  };
  actor_.lr = per_agent(actor_lr_, torch::kFloat64);
  critic_.lr = per_agent(critic_lr_, torch::kFloat64);
  tau_ = per_agent(tau, torch::kFloat32);

  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  const auto host = torch::TensorOptions().dtype(torch::kFloat32).pinned_memory(device.is_cuda());
  batch_ = torch::zeros({k_, batch_size_, batch_row_size()}, f);
  batch_host_ = torch::zeros({k_, batch_size_, batch_row_size()}, host);
  updating_ = torch::zeros({k_}, f.dtype(torch::kBool));
  updating_host_ = torch::zeros({k_}, host.dtype(torch::kBool));
  actor_updating_ = torch::zeros({k_}, f.dtype(torch::kBool));
  actor_updating_host_ = torch::zeros({k_}, host.dtype(torch::kBool));
  obs_in_ = torch::zeros({k_, 1, obs_}, f);
  obs_host_ = torch::zeros({k_, 1, obs_}, host);
  actions_out_ = torch::zeros({k_, 1, act_}, f);
  actions_host_ = torch::zeros({k_, 1, act_}, host);
  sum_critic_loss_ = torch::zeros({k_}, f);
  sum_actor_loss_ = torch::zeros({k_}, f);
  sum_q_ = torch::zeros({k_}, f);
  counts_.assign(static_cast<std::size_t>(k_), 0);
  actor_counts_.assign(static_cast<std::size_t>(k_), 0);
  for (std::int64_t k = 0; k < k_; ++k) load_agent(k, *starts[static_cast<std::size_t>(k)]);
  Config cpu = c;
  cpu.device = "cpu";
  scratch_ = blank_state(cpu, obs_, act_, torch::kCPU);
  inputs_copied_ = std::make_unique<CopyFence>(device_);
  observations_copied_ = std::make_unique<CopyFence>(device_);
  make_calls(std::move(graphs), c.cuda_graphs);
}

// The update (whole and critic-only) and acting as GraphedCalls: CUDA graphs where the device and the
// config allow, else the work as it is.
void BatchedDDPG::make_calls(GraphOptions graphs, bool cuda_graphs) {
  if (!graphs.api) {
    const bool on = cuda_graphs;
    const torch::Device d = device_;
    graphs.api = [on, d]() { return on ? cuda_graph_api(d) : nullptr; };
  }
  if (!graphs.warn) graphs.warn = [](const std::string& m) { std::cerr << "ddpg: warning: " << m << std::endl; };
  // What each call writes, for the check of its first replay.
  const auto update_state = [this] {
    return std::vector<torch::Tensor>{actor_.flat,        actor_.exp_avg,       actor_.exp_avg_sq,   actor_.step,
                                      critic_.flat,       critic_.exp_avg,      critic_.exp_avg_sq,  critic_.step,
                                      actor_target_.flat, critic_target_.flat,  sum_critic_loss_,    sum_actor_loss_,
                                      sum_q_};
  };
  const auto warn = graphs.warn;
  update_call_ = std::make_unique<GraphedCall>([this] { update_on_device(true); }, update_state, graphs.api(),
                                               [warn](const std::string& m) { warn("the update: " + m); });
  // policy_frequency > 1: on the steps where no agent's actor steps, the actor's half of the
  // update changes nothing (its Adam step is masked off, its tau is 0), so it is left out.
  critic_call_ = std::make_unique<GraphedCall>([this] { update_on_device(false); }, update_state, graphs.api(),
                                               [warn](const std::string& m) { warn("the critic's update: " + m); });
  act_call_ = std::make_unique<GraphedCall>([this] { act_on_device(); },
                                            [this] { return std::vector<torch::Tensor>{actions_out_}; }, graphs.api(),
                                            [warn](const std::string& m) { warn("acting: " + m); });
}

BatchedDDPG::~BatchedDDPG() = default;

const std::vector<std::string>& BatchedDDPG::shared_keys() {
  static const std::vector<std::string> keys = {
      "env",   "actor_hidden", "critic_hidden",       "critic_action_layer", "batch_norm",       "target_batch_norm",
      "gamma", "batch_size",   "critic_weight_decay", "mask_terminals",      "policy_frequency", "device",
      "engine", "cuda_graphs", "regroup_tail", "test_actor"};
  return keys;
}

std::string BatchedDDPG::declines(const NetworkSpec& actor, const NetworkSpec& critic) {
  return actor.batch_norm || critic.batch_norm ? "it does not compute batch normalization (batch_norm = true)" : "";
}

std::int64_t BatchedDDPG::device_bytes(const Config& c, std::int64_t obs, std::int64_t act, std::int64_t agents) {
  // Counted per agent from the shapes make_net() and update_on_device() use (4-byte floats,
  // 8-byte indices), then multiplied; BENCHMARKS.md compares it with what a GPU measured.
  const NetworkSpec actor = actor_spec(c, obs, act), critic = critic_spec(c, obs, act);
  const std::int64_t params = actor.parameter_count() + critic.parameter_count();
  // Trained networks: flat, grad, two moments (4 B each) and agent_of (8 B); targets: flat and agent_of.
  const std::int64_t state = params * (4 * 4 + 8) + params * (4 + 8);
  // Adam's and the soft update's elementwise temporaries: about 15 per parameter, 4 B each.
  const std::int64_t temporaries = params * 15 * 4;
  // The minibatch, and activations: each of the update's 5 forward passes keeps a layer's
  // pre-activation and output, and the two backward passes as much again.
  const std::int64_t n = c.batch_size;
  auto sum = [](const std::vector<std::int64_t>& v) { return std::accumulate(v.begin(), v.end(), std::int64_t{0}); };
  const std::int64_t widths = std::max(sum(actor.hidden), sum(critic.hidden)) + obs + act + 1;
  const std::int64_t activations = n * widths * 2 * 5 * 2 * 4;
  const std::int64_t minibatch = n * minibatch_row_size(obs, act) * 4;
  return agents * (state + temporaries + activations + minibatch);
}

bool BatchedDDPG::update_captured() const { return update_call_->captured(); }

std::string BatchedDDPG::graph_status() const {
  std::string s = "update " + update_call_->status();
  if (critic_calls_ > 0) s += "; critic-only update " + critic_call_->status();
  return s + "; acting " + act_call_->status();
}

BatchedDDPG::Net BatchedDDPG::make_net(const NetworkSpec& spec, bool trained) const {
  Net net;
  net.join = spec.second_input_layer;
  std::int64_t size = 0;
  for (std::size_t l = 0; l < spec.layer_count(); ++l) {
    const auto out = spec.layer_output(l), in = spec.layer_in(l);
    net.layers.push_back({in, out, spec.activation(l)});
    size += k_ * (out * in + out);
  }
  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device_);
  net.flat = torch::zeros({size}, f);
  if (trained) {
    net.grad = torch::zeros({size}, f);
    net.exp_avg = torch::zeros({size}, f);
    net.exp_avg_sq = torch::zeros({size}, f);
    net.step = torch::zeros({k_}, f.dtype(torch::kFloat64));
  }
  // Layer by layer, its weights [K, out, in] then its biases [K, out], each a contiguous
  // block of flat: leaves whose gradients are the same blocks of grad. Adam and the soft
  // update then see one tensor per network; agent_of says whose each element is.
  std::vector<torch::Tensor> owners;
  std::int64_t offset = 0;
  for (const auto& l : net.layers) {
    for (bool weight : {true, false}) {
      const std::vector<std::int64_t> shape =
          weight ? std::vector<std::int64_t>{k_, l.out, l.in} : std::vector<std::int64_t>{k_, l.out};
      const std::int64_t n = weight ? k_ * l.out * l.in : k_ * l.out;
      auto p = torch::empty({0}, f);
      p.set_data(net.flat.narrow(0, offset, n).view(shape));
      if (trained) {
        p.set_requires_grad(true);
        p.mutable_grad() = net.grad.narrow(0, offset, n).view(shape);
      }
      (weight ? net.W : net.b).push_back(p);
      owners.push_back(torch::arange(k_, torch::TensorOptions().dtype(torch::kInt64).device(device_))
                           .repeat_interleave(n / k_));
      offset += n;
    }
  }
  net.agent_of = torch::cat(owners);
  return net;
}

// The network on x [K, N, in] (and the second input [K, N, size] where it joins), every agent its own.
torch::Tensor BatchedDDPG::forward(const Net& net, const torch::Tensor& x, const torch::Tensor& second) const {
  torch::Tensor y = x;
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    if (static_cast<int>(l) == net.join) y = torch::cat({y, second}, 2);
    y = activate(torch::baddbmm(net.b[l].unsqueeze(1), y, net.W[l].transpose(1, 2)), net.layers[l].activation);
  }
  return y;
}

void BatchedDDPG::act(const float* observations, float* actions) {
  observations_copied_->wait();
  std::copy_n(observations, k_ * obs_, obs_host_.data_ptr<float>());
  obs_in_.copy_(obs_host_, /*non_blocking=*/true);
  observations_copied_->record();
  (*act_call_)();
  actions_host_.copy_(actions_out_);  // waits for the device
  std::copy_n(actions_host_.data_ptr<float>(), k_ * act_, actions);
}

void BatchedDDPG::act_on_device() {
  torch::NoGradGuard no_grad;
  actions_out_.copy_(forward(actor_, obs_in_));
}

float* BatchedDDPG::minibatch(std::int64_t k) {
  inputs_copied_->wait();  // the last update's copy out of this memory has finished
  return batch_host_.data_ptr<float>() + k * batch_size_ * batch_row_size();
}

void BatchedDDPG::update(const std::vector<bool>& updating, const std::vector<bool>& actor_updating) {
  inputs_copied_->wait();
  auto* u = updating_host_.data_ptr<bool>();
  auto* ua = actor_updating_host_.data_ptr<bool>();
  bool any_actor = false;
  for (std::int64_t k = 0; k < k_; ++k) {
    const auto i = static_cast<std::size_t>(k);
    u[k] = updating[i];
    ua[k] = u[k] && (actor_updating.empty() || actor_updating[i]);
    counts_[i] += u[k];
    actor_counts_[i] += ua[k];
    any_actor = any_actor || ua[k];
  }
  batch_.copy_(batch_host_, /*non_blocking=*/true);
  updating_.copy_(updating_host_, /*non_blocking=*/true);
  actor_updating_.copy_(actor_updating_host_, /*non_blocking=*/true);
  inputs_copied_->record();
  if (any_actor) {
    (*update_call_)();
  } else {
    ++critic_calls_;
    (*critic_call_)();
  }
}

// DDPG::update's steps for every agent at once; agents whose updating_ is false keep their state.
// Without with_actor, the critic's step only: no agent's actor steps this time (policy_frequency).
void BatchedDDPG::update_on_device(bool with_actor) {
  const auto s = batch_.narrow(2, 0, obs_), a = batch_.narrow(2, obs_, act_), r = batch_.narrow(2, obs_ + act_, 1);
  const auto s2 = batch_.narrow(2, obs_ + act_ + 1, obs_), terminal = batch_.narrow(2, 2 * obs_ + act_ + 1, 1);
  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  torch::Tensor y;
  {
    torch::NoGradGuard no_grad;
    y = td_target(r, terminal, forward(critic_target_, s2, forward(actor_target_, s2)), gamma_, mask_terminals_);
  }

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2, each agent its own L
  const auto q = forward(critic_, s, a);
  const auto critic_loss = squared_error(q, y).mean({1, 2});
  critic_.grad.zero_();
  critic_loss.sum().backward();  // the sum's gradient for agent k is that of agent k's own loss
  masked_adam(critic_.flat, critic_.grad, critic_.exp_avg, critic_.exp_avg_sq, critic_.step, updating_,
              critic_.agent_of, critic_.lr, critic_.options);
  {
    torch::NoGradGuard no_grad;
    const auto zero = torch::zeros({}, critic_loss.options());
    sum_critic_loss_.add_(torch::where(updating_, critic_loss.detach(), zero));
    sum_q_.add_(torch::where(updating_, q.detach().mean({1, 2}), zero));
  }
  // Where no actor steps, its Adam step would be masked off and its tau would be 0: nothing would change.
  if (!with_actor) return;

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s)) against the
  // just-updated critic. The critic's weights need no gradient here (the reference's next zero_grad discards it).
  Net critic_now = critic_;
  for (auto* list : {&critic_now.W, &critic_now.b})
    for (auto& p : *list) p = p.detach();
  const auto q_pi = forward(critic_now, s, forward(actor_, s));
  const auto actor_loss = -q_pi.mean({1, 2});
  actor_.grad.zero_();
  actor_loss.sum().backward();
  masked_adam(actor_.flat, actor_.grad, actor_.exp_avg, actor_.exp_avg_sq, actor_.step, actor_updating_,
              actor_.agent_of, actor_.lr, actor_.options);

  torch::NoGradGuard no_grad;
  // Update the target networks: theta' <- tau theta + (1 - tau) theta', with the actor (policy_frequency),
  // each agent with its own tau
  const auto rate = actor_updating_.to(torch::kFloat32) * tau_;
  actor_target_.flat.lerp_(actor_.flat, rate.index_select(0, actor_.agent_of));
  critic_target_.flat.lerp_(critic_.flat, rate.index_select(0, critic_.agent_of));
  sum_actor_loss_.add_(torch::where(actor_updating_, actor_loss.detach(), torch::zeros({}, actor_loss.options())));
}

UpdateStats BatchedDDPG::take_update_stats(std::int64_t k) {
  UpdateStats s;
  auto& count = counts_[static_cast<std::size_t>(k)];
  auto& actor_count = actor_counts_[static_cast<std::size_t>(k)];
  s.updates = count;
  torch::NoGradGuard no_grad;
  if (count > 0) {
    const double n = static_cast<double>(count);
    s.critic_loss = sum_critic_loss_[k].item<double>() / n;
    s.mean_q = sum_q_[k].item<double>() / n;
  }
  if (actor_count > 0) s.actor_loss = sum_actor_loss_[k].item<double>() / static_cast<double>(actor_count);
  sum_critic_loss_[k].zero_();
  sum_actor_loss_[k].zero_();
  sum_q_[k].zero_();
  count = 0;
  actor_count = 0;
  return s;
}

void BatchedDDPG::copy_slice(const Net& net, std::int64_t k, const torch::nn::Module& to) {
  torch::NoGradGuard no_grad;
  const auto params = layer_parameters(dynamic_cast<const NetworkImpl&>(to));
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    params[2 * l].copy_(net.W[l][k]);
    params[2 * l + 1].copy_(net.b[l][k]);
  }
}

void BatchedDDPG::load_slice(Net& net, std::int64_t k, const torch::nn::Module& from) {
  torch::NoGradGuard no_grad;
  const auto params = layer_parameters(dynamic_cast<const NetworkImpl&>(from));
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    net.W[l][k].copy_(params[2 * l]);
    net.b[l][k].copy_(params[2 * l + 1]);
  }
}

// Agent k's part of a flat state tensor of `net` (Adam's moments), one block per module parameter.
torch::Tensor BatchedDDPG::agent_block(const Net& net, const torch::Tensor& flat, std::int64_t k, std::size_t param) const {
  std::int64_t offset = 0;
  for (std::size_t i = 0; i < 2 * net.layers.size(); ++i) {
    const auto& l = net.layers[i / 2];
    const bool weight = i % 2 == 0;
    const std::int64_t per_agent = weight ? l.out * l.in : l.out;
    if (i == param) {
      const auto block = flat.narrow(0, offset, k_ * per_agent).view({k_, per_agent});
      return weight ? block[k].view({l.out, l.in}) : block[k];
    }
    offset += k_ * per_agent;
  }
  throw std::out_of_range("no such parameter");
}

void BatchedDDPG::copy_agent(std::int64_t k, AgentState& to) const {
  torch::NoGradGuard no_grad;
  copy_slice(actor_, k, *to.actor_);
  copy_slice(critic_, k, *to.critic_);
  copy_slice(actor_target_, k, *to.actor_target_);
  copy_slice(critic_target_, k, *to.critic_target_);
  // Adam's moments and step count.
  const auto i = static_cast<std::size_t>(k);
  for (auto [net, adam, lr] : {std::tuple{&actor_, &to.actor_adam_, actor_lr_[i]},
                               std::tuple{&critic_, &to.critic_adam_, critic_lr_[i]}}) {
    adam->step = static_cast<std::int64_t>(std::llround(net->step[k].item<double>()));
    adam->lr = lr;
    for (std::size_t p = 0; p < adam->exp_avg.size(); ++p) {
      adam->exp_avg[p].copy_(agent_block(*net, net->exp_avg, k, p));
      adam->exp_avg_sq[p].copy_(agent_block(*net, net->exp_avg_sq, k, p));
    }
  }
  UpdateSums& sums = to.sums_;
  sums.critic_loss.fill_(sum_critic_loss_[k].item<float>());
  sums.actor_loss.fill_(sum_actor_loss_[k].item<float>());
  sums.q.fill_(sum_q_[k].item<float>());
  sums.count = counts_[i];
  sums.actor_count = actor_counts_[i];
  to.changed();
}

const AgentState& BatchedDDPG::agent(std::int64_t k) {
  copy_agent(k, *scratch_);
  return *scratch_;
}

void BatchedDDPG::load_agent(std::int64_t k, const AgentState& from) {
  torch::NoGradGuard no_grad;
  load_slice(actor_, k, *from.actor());
  load_slice(critic_, k, *from.critic());
  load_slice(actor_target_, k, *from.actor_target());
  load_slice(critic_target_, k, *from.critic_target());
  for (auto [net, adam] : {std::pair{&actor_, &from.actor_adam()}, std::pair{&critic_, &from.critic_adam()}}) {
    for (std::size_t p = 0; p < adam->exp_avg.size(); ++p) {
      agent_block(*net, net->exp_avg, k, p).copy_(adam->exp_avg[p]);
      agent_block(*net, net->exp_avg_sq, k, p).copy_(adam->exp_avg_sq[p]);
    }
    net->step[k].fill_(static_cast<double>(adam->step));
  }
  const UpdateSums& sums = from.sums();
  sum_critic_loss_[k].fill_(sums.critic_loss.item<float>());
  sum_actor_loss_[k].fill_(sums.actor_loss.item<float>());
  sum_q_[k].fill_(sums.q.item<float>());
  counts_[static_cast<std::size_t>(k)] = sums.count;
  actor_counts_[static_cast<std::size_t>(k)] = sums.actor_count;
}

}  // namespace ddpg
