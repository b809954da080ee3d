#include <cmath>

#include <gtest/gtest.h>

#include "ddpg/policy/action_map.h"
#include "ddpg/base/config.h"
#include "ddpg/train/exploration.h"

namespace ddpg {
namespace {

TEST(EpsilonSchedule, MatchesReportFigure3) {
  const EpsilonSchedule eps{0.9, 0.95, 0.05};
  EXPECT_DOUBLE_EQ(eps(0), 0.9);
  EXPECT_DOUBLE_EQ(eps(1), 0.855);
  EXPECT_NEAR(eps(10), 0.9 * std::pow(0.95, 10), 1e-15);
  EXPECT_GT(eps(56), 0.05);  // 0.0509...
  EXPECT_DOUBLE_EQ(eps(57), 0.05);  // first episode at the floor
  EXPECT_DOUBLE_EQ(eps(299), 0.05);
}

TEST(OrnsteinUhlenbeck, StartsAtMuAndRevertsToIt) {
  // Without diffusion, x_{t+1} - mu = (1 - theta dt)(x_t - mu).
  OrnsteinUhlenbeckNoise ou(1, 0.15, 0.0, 0.5, 1.0, false);
  EXPECT_EQ(ou.state()[0], 0.5);
  ou.set_state({2.5});
  Rng rng(0);
  double x = 0;
  ou.sample(rng, &x);
  EXPECT_DOUBLE_EQ(x, 0.5 + 0.85 * 2.0);
  for (int i = 0; i < 200; ++i) ou.sample(rng, &x);
  EXPECT_NEAR(x, 0.5, 1e-12);
}

TEST(OrnsteinUhlenbeck, StationaryVarianceAndAutocorrelation) {
  for (double dt : {1.0, 0.01}) {
    OrnsteinUhlenbeckNoise ou(1, 0.15, 0.2, 0.0, dt, false);
    const double var = ou.stationary_variance();
    // dt = 1: 0.04 / (1 - 0.85^2) = 0.14414...
    if (dt == 1.0) EXPECT_NEAR(var, 0.04 / (1 - 0.85 * 0.85), 1e-15);
    Rng rng(42);
    double x = 0, prev = 0;
    for (int i = 0; i < 5000; ++i) ou.sample(rng, &x);  // burn in
    const int n = 400000;
    double sum = 0, sq = 0, lag = 0;
    prev = x;
    for (int i = 0; i < n; ++i) {
      ou.sample(rng, &x);
      sum += x;
      sq += x * x;
      lag += x * prev;
      prev = x;
    }
    const double mean = sum / n, v = sq / n - mean * mean;
    EXPECT_NEAR(v / var, 1.0, dt == 1.0 ? 0.03 : 0.15) << "dt=" << dt;
    EXPECT_NEAR(lag / n / v, 1.0 - 0.15 * dt, dt == 1.0 ? 0.02 : 0.002) << "dt=" << dt;  // lag-1 correlation
    EXPECT_NEAR(mean, 0.0, 5 * std::sqrt(var) * std::sqrt((2 - 0.15 * dt) / (0.15 * dt) / n));
  }
}

TEST(OrnsteinUhlenbeck, ResetPolicy) {
  Rng rng(1);
  double x = 0;
  OrnsteinUhlenbeckNoise never(1, 0.15, 0.2, 0.0, 1.0, false), each(1, 0.15, 0.2, 0.0, 1.0, true);
  for (int i = 0; i < 10; ++i) {
    never.sample(rng, &x);
    each.sample(rng, &x);
  }
  never.on_episode_start();
  each.on_episode_start();
  EXPECT_NE(never.state()[0], 0.0);  // the report: never reset
  EXPECT_EQ(each.state()[0], 0.0);
}

TEST(GaussianNoise, MomentsAndIndependence) {
  GaussianNoise g(1, 0.2);
  Rng rng(5);
  const int n = 400000;
  double sum = 0, sq = 0, lag = 0, prev = 0, x = 0;
  for (int i = 0; i < n; ++i) {
    g.sample(rng, &x);
    sum += x;
    sq += x * x;
    lag += x * prev;
    prev = x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.002);
  EXPECT_NEAR(sq / n, 0.04, 0.001);
  EXPECT_NEAR(lag / n / 0.04, 0.0, 0.01);
}

TEST(ActionMap, ReportQuirkSendsUnscaledUnclippedActions) {
  const Box bounds{{-2.0}, {2.0}};
  const ActionMap report(bounds, false, false);
  const float mu = 0.9f;
  const double noise = 3.0;
  float a = 0;
  double env = 0;
  report.explore(&mu, &noise, 0.5, &a);
  report.to_env(&a, &env);
  EXPECT_FLOAT_EQ(a, 2.4f);  // 0.9 + 0.5 * 3: not clipped to 2
  EXPECT_DOUBLE_EQ(env, static_cast<double>(2.4f));
  report.exploit(&mu, &a);
  report.to_env(&a, &env);
  EXPECT_DOUBLE_EQ(env, static_cast<double>(0.9f));  // tanh output used as torque, not scaled to 2
}

TEST(ActionMap, CorrectedFormScalesAndClips) {
  const Box bounds{{-2.0}, {2.0}};
  const ActionMap fixed(bounds, true, true);
  const float mu = 0.5f;
  const double noise = 3.0;
  float a = 0;
  double env = 0;
  fixed.explore(&mu, &noise, 0.5, &a);
  EXPECT_FLOAT_EQ(a, 1.0f);  // clipped in actor units
  fixed.to_env(&a, &env);
  EXPECT_DOUBLE_EQ(env, 2.0);
  fixed.exploit(&mu, &a);
  fixed.to_env(&a, &env);
  EXPECT_DOUBLE_EQ(env, 1.0);
  double warm = -1.0;
  fixed.from_env(&warm, &a);
  EXPECT_FLOAT_EQ(a, -0.5f);
  const ActionMap asym(Box{{0.0}, {4.0}}, true, false);
  const float m = 0.0f;
  asym.to_env(&m, &env);
  EXPECT_DOUBLE_EQ(env, 2.0);
}

}  // namespace
}  // namespace ddpg
