#pragma once
// The reference update: the report's update() (DDPG-RL-final model.py), in its
// order, through the networks' forward() with autograd, loss.backward() and
// torch::optim::Adam::step(). Every other path is tested against it.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/optim/adam.h>

#include "ddpg/agent/update.h"

namespace ddpg {

class ReferenceUpdate final : public Update {
 public:
  // Trains `state` (which must outlive it): its Adam steps the state's own moments.
  explicit ReferenceUpdate(AgentState& state);

  // One update on a minibatch: critic step, actor step against the just-updated critic, soft update
  // of both targets. With update_actor false (policy_frequency > 1) only the critic steps.
  void update(const Batch& batch, bool update_actor = true);
  // mu(s) for one observation, noise-free, normalizing with the running statistics (batch norm's eval mode).
  void act_one(const float* observation, float* action);

  std::int64_t size() const override { return 1; }
  void act(const float* observations, float* actions) override { act_one(observations, actions); }
  void act_rows(const float* observations, float* actions, std::int64_t rows) override {
    for (std::int64_t r = 0; r < rows; ++r)
      act_one(observations + r * state_.observation_size(), actions + r * state_.action_size());
  }
  float* minibatch(std::int64_t) override { return rows_.rows(); }
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor) override;
  UpdateStats take_update_stats(std::int64_t k) override;
  const AgentState& agent(std::int64_t) override { return state_; }
  void load_agent(std::int64_t, const AgentState& from) override { state_.assign(from); }
  std::string describe() const override { return "the reference (autograd + torch::optim::Adam)"; }

 private:
  void record(const torch::Tensor& critic_loss, const torch::Tensor* actor_loss, const torch::Tensor& q);
  void follow_loads();  // after something else wrote the state: Adam's step counts from it

  AgentState& state_;
  Actor actor_, actor_target_;
  Critic critic_, critic_target_;
  std::unique_ptr<torch::optim::Adam> actor_optimizer_, critic_optimizer_;
  std::uint64_t seen_version_;
  MinibatchRows rows_;
  torch::Tensor act_host_, act_input_;  // the observation's reused homes, on the host and on the device
};

}  // namespace ddpg
