#pragma once
// MountainCarContinuous-v0, reproducing
// gymnasium/envs/classic_control/continuous_mountain_car.py (identical
// dynamics in gym 0.21). step() stores the state as float32 (Gymnasium's
// np.array(..., dtype=np.float32)) and computes in double on those values,
// as numpy 1.x does; reset() and set_state() keep the state as given, in
// double, like Gymnasium's float64 reset array.
#include "ddpg/envs/env.h"

namespace ddpg {

class MountainCarContinuous final : public Env {
 public:
  static constexpr int kMaxEpisodeSteps = 999;  // Gymnasium's registration
  static constexpr double kMinAction = -1.0;
  static constexpr double kMaxAction = 1.0;
  static constexpr double kMinPosition = -1.2;
  static constexpr double kMaxPosition = 0.6;
  static constexpr double kMaxSpeed = 0.07;
  static constexpr double kGoalPosition = 0.45;
  static constexpr double kGoalVelocity = 0.0;
  static constexpr double kPower = 0.0015;

  MountainCarContinuous();

  const EnvSpec& spec() const override { return spec_; }
  std::vector<double> state() const override { return {position_, velocity_}; }
  void observe(float* observation) const override;

  // The track's height at x, used for drawing: 0.45 sin(3x) + 0.55.
  static double height(double x);

 protected:
  void reset_state() override;
  StepResult step_dynamics(const double* action, float* observation) override;
  void assign_state(const std::vector<double>& state) override;

 private:
  EnvSpec spec_;
  double position_ = 0.0;
  double velocity_ = 0.0;
};

}  // namespace ddpg
