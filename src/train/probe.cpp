#include "ddpg/train/probe.h"

#include <torch/torch.h>

#include "ddpg/agent/agent_state.h"
#include "ddpg/agent/update.h"
#include "ddpg/agent/update_math.h"

namespace ddpg {

ProbeStats probe_critic(const AgentState& agent, const std::vector<float>& rows) {
  const std::int64_t obs = agent.observation_size(), act = agent.action_size();
  const std::int64_t width = minibatch_row_size(obs, act);
  const auto n = static_cast<std::int64_t>(rows.size()) / width;
  if (n == 0) return {};
  torch::NoGradGuard no_grad;
  auto host = torch::empty({n, width});
  std::copy(rows.begin(), rows.end(), host.data_ptr<float>());
  const auto all = host.to(agent.device());
  const auto s = all.narrow(1, 0, obs), a = all.narrow(1, obs, act), r = all.narrow(1, obs + act, 1);
  const auto s2 = all.narrow(1, obs + act + 1, obs), terminal = all.narrow(1, 2 * obs + act + 1, 1);
  // The modules are shared handles: acting in eval mode (batch norm's running statistics), then back.
  auto& actor = *agent.actor().ptr();
  auto& critic = *agent.critic().ptr();
  const bool actor_training = actor.is_training(), critic_training = critic.is_training();
  actor.eval();
  critic.eval();
  const Config& c = agent.config();
  const auto y = td_target(r, terminal, agent.critic_target().ptr()->forward(s2, agent.actor_target().ptr()->forward(s2)),
                           c.gamma, c.mask_terminals);
  const auto q = critic.forward(s, a);
  ProbeStats stats;
  stats.td_mse = squared_error(q, y).mean().item<double>();
  stats.q_mean = q.mean().item<double>();
  stats.q_policy = critic.forward(s, actor.forward(s)).mean().item<double>();
  actor.train(actor_training);
  critic.train(critic_training);
  return stats;
}

}  // namespace ddpg
