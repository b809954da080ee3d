#pragma once
// Pendulum-v1, reproducing gymnasium/envs/classic_control/pendulum.py
// (identical dynamics in gym 0.21, which the report used).
#include "ddpg/envs/env.h"

namespace ddpg {

class Pendulum final : public Env {
 public:
  static constexpr int kMaxEpisodeSteps = 200;  // Gymnasium's registration
  static constexpr double kMaxSpeed = 8.0;
  static constexpr double kMaxTorque = 2.0;
  static constexpr double kDt = 0.05;
  static constexpr double kMass = 1.0;
  static constexpr double kLength = 1.0;

  // g is a constructor parameter, as in Gymnasium (default 10.0).
  explicit Pendulum(double g = 10.0);

  const EnvSpec& spec() const override { return spec_; }
  std::vector<double> state() const override { return {theta_, theta_dot_}; }
  void observe(float* observation) const override;
  double g() const { return g_; }
  // The last clipped torque (Gymnasium's last_u), for drawing.
  double last_torque() const { return last_u_; }

  // ((x + pi) mod 2pi) - pi with numpy's floor-mod semantics.
  static double angle_normalize(double x);

 protected:
  void reset_state() override;
  StepResult step_dynamics(const double* action, float* observation) override;
  void assign_state(const std::vector<double>& state) override;

 private:
  EnvSpec spec_;
  double g_;
  double theta_ = 0.0;      // 0 = upright; never wrapped
  double theta_dot_ = 0.0;
  double last_u_ = 0.0;
};

}  // namespace ddpg
