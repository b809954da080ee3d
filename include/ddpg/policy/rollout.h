#pragma once
// One episode of a fixed policy: the one loop behind the trainer's noise-free
// test episodes, `ddpg eval` and `ddpg render`.
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "ddpg/envs/env.h"

namespace ddpg {

struct EpisodeResult {
  double total_reward = 0;
  int length = 0;
  bool reached_terminal = false;
};

// The env action for an observation (writes env.action_size() values).
using ActionFn = std::function<void(const float* observation, double* env_action)>;
// Sees the env after reset (t = 0, no action yet) and after every step, with
// the action sent, the return so far and whether the episode is over.
using StepObserver =
    std::function<void(const Env& env, const std::vector<double>& action, int t, double total, bool over)>;

struct RolloutOptions {
  std::optional<std::vector<double>> start_state;  // set after the reset (ddpg render --state)
  StepObserver on_step;
};

// From env.reset(seed) until the episode terminates or the time limit cuts it.
EpisodeResult rollout(Env& env, std::uint64_t seed, const ActionFn& act, const RolloutOptions& options = {});

}  // namespace ddpg
