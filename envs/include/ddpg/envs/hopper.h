#pragma once
// Hopper-v4, reproducing gymnasium/envs/mujoco/hopper_v4.py (Gymnasium 0.26.3) with its defaults:
// reward = forward velocity + 1 (healthy) - 1e-3 |a|^2; terminated once unhealthy: qpos[2:] and
// qvel outside (-100, 100), torso height z = qpos[1] not above 0.7 or angle qpos[2] outside
// (-0.2, 0.2); observation qpos[1:] and qvel clipped to [-10, 10] (11); reset noise U(+-5e-3) on
// qpos and qvel, frame_skip 4, 1000 steps.
#include "ddpg/envs/mujoco_env.h"

namespace ddpg {

class Hopper final : public MujocoEnv {
 public:
  static constexpr int kMaxEpisodeSteps = 1000;  // Gymnasium's registration
  static constexpr double kForwardRewardWeight = 1.0;
  static constexpr double kCtrlCostWeight = 1e-3;
  static constexpr double kHealthyReward = 1.0;
  static constexpr double kHealthyStateMin = -100.0, kHealthyStateMax = 100.0;
  static constexpr double kHealthyZMin = 0.7;  // no upper bound (inf)
  static constexpr double kHealthyAngleMin = -0.2, kHealthyAngleMax = 0.2;
  static constexpr double kResetNoiseScale = 5e-3;

  Hopper();
  void observe_double(double* observation) const override;
  bool is_healthy() const;

 protected:
  void reset_model() override;
  StepResult step_dynamics(const double* action, float* observation) override;
};

}  // namespace ddpg
