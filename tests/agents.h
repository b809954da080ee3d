#pragma once
// Helpers of the agent tests (ddpg_test, cpu_engine_test, batched_ddpg_test, cuda_test).
#include <memory>
#include <vector>

#include <torch/torch.h>

#include "ddpg/agent/agent_state.h"
#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/update.h"
#include "ddpg/base/seeding.h"

namespace ddpg::test {

// The networks a config of these sizes builds (actor_spec, critic_spec).
inline Actor make_actor(std::int64_t obs, std::int64_t act, std::vector<std::int64_t> hidden = {256, 64},
                        bool batch_norm = false) {
  Config c;
  c.actor_hidden = std::move(hidden);
  c.batch_norm = batch_norm;
  return Actor(actor_spec(c, obs, act));
}
inline Critic make_critic(std::int64_t obs, std::int64_t act, std::vector<std::int64_t> hidden = {256, 64},
                          int action_layer = 1, double final_layer_init = 0.0, bool batch_norm = false) {
  Config c;
  c.critic_hidden = std::move(hidden);
  c.critic_action_layer = action_layer;
  c.final_layer_init = final_layer_init;
  c.batch_norm = batch_norm;
  return Critic(critic_spec(c, obs, act));
}

// A network's parameters, then its buffers (batch norm's running statistics and batch counts), as one
// float64 vector on the CPU.
inline torch::Tensor flat(const torch::nn::Module& m) {
  std::vector<torch::Tensor> parts;
  for (const auto& p : m.parameters()) parts.push_back(p.detach().to(torch::kCPU, torch::kFloat64).reshape(-1));
  for (const auto& b : m.buffers()) parts.push_back(b.detach().to(torch::kCPU, torch::kFloat64).reshape(-1));
  return torch::cat(parts);
}

// All four networks: actor, critic, actor target, critic target.
inline std::vector<torch::Tensor> nets(const AgentState& a) {
  return {flat(*a.actor()), flat(*a.critic()), flat(*a.actor_target()), flat(*a.critic_target())};
}

// The report preset with this seed, on the reference path; with the paper's batch norm where asked.
inline Config reference_config(std::uint64_t seed, bool batch_norm = false) {
  Config c;
  c.seed = seed;
  c.engine = "reference";
  c.batch_norm = batch_norm;
  return c;
}

// A single run's agent on the CPU, as the trainer starts it (its seed's init stream).
inline std::unique_ptr<AgentState> agent_of(const Config& c, int obs, int act) {
  return initial_state(c, obs, act, torch::kCPU);
}

// The batched agent of these configs, each agent starting as its single run does.
inline std::unique_ptr<BatchedDDPG> batched(const std::vector<Config>& configs, int obs, int act, torch::Device device,
                                            GraphOptions graphs = {}) {
  std::vector<std::unique_ptr<AgentState>> starts;
  std::vector<const AgentState*> views;
  for (const auto& c : configs) {
    starts.push_back(agent_of(c, obs, act));
    views.push_back(starts.back().get());
  }
  return std::make_unique<BatchedDDPG>(views, device, std::move(graphs));
}

// A minibatch as the rows Update::minibatch() takes: s, a, r, s', terminal.
inline void put_rows(const Batch& b, float* rows) {
  const auto packed = torch::cat({b.states, b.actions, b.rewards, b.next_states, b.terminals}, 1).contiguous();
  std::copy_n(packed.data_ptr<float>(), packed.numel(), rows);
}

}  // namespace ddpg::test
