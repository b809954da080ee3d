#include "ddpg/policy/action_map.h"

#include <algorithm>

namespace ddpg {

ActionMap::ActionMap(const Box& action_space, bool scale_actions, bool clip_actions)
    : low_(action_space.low), high_(action_space.high), scale_(scale_actions), clip_(clip_actions) {}

void ActionMap::explore(const float* mu, const double* noise, double eps, float* out) const {
  for (std::size_t i = 0; i < size(); ++i) {
    // float32 like the reference's numpy action (actor output + float64 noise, stored float32).
    double a = static_cast<double>(mu[i]) + eps * noise[i];
    if (clip_) a = std::clamp(a, actor_low(i), actor_high(i));
    out[i] = static_cast<float>(a);
  }
}

void ActionMap::exploit(const float* mu, float* out) const {
  for (std::size_t i = 0; i < size(); ++i)
    out[i] = clip_ ? static_cast<float>(std::clamp(static_cast<double>(mu[i]), actor_low(i), actor_high(i))) : mu[i];
}

void ActionMap::to_env(const float* a, double* env) const {
  for (std::size_t i = 0; i < size(); ++i)
    env[i] = scale_ ? low_[i] + (static_cast<double>(a[i]) + 1.0) * 0.5 * (high_[i] - low_[i])
                    : static_cast<double>(a[i]);
}

void ActionMap::from_env(const double* env, float* a) const {
  for (std::size_t i = 0; i < size(); ++i)
    a[i] = static_cast<float>(scale_ ? (env[i] - low_[i]) / (high_[i] - low_[i]) * 2.0 - 1.0 : env[i]);
}

}  // namespace ddpg
