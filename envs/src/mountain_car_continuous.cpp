#include "ddpg/envs/mountain_car_continuous.h"

#include <algorithm>
#include <cmath>

namespace ddpg {

MountainCarContinuous::MountainCarContinuous() {
  spec_.id = "MountainCarContinuous-v0";
  spec_.observation_space = {{kMinPosition, -kMaxSpeed}, {kMaxPosition, kMaxSpeed}};
  spec_.action_space = {{kMinAction}, {kMaxAction}};
  spec_.max_episode_steps = kMaxEpisodeSteps;
  spec_.reward_threshold = 90.0;
  spec_.state_names = {"position", "velocity"};
  spec_.upstream = "gymnasium/envs/classic_control/continuous_mountain_car.py";
}

double MountainCarContinuous::height(double x) { return 0.45 * std::sin(3.0 * x) + 0.55; }

void MountainCarContinuous::observe(float* observation) const {
  observation[0] = static_cast<float>(position_);
  observation[1] = static_cast<float>(velocity_);
}

void MountainCarContinuous::reset_state() {
  // uniform(low=-0.6, high=-0.4): -0.6 + 0.19999999999999996 * U(0, 1),
  // kept in double until the first step (Gymnasium's reset array is float64).
  position_ = rng().uniform(-0.6, -0.4);
  velocity_ = 0.0;
}

StepResult MountainCarContinuous::step_dynamics(const double* action, float* observation) {
  const double a = action[0];
  // Double arithmetic on the stored state, as numpy 1.x does with python floats.
  double position = position_;
  double velocity = velocity_;
  const double force = std::min(std::max(a, kMinAction), kMaxAction);

  velocity += force * kPower - 0.0025 * std::cos(3.0 * position);
  velocity = std::clamp(velocity, -kMaxSpeed, kMaxSpeed);
  position += velocity;
  position = std::clamp(position, kMinPosition, kMaxPosition);
  // Inelastic wall on the left only. After a hit the stored float32(-1.2) is
  // below -1.2, so the next step clips it again.
  if (position == kMinPosition && velocity < 0) velocity = 0.0;

  // Tested on the doubles, before the float32 store.
  const bool terminated = position >= kGoalPosition && velocity >= kGoalVelocity;
  double reward = terminated ? 100.0 : 0.0;
  reward -= (a * a) * 0.1;  // the UNCLIPPED action pays the energy penalty

  position_ = static_cast<float>(position);  // the float32 store
  velocity_ = static_cast<float>(velocity);
  observe(observation);
  return {reward, terminated, false};
}

void MountainCarContinuous::assign_state(const std::vector<double>& state) {
  position_ = state[0];
  velocity_ = state[1];
}

}  // namespace ddpg
