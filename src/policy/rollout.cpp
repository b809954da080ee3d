#include "ddpg/policy/rollout.h"

namespace ddpg {

EpisodeResult rollout(Env& env, std::uint64_t seed, const ActionFn& act, const RolloutOptions& options) {
  std::vector<float> s(env.observation_size());
  std::vector<double> a;
  EpisodeResult result;
  env.reset(seed, s.data());
  if (options.start_state) {
    env.set_state(*options.start_state);
    env.observe(s.data());
  }
  if (options.on_step) options.on_step(env, a, 0, 0.0, false);
  a.resize(env.action_size());
  for (;;) {
    act(s.data(), a.data());
    const StepResult r = env.step(a.data(), s.data());
    result.total_reward += r.reward;
    ++result.length;
    if (r.terminated) result.reached_terminal = true;
    const bool over = r.terminated || r.truncated;
    if (options.on_step) options.on_step(env, a, result.length, result.total_reward, over);
    if (over) return result;
  }
}

}  // namespace ddpg
