#pragma once
// The DDPG agent (Lillicrap et al. 2015, "Continuous control with deep
// reinforcement learning", Algorithm 1): actor, critic, their target copies,
// Adam for each, and the update.
#include <cstdint>
#include <string>
#include <vector>

#include <torch/optim/adam.h>
#include <torch/serialize/archive.h>

#include "ddpg/config.h"
#include "ddpg/networks.h"
#include "ddpg/replay_buffer.h"

namespace ddpg {

// The critic's regression target: y = r + gamma * Q'(s', mu'(s')), times (1 - terminated) when masking true
// terminals. The report's code never masks (mask_terminals = false).
torch::Tensor td_target(const torch::Tensor& rewards, const torch::Tensor& terminals,
                            const torch::Tensor& next_q, double gamma, bool mask_terminals);

// Means over the updates since the last take_update_stats().
struct UpdateStats {
  std::int64_t updates = 0;
  double critic_loss = 0.0;  // MSE(Q(s,a), y)
  double actor_loss = 0.0;   // -mean Q(s, mu(s))
  double mean_q = 0.0;       // mean Q(s, a) of the sampled batches
};

class DDPG {
 public:
  DDPG(const Config& config, std::int64_t observation_size, std::int64_t action_size,
       torch::Device device);

  // mu(s) for one observation, noise-free, in the actor's output units.
  void act(const float* observation, float* action);

  // One update on a minibatch, in the reference's order: critic step, actor
  // step against the just-updated critic, soft update of both targets.
  void update(const Batch& batch);
  UpdateStats take_update_stats();
  // The running sums behind take_update_stats(), for checkpoints: float64 [critic, actor, q, count].
  torch::Tensor update_stats_state() const;
  void set_update_stats_state(const torch::Tensor& state);

  // All four networks in one file; load() restores them into this agent.
  void save(const std::string& path) const;
  void load(const std::string& path);
  // The same into / from an archive (checkpoints hold them beside other state).
  void save_networks(torch::serialize::OutputArchive& archive) const;
  void load_networks(torch::serialize::InputArchive& archive);

  const Config& config() const { return config_; }
  torch::Device device() const { return device_; }

  Actor actor{nullptr}, actor_target{nullptr};
  Critic critic{nullptr}, critic_target{nullptr};
  // Each over one flat tensor holding all of its network's parameters.
  std::unique_ptr<torch::optim::Adam> actor_optimizer, critic_optimizer;

 private:
  void flatten_networks();
  void act_with_kernels(const float* observation, float* action);
  // Steps of update() that have a CPU-kernel and an ATen form (the same bits).
  const torch::Tensor& critic_targets(const Batch& b, const torch::Tensor& next_q);
  // dL/dQ of the critic's MSE loss; adds L to the running sum.
  const torch::Tensor& critic_loss_grad(const torch::Tensor& q, const torch::Tensor& y);
  // -mean Q(s, mu(s)) and mean Q(s, a) into the running sums.
  void add_update_stats(const torch::Tensor& q, const torch::Tensor& q_of_actions);
  const torch::Tensor& one();
  const torch::Tensor& minus_mean_grad(std::int64_t n);

  // The update's activations, kept from each forward pass for its backward pass.
  struct {
    ActorActivations next_actor, actor, acting;
    CriticActivations next_critic, critic, actor_critic;
    torch::Tensor one, minus_mean, y, d_q;
  } tape_;

  // Every network's parameters live in one contiguous tensor (flatten_parameters);
  // the trained networks' gradients too.
  struct {
    torch::Tensor actor, actor_grad, critic, critic_grad, actor_target, critic_target;
  } flat_;
  Config config_;
  std::int64_t observation_size_, action_size_;
  torch::Device device_;
  // Running sums kept on the device: no host sync inside update().
  torch::Tensor critic_loss_sum_, actor_loss_sum_, q_sum_;
  std::int64_t updates_since_stats_ = 0;
  torch::Tensor act_input_;
  // Acting through cpu::linear_one: the actor's weights transposed, and
  // which parameter versions they were transposed from.
  struct {
    std::vector<float> wt[3], h1, h2;
    std::vector<std::int64_t> key, key_now;
    std::vector<bool> exact;  // per layer: cpu::linear_one_exact
  } acting_;
};

}  // namespace ddpg
