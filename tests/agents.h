#pragma once
// Helpers of the agent tests (cpu_engine_test, batched_ddpg_test, cuda_test).
#include <memory>
#include <vector>

#include <torch/torch.h>

#include "ddpg/agent/ddpg.h"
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

// A network's parameters as one float64 vector on the CPU.
inline torch::Tensor flat(const torch::nn::Module& m) {
  std::vector<torch::Tensor> parts;
  for (const auto& p : m.parameters()) parts.push_back(p.detach().to(torch::kCPU, torch::kFloat64).reshape(-1));
  return torch::cat(parts);
}

// All four networks: actor, critic, actor target, critic target.
inline std::vector<torch::Tensor> nets(const DDPG& a) {
  return {flat(*a.actor), flat(*a.critic), flat(*a.actor_target), flat(*a.critic_target)};
}

// The report preset with this seed, on the reference path.
inline Config reference_config(std::uint64_t seed) {
  Config c;
  c.seed = seed;
  c.engine = "reference";
  return c;
}

// A single run's agent on the CPU, built as the trainer builds it (its seed's init stream).
inline std::unique_ptr<DDPG> agent_of(const Config& c, int obs, int act) {
  torch::manual_seed(derive_seed(c.seed, kTorchInit));
  return std::make_unique<DDPG>(c, obs, act, torch::kCPU);
}

}  // namespace ddpg::test
