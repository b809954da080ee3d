#pragma once
// The DDPG agent (Lillicrap et al. 2015, "Continuous control with deep
// reinforcement learning", Algorithm 1): actor, critic, their target copies,
// Adam for each, and the update.
#include <cstdint>
#include <memory>
#include <string>

#include <torch/optim/adam.h>
#include <torch/serialize/archive.h>

#include "ddpg/base/config.h"
#include "ddpg/agent/networks.h"
#include "ddpg/train/replay_buffer.h"

namespace ddpg {

class CpuEngine;

// The critic's regression target: y = r + gamma * Q'(s', mu'(s')), times (1 - terminated) when masking true
// terminals. The report's code never masks (mask_terminals = false).
torch::Tensor td_target(const torch::Tensor& rewards, const torch::Tensor& terminals,
                        const torch::Tensor& next_q, double gamma, bool mask_terminals);

// Means over the updates since the last take_update_stats().
struct UpdateStats {
  std::int64_t updates = 0;  // critic steps
  double critic_loss = 0.0;  // MSE(Q(s,a), y)
  double actor_loss = 0.0;   // -mean Q(s, mu(s)), over the updates that stepped the actor
  double mean_q = 0.0;       // mean Q(s, a) of the sampled batches
};

// The running float32 sums behind UpdateStats, kept on the training device
// (no host synchronization inside an update).
struct UpdateSums {
  torch::Tensor critic_loss, actor_loss, q;
  std::int64_t count = 0;        // critic steps
  std::int64_t actor_count = 0;  // actor steps (fewer with policy_frequency > 1)
};

// torch::optim::Adam's state for one parameter (step count, moments). Adam
// creates it in its first step(); DDPG creates it up front as that step would
// (step 0, zero moments), so that both update paths and every checkpoint see it.
torch::optim::AdamParamState& adam_state(torch::optim::Adam& optimizer, const torch::Tensor& parameter);

class DDPG {
 public:
  DDPG(const Config& config, std::int64_t observation_size, std::int64_t action_size,
       torch::Device device);
  ~DDPG();
  DDPG(const DDPG&) = delete;
  DDPG& operator=(const DDPG&) = delete;

  // mu(s) for one observation, noise-free, in the actor's output units (the CPU engine where it
  // runs; else the actor module, normalizing with its running statistics).
  void act(const float* observation, float* action);

  // One update on a minibatch, in the reference's order: critic step, actor
  // step against the just-updated critic, soft update of both targets. With
  // update_actor false (policy_frequency > 1) only the critic steps.
  void update(const Batch& batch, bool update_actor = true);
  UpdateStats take_update_stats();

  // All four networks in one file (agent.pt); load() restores them into this agent.
  void save(const std::string& path) const;
  void load(const std::string& path);
  void save_networks(torch::serialize::OutputArchive& archive) const;
  void load_networks(torch::serialize::InputArchive& archive);
  // Everything an exact resume needs: the networks, both optimizers, the running sums.
  void save_state(torch::serialize::OutputArchive& archive) const;
  void load_state(torch::serialize::InputArchive& archive);

  // The running sums behind take_update_stats() (BatchedDDPG moves them in and out).
  UpdateSums& update_sums() { return sums_; }

  // Which update runs: the CPU engine (cpu_engine.h) or the reference below, and why.
  bool uses_cpu_engine() const { return engine_ != nullptr; }
  const std::string& engine_reason() const { return engine_reason_; }

  const Config& config() const { return config_; }
  torch::Device device() const { return device_; }
  std::int64_t observation_size() const { return observation_size_; }
  std::int64_t action_size() const { return action_size_; }

  Actor actor{nullptr}, actor_target{nullptr};
  Critic critic{nullptr}, critic_target{nullptr};
  std::unique_ptr<torch::optim::Adam> actor_optimizer, critic_optimizer;

 private:
  void record(const torch::Tensor& critic_loss, const torch::Tensor* actor_loss, const torch::Tensor& q);

  Config config_;
  std::int64_t observation_size_, action_size_;
  torch::Device device_;
  UpdateSums sums_;
  torch::Tensor act_input_;  // acting on a device: the observation's reused home there
  std::unique_ptr<CpuEngine> engine_;
  std::string engine_reason_;
};

}  // namespace ddpg
