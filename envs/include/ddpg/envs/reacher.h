#pragma once
// Reacher-v4, reproducing gymnasium/envs/mujoco/reacher_v4.py (Gymnasium 0.26.3): reward =
// -|fingertip - target| - |a|^2, both read BEFORE the step's simulation (the distance from the body
// positions that the previous mj_step left); never terminates; observation cos and sin of the two
// arm angles, the target's position, the arm's two velocities, fingertip - target (11); reset: the
// arm's angles U(+-0.1), a target drawn U(+-0.2)^2 until within 0.2 of the centre, velocities
// U(+-0.005) (the target's 0), frame_skip 2, 50 steps, solved at -3.75.
//
// The distance is a left-to-right square root of squares; numpy's linalg.norm takes a BLAS dot,
// which can round the last bit differently.
#include "ddpg/envs/mujoco_env.h"

namespace ddpg {

class Reacher final : public MujocoEnv {
 public:
  static constexpr int kMaxEpisodeSteps = 50;  // Gymnasium's registration
  Reacher();
  void observe_double(double* observation) const override;

 protected:
  void reset_model() override;
  StepResult step_dynamics(const double* action, float* observation) override;

 private:
  double fingertip_distance(double* vec) const;  // fingertip - target into vec[3]; its length
  int fingertip_, target_;
};

}  // namespace ddpg
