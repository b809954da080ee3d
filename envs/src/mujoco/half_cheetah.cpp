#include "ddpg/envs/half_cheetah.h"

#include <algorithm>

namespace ddpg {

HalfCheetah::HalfCheetah()
    : MujocoEnv("HalfCheetah-v4", "half_cheetah.xml", 5, 17, kMaxEpisodeSteps, 4800.0, "gymnasium/envs/mujoco/half_cheetah_v4.py") {}

void HalfCheetah::observe_double(double* o) const {
  // exclude_current_positions_from_observation: qpos without x, then qvel.
  std::copy(qpos() + 1, qpos() + nq(), o);
  std::copy(qvel(), qvel() + nv(), o + nq() - 1);
}

void HalfCheetah::reset_model() {
  std::vector<double> q(init_qpos(), init_qpos() + nq()), v(init_qvel(), init_qvel() + nv());
  for (auto& x : q) x += np_random().uniform(-kResetNoiseScale, kResetNoiseScale);
  for (auto& x : v) x += kResetNoiseScale * np_random().standard_normal();
  set_qpos_qvel(q.data(), v.data());
}

StepResult HalfCheetah::step_dynamics(const double* action, float* observation) {
  const double x_before = qpos()[0];
  do_simulation(action);
  const double x_after = qpos()[0];
  const double x_velocity = (x_after - x_before) / dt();
  const double ctrl_cost = control_cost(action, kCtrlCostWeight);
  const double forward_reward = kForwardRewardWeight * x_velocity;
  observe(observation);
  set_terms({{"x_position", x_after}, {"x_velocity", x_velocity}, {"reward_run", forward_reward},
             {"reward_ctrl", -ctrl_cost}});
  return {forward_reward - ctrl_cost, false, false};
}

}  // namespace ddpg
