#pragma once
// HalfCheetah-v4, reproducing gymnasium/envs/mujoco/half_cheetah_v4.py (Gymnasium 0.26.3) with its
// defaults: reward = forward velocity - 0.1 |a|^2, never terminates, observation qpos[1:] and qvel
// (17), reset noise U(+-0.1) on qpos and 0.1 N(0, 1) on qvel, frame_skip 5, 1000 steps.
#include "ddpg/envs/mujoco_env.h"

namespace ddpg {

class HalfCheetah final : public MujocoEnv {
 public:
  static constexpr int kMaxEpisodeSteps = 1000;  // Gymnasium's registration
  static constexpr double kForwardRewardWeight = 1.0;
  static constexpr double kCtrlCostWeight = 0.1;
  static constexpr double kResetNoiseScale = 0.1;

  HalfCheetah();
  void observe_double(double* observation) const override;

 protected:
  void reset_model() override;
  StepResult step_dynamics(const double* action, float* observation) override;
};

}  // namespace ddpg
