#pragma once
// Where the actor's output becomes an env action, in one place, so that
// training, testing, eval and the exported policy all agree.
//
// The actor outputs tanh in [-1, 1] ("actor units"). Replay stores actions in
// actor units. With scale_actions the env gets low + (a + 1)/2 (high - low);
// without (the report's quirk) the env gets the actor units as they are.
// clip_actions clips the noisy action to the actor-unit bounds ([-1, 1] when
// scaling, else the env's bounds); the report's code discards its clip.
#include <vector>

#include "ddpg/envs/env.h"

namespace ddpg {

class ActionMap {
 public:
  ActionMap(const Box& action_space, bool scale_actions, bool clip_actions);

  // a = mu(s) + eps * noise, clipped when clip_actions; written in actor units.
  void explore(const float* mu, const double* noise, double eps, float* actor_action) const;
  // mu(s) as sent in a noise-free test: clipped when clip_actions.
  void exploit(const float* mu, float* actor_action) const;
  // Actor units to env units.
  void to_env(const float* actor_action, double* env_action) const;
  // Env units to actor units (the warm-up's uniform actions are stored so).
  void from_env(const double* env_action, float* actor_action) const;

  std::size_t size() const { return low_.size(); }
  bool scales() const { return scale_; }
  bool clips() const { return clip_; }
  const std::vector<double>& env_low() const { return low_; }
  const std::vector<double>& env_high() const { return high_; }
  // Bounds of the actor units: [-1, 1] when scaling, else the env's.
  double actor_low(std::size_t i) const { return scale_ ? -1.0 : low_[i]; }
  double actor_high(std::size_t i) const { return scale_ ? 1.0 : high_[i]; }

 private:
  std::vector<double> low_, high_;
  bool scale_, clip_;
};

}  // namespace ddpg
