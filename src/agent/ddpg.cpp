#include "ddpg/agent/ddpg.h"

#include <sstream>
#include <type_traits>

#include <torch/torch.h>

#include "ddpg/agent/cpu_engine.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {
namespace {

// How torch::optim keys its per-parameter state: by the parameter's
// TensorImpl, as a pointer (LibTorch 2.x) or as that pointer printed to a
// string (LibTorch 1.x, c10::guts::to_string).
template <typename State>
typename State::key_type state_key(const State&, const torch::Tensor& p) {
  using Key = typename State::key_type;
  if constexpr (std::is_same_v<Key, std::string>) {
    std::ostringstream os;
    os << p.unsafeGetTensorImpl();
    return os.str();
  } else {
    return static_cast<Key>(p.unsafeGetTensorImpl());
  }
}

}  // namespace

torch::optim::AdamParamState& adam_state(torch::optim::Adam& optimizer, const torch::Tensor& p) {
  auto& states = optimizer.state();
  auto& slot = states[state_key(states, p)];
  if (!slot) {
    auto s = std::make_unique<torch::optim::AdamParamState>();
    s->step(0);
    s->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    s->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    slot = std::move(s);
  }
  return static_cast<torch::optim::AdamParamState&>(*slot);
}

torch::Tensor td_target(const torch::Tensor& rewards, const torch::Tensor& terminals,
                        const torch::Tensor& next_q, double gamma, bool mask_terminals) {
  if (mask_terminals) return rewards + gamma * (1.0 - terminals) * next_q;
  return rewards + gamma * next_q;
}

DDPG::DDPG(const Config& config, std::int64_t observation_size, std::int64_t action_size, torch::Device device)
    : config_(config), observation_size_(observation_size), action_size_(action_size), device_(device) {
  // Algorithm 1: random mu and Q, then the targets as copies. Built on the CPU
  // so the same seed gives the same initial weights on every device.
  const NetworkSpec a = actor_spec(config, observation_size, action_size);
  const NetworkSpec q = critic_spec(config, observation_size, action_size);
  actor = Actor(a);
  actor_target = Actor(a);
  critic = Critic(q);
  critic_target = Critic(q);
  hard_update(*actor_target, *actor);
  hard_update(*critic_target, *critic);
  actor->to(device);
  actor_target->to(device);
  critic->to(device);
  critic_target->to(device);
  // Targets only ever enter under no_grad. With batch norm they normalize with their running
  // statistics (eval mode), or, with target_batch_norm = "batch", with each minibatch's.
  for (auto& p : actor_target->parameters()) p.set_requires_grad(false);
  for (auto& p : critic_target->parameters()) p.set_requires_grad(false);
  actor_target->train(config.target_batch_norm == "batch");
  critic_target->train(config.target_batch_norm == "batch");

  actor_optimizer = std::make_unique<torch::optim::Adam>(actor->parameters(), torch::optim::AdamOptions(config.actor_lr));
  critic_optimizer = std::make_unique<torch::optim::Adam>(
      critic->parameters(), torch::optim::AdamOptions(config.critic_lr).weight_decay(config.critic_weight_decay));
  for (auto [optimizer, net] : {std::pair{actor_optimizer.get(), static_cast<torch::nn::Module*>(actor.get())},
                                std::pair{critic_optimizer.get(), static_cast<torch::nn::Module*>(critic.get())}})
    for (const auto& p : net->parameters()) adam_state(*optimizer, p);

  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  sums_ = {torch::zeros({}, f), torch::zeros({}, f), torch::zeros({}, f), 0};
  act_input_ = torch::zeros({1, observation_size}, f);

  // The fast path where it applies, the reference elsewhere.
  engine_reason_ = config.engine == "reference" ? "the config asks for the reference (engine = \"reference\")"
                                                : cpu_engine_unsupported(*this);
  if (engine_reason_.empty()) engine_ = std::make_unique<CpuEngine>(*this, sums_);
}

DDPG::~DDPG() = default;

void DDPG::act(const float* observation, float* action) {
  if (engine_) {
    engine_->act(observation, action);
    return;
  }
  torch::NoGradGuard no_grad;
  act_input_.copy_(torch::from_blob(const_cast<float*>(observation), {1, observation_size_}, torch::kFloat32));
  const bool bn = actor->spec.batch_norm;
  if (bn) actor->eval();  // acting normalizes with the running statistics
  const auto mu = actor->forward(act_input_).to(torch::kCPU);
  if (bn) actor->train();
  std::copy_n(mu.data_ptr<float>(), action_size_, action);
}

