#pragma once
// Walker2d-v4, reproducing gymnasium/envs/mujoco/walker2d_v4.py (Gymnasium 0.26.3) with its
// defaults: reward = forward velocity + 1 (healthy) - 1e-3 |a|^2; terminated once unhealthy: torso
// height z = qpos[1] outside (0.8, 2) or angle qpos[2] outside (-1, 1); observation qpos[1:] and
// qvel clipped to [-10, 10] (17); reset noise U(+-5e-3) on qpos and qvel, frame_skip 4, 1000 steps.
#include "ddpg/envs/mujoco_env.h"

namespace ddpg {

class Walker2d final : public MujocoEnv {
 public:
  static constexpr int kMaxEpisodeSteps = 1000;  // Gymnasium's registration
  static constexpr double kForwardRewardWeight = 1.0;
  static constexpr double kCtrlCostWeight = 1e-3;
  static constexpr double kHealthyReward = 1.0;
  static constexpr double kHealthyZMin = 0.8, kHealthyZMax = 2.0;
  static constexpr double kHealthyAngleMin = -1.0, kHealthyAngleMax = 1.0;
  static constexpr double kResetNoiseScale = 5e-3;

  Walker2d();
  void observe_double(double* observation) const override;
  bool is_healthy() const;

 protected:
  void reset_model() override;
  StepResult step_dynamics(const double* action, float* observation) override;
};

}  // namespace ddpg
