#include "ddpg/envs/pendulum.h"

#include <algorithm>
#include <cmath>

namespace ddpg {

Pendulum::Pendulum(double g) : g_(g) {
  spec_.id = "Pendulum-v1";
  spec_.observation_space = {{-1.0, -1.0, -kMaxSpeed}, {1.0, 1.0, kMaxSpeed}};
  spec_.action_space = {{-kMaxTorque}, {kMaxTorque}};
  spec_.max_episode_steps = kMaxEpisodeSteps;
  spec_.state_names = {"theta", "thetadot"};
  spec_.upstream = "gymnasium/envs/classic_control/pendulum.py";
}

double Pendulum::angle_normalize(double x) {
  double r = std::fmod(x + M_PI, 2.0 * M_PI);
  if (r < 0) r += 2.0 * M_PI;  // numpy's % takes the sign of the divisor
  return r - M_PI;
}

void Pendulum::observe(float* observation) const {
  observation[0] = static_cast<float>(std::cos(theta_));
  observation[1] = static_cast<float>(std::sin(theta_));
  observation[2] = static_cast<float>(theta_dot_);
}

void Pendulum::reset_state() {
  // Gymnasium: uniform(low=-[pi, 1], high=[pi, 1]): theta first, then thetadot.
  theta_ = rng().uniform(-M_PI, M_PI);
  theta_dot_ = rng().uniform(-1.0, 1.0);
  last_u_ = 0.0;
}

StepResult Pendulum::step_dynamics(const double* action, float* observation) {
  const double u = std::clamp(action[0], -kMaxTorque, kMaxTorque);
  last_u_ = u;
  // The cost uses the pre-step state and the clipped torque, left to right.
  const double th = angle_normalize(theta_);
  const double costs = th * th + 0.1 * (theta_dot_ * theta_dot_) + 0.001 * (u * u);

  // Grouping as upstream: (3g/(2l) sin(theta) + 3/(m l^2) u) * dt, dt not distributed.
  double new_theta_dot =
      theta_dot_ + (3.0 * g_ / (2.0 * kLength) * std::sin(theta_) + 3.0 / (kMass * kLength * kLength) * u) * kDt;
  new_theta_dot = std::clamp(new_theta_dot, -kMaxSpeed, kMaxSpeed);
  // Pendulum-v1 integrates theta with the clipped velocity (v0 did not).
  theta_ = theta_ + new_theta_dot * kDt;
  theta_dot_ = new_theta_dot;

  observe(observation);
  return {-costs, false, false};
}

void Pendulum::assign_state(const std::vector<double>& state) {
  theta_ = state[0];
  theta_dot_ = state[1];
  last_u_ = 0.0;
}

}  // namespace ddpg