// The report's update() (DDPG-RL-final model.py), in its order.
void DDPG::update(const Batch& b, bool update_actor) {
  if (engine_) {  // the same update as below, as plain loops on the CPU (cpu_engine.h)
    engine_->update(b, update_actor);
    return;
  }
  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  torch::Tensor y;
  {
    torch::NoGradGuard no_grad;
    const auto next_q = critic_target->forward(b.next_states, actor_target->forward(b.next_states));
    y = td_target(b.rewards, b.terminals, next_q, config_.gamma, config_.mask_terminals);
  }

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2
  const auto q = critic->forward(b.states, b.actions);
  const auto critic_loss = torch::mse_loss(q, y);
  critic_optimizer->zero_grad();
  critic_loss.backward();
  critic_optimizer->step();
  if (!update_actor) {  // policy_frequency: the actor and the targets wait for their step
    record(critic_loss, nullptr, q);
    return;
  }

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s))
  // against the just-updated critic
  const auto actor_loss = -critic->forward(b.states, actor->forward(b.states)).mean();
  actor_optimizer->zero_grad();
  actor_loss.backward();
  actor_optimizer->step();

  // Update the target networks
  soft_update(*actor_target, *actor, config_.tau);
  soft_update(*critic_target, *critic, config_.tau);

  record(critic_loss, &actor_loss, q);
}

void DDPG::record(const torch::Tensor& critic_loss, const torch::Tensor* actor_loss, const torch::Tensor& q) {
  torch::NoGradGuard no_grad;
  sums_.critic_loss.add_(critic_loss);
  sums_.q.add_(q.mean());
  ++sums_.count;
  if (!actor_loss) return;
  sums_.actor_loss.add_(*actor_loss);
  ++sums_.actor_count;
}

UpdateStats DDPG::take_update_stats() {
  UpdateStats s;
  s.updates = sums_.count;
  if (s.updates > 0) {
    const double n = static_cast<double>(s.updates);
    s.critic_loss = sums_.critic_loss.item<double>() / n;
    s.mean_q = sums_.q.item<double>() / n;
  }
  if (sums_.actor_count > 0) s.actor_loss = sums_.actor_loss.item<double>() / static_cast<double>(sums_.actor_count);
  sums_.critic_loss.zero_();
  sums_.actor_loss.zero_();
  sums_.q.zero_();
  sums_.count = 0;
  sums_.actor_count = 0;
  return s;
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
    net->to(device_);  // an archive read to another device hands its tensors over as they are
  }
  if (engine_) engine_->rebind();  // Module::load gave the parameters new memory
}

void DDPG::save_state(torch::serialize::OutputArchive& archive) const {
  save_networks(archive);
  for (auto [name, optimizer] : {std::pair{"actor_optimizer", actor_optimizer.get()},
                                 std::pair{"critic_optimizer", critic_optimizer.get()}}) {
    torch::serialize::OutputArchive sub;
    optimizer->save(sub);
    archive.write(name, sub);
  }
  // float64 holds the float32 sums exactly.
  const auto sums = torch::stack({sums_.critic_loss.to(torch::kCPU, torch::kFloat64),
                                  sums_.actor_loss.to(torch::kCPU, torch::kFloat64),
                                  sums_.q.to(torch::kCPU, torch::kFloat64)});
  archive.write("update_sums", sums, /*is_buffer=*/true);
  archive.write("update_count", c10::IValue(sums_.count));
  archive.write("actor_update_count", c10::IValue(sums_.actor_count));
}

void DDPG::load_state(torch::serialize::InputArchive& archive) {
  load_networks(archive);
  for (auto [name, optimizer] : {std::pair{"actor_optimizer", actor_optimizer.get()},
                                 std::pair{"critic_optimizer", critic_optimizer.get()}}) {
    torch::serialize::InputArchive sub;
    archive.read(name, sub);
    optimizer->load(sub);
    // Adam's moments, too, come back on the device the archive was read to (a CUDA group's
    // checkpoint is read to CUDA, and its runs' agents pass through a CPU agent).
    for (const auto& p : optimizer->param_groups().front().params()) {
      auto& state = adam_state(*optimizer, p);
      state.exp_avg(state.exp_avg().to(device_));  // to() returns the tensor itself where it already is
      state.exp_avg_sq(state.exp_avg_sq().to(device_));
      if (state.max_exp_avg_sq().defined()) state.max_exp_avg_sq(state.max_exp_avg_sq().to(device_));
    }
  }
  torch::Tensor sums;
  archive.read("update_sums", sums, /*is_buffer=*/true);
  TORCH_CHECK(sums.numel() == 3, "update sums must have 3 values");
  c10::IValue count;
  archive.read("update_count", count);
  torch::NoGradGuard no_grad;
  const auto s = sums.to(torch::kCPU, torch::kFloat64);
  sums_.critic_loss.fill_(s[0].item<double>());
  sums_.actor_loss.fill_(s[1].item<double>());
  sums_.q.fill_(s[2].item<double>());
  sums_.count = count.toInt();
  // Checkpoints written before policy_frequency existed stepped the actor on every update.
  c10::IValue actor_count;
  sums_.actor_count = archive.try_read("actor_update_count", actor_count) ? actor_count.toInt() : sums_.count;
  if (engine_) engine_->rebind();  // the optimizers' state is new memory too
}

void DDPG::save(const std::string& path) const {
  torch::serialize::OutputArchive archive;
  save_networks(archive);
  std::ostringstream bytes;
  archive.save_to(bytes);  // in memory first: the file is written whole or not at all
  write_file_atomically(path, bytes.str());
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
