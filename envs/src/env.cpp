#include "ddpg/envs/env.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace ddpg {

void Env::observe_double(double* observation) const {
  std::vector<float> f(observation_size());
  observe(f.data());
  std::copy(f.begin(), f.end(), observation);
}

void Env::reset(std::optional<std::uint64_t> seed, float* observation) {
  if (seed) seed_generator(*seed);
  elapsed_steps_ = 0;
  reset_state();
  observe(observation);
}

StepResult Env::step(const double* action, float* observation) {
  StepResult result = step_dynamics(action, observation);
  // Gymnasium's TimeLimit: the step that makes the count reach the limit truncates.
  ++elapsed_steps_;
  if (elapsed_steps_ >= spec().max_episode_steps) result.truncated = true;
  return result;
}

void Env::set_state(const std::vector<double>& state, int elapsed_steps) {
  const auto& names = spec().state_names;
  if (state.size() != names.size()) {
    std::string expected;
    for (const auto& n : names) expected += (expected.empty() ? "" : ",") + n;
    throw std::invalid_argument(spec().id + " state needs " + std::to_string(names.size()) +
                                " values (" + expected + "), got " + std::to_string(state.size()));
  }
  if (elapsed_steps < 0 || elapsed_steps >= spec().max_episode_steps)
    throw std::invalid_argument("elapsed steps must be in [0, " + std::to_string(spec().max_episode_steps) + ")");
  assign_state(state);
  elapsed_steps_ = elapsed_steps;
}

std::vector<float> Env::reset(std::optional<std::uint64_t> seed) {
  std::vector<float> observation(observation_size());
  reset(seed, observation.data());
  return observation;
}

Env::Transition Env::step(const std::vector<double>& action) {
  if (action.size() != action_size())
    throw std::invalid_argument(spec().id + " takes " + std::to_string(action_size()) +
                                " action values, got " + std::to_string(action.size()));
  Transition t{std::vector<float>(observation_size()), 0.0, false, false};
  const StepResult r = step(action.data(), t.observation.data());
  t.reward = r.reward;
  t.terminated = r.terminated;
  t.truncated = r.truncated;
  return t;
}

}  // namespace ddpg
