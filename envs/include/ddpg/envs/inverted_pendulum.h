#pragma once
// InvertedPendulum-v4, reproducing gymnasium/envs/mujoco/inverted_pendulum_v4.py (Gymnasium
// 0.26.3): reward 1 per step; terminated when the observation is not finite or the pole angle
// |qpos[1]| exceeds 0.2; observation qpos and qvel (4); reset noise U(+-0.01) on both,
// frame_skip 2, 1000 steps, solved at 950.
#include "ddpg/envs/mujoco_env.h"

namespace ddpg {

class InvertedPendulum final : public MujocoEnv {
 public:
  static constexpr int kMaxEpisodeSteps = 1000;  // Gymnasium's registration
  InvertedPendulum();
  void observe_double(double* observation) const override;

 protected:
  void reset_model() override;
  StepResult step_dynamics(const double* action, float* observation) override;
};

}  // namespace ddpg
