#include "ddpg/envs/reacher.h"

#include <algorithm>
#include <cmath>

namespace ddpg {

Reacher::Reacher()
    : MujocoEnv("Reacher-v4", "reacher.xml", 2, 11, kMaxEpisodeSteps, -3.75, "gymnasium/envs/mujoco/reacher_v4.py"),
      fingertip_(body_id("fingertip")),
      target_(body_id("target")) {}

double Reacher::fingertip_distance(double* vec) const {
  const double *f = body_xpos(fingertip_), *t = body_xpos(target_);
  for (int i = 0; i < 3; ++i) vec[i] = f[i] - t[i];
  return std::sqrt(vec[0] * vec[0] + vec[1] * vec[1] + vec[2] * vec[2]);
}

void Reacher::observe_double(double* o) const {
  const double* q = qpos();
  o[0] = std::cos(q[0]);
  o[1] = std::cos(q[1]);
  o[2] = std::sin(q[0]);
  o[3] = std::sin(q[1]);
  std::copy(q + 2, q + nq(), o + 4);
  o[4 + nq() - 2] = qvel()[0];
  o[5 + nq() - 2] = qvel()[1];
  fingertip_distance(o + 6 + nq() - 2);
}

void Reacher::reset_model() {
  std::vector<double> q(init_qpos(), init_qpos() + nq()), v(init_qvel(), init_qvel() + nv());
  for (auto& x : q) x = np_random().uniform(-0.1, 0.1) + x;
  double goal[2];
  for (;;) {
    goal[0] = np_random().uniform(-0.2, 0.2);
    goal[1] = np_random().uniform(-0.2, 0.2);
    if (std::sqrt(goal[0] * goal[0] + goal[1] * goal[1]) < 0.2) break;
  }
  q[static_cast<std::size_t>(nq() - 2)] = goal[0];
  q[static_cast<std::size_t>(nq() - 1)] = goal[1];
  for (auto& x : v) x += np_random().uniform(-0.005, 0.005);
  v[static_cast<std::size_t>(nv() - 2)] = 0.0;
  v[static_cast<std::size_t>(nv() - 1)] = 0.0;
  set_qpos_qvel(q.data(), v.data());
}

StepResult Reacher::step_dynamics(const double* action, float* observation) {
  double vec[3];
  const double reward_dist = -fingertip_distance(vec);
  double ctrl = 0.0;  // np.square(a).sum()
  for (std::size_t i = 0; i < action_size(); ++i) ctrl += action[i] * action[i];
  const double reward_ctrl = -ctrl;
  do_simulation(action);
  observe(observation);
  set_terms({{"reward_dist", reward_dist}, {"reward_ctrl", reward_ctrl}});
  return {reward_dist + reward_ctrl, false, false};
}

}  // namespace ddpg
