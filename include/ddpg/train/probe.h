#pragma once
// The critic on a fixed probe set (config key critic_probe): the run's first N transitions, its
// warm-up's, which a replay memory of the report's 10,000 transitions overwrites first (after about
// 50 Pendulum episodes). Logged after every training episode (probe.csv), it shows whether the critic
// forgets those states once they are gone from its memory (REPRODUCTION.md, "Slumps").
#include <cstdint>
#include <vector>

namespace ddpg {

class AgentState;

struct ProbeStats {
  double td_mse = 0;    // mean (Q(s, a) - y)^2, y the TD target through the target networks
  double q_mean = 0;    // mean Q(s, a) over the probe transitions
  double q_policy = 0;  // mean Q(s, mu(s)): what the critic thinks of the policy at those states
};

// The state's networks on the probe transitions, `rows` of s, a, r, s', terminal (minibatch_row_size
// floats each), without gradients and with batch norm's running statistics: nothing of the state changes.
ProbeStats probe_critic(const AgentState& agent, const std::vector<float>& rows);

}  // namespace ddpg
