// Study statistics against values worked out by hand (or from published tables).
#include <gtest/gtest.h>

#include <cmath>

#include "ddpg/base/errors.h"
#include "ddpg/base/statistics.h"

namespace ddpg {
namespace {

TEST(Statistics, SummaryUsesPopulationStd) {
  const Summary s = summarize({1.0, 2.0, 3.0, 4.0});
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));
  EXPECT_EQ(s.min, 1.0);
  EXPECT_EQ(s.max, 4.0);
  EXPECT_EQ(summarize({}).mean, 0.0);
}

TEST(Statistics, QuantileInterpolatesLikeNumpy) {
  // Sorted {1, 2, 4, 8}: position q*(n-1). q=0.25 -> 1 + 0.75*(2-1) = 1.75; q=0.5 -> 3; q=0.75 -> 4 + 0.25*(8-4) = 5.
  const std::vector<double> v = {8, 1, 4, 2};
  EXPECT_DOUBLE_EQ(quantile(v, 0.0), 1);
  EXPECT_DOUBLE_EQ(quantile(v, 0.25), 1.75);
  EXPECT_DOUBLE_EQ(quantile(v, 0.5), 3);
  EXPECT_DOUBLE_EQ(quantile(v, 0.75), 5);
  EXPECT_DOUBLE_EQ(quantile(v, 1.0), 8);
  EXPECT_DOUBLE_EQ(median({5, 1, 3}), 3);
  // "never" (+inf) sorts last and does not poison the median of the rest.
  EXPECT_DOUBLE_EQ(median({10, kNever, 30}), 30);
  EXPECT_EQ(median({10, kNever, kNever}), kNever);
  EXPECT_THROW(quantile({}, 0.5), Error);
}

TEST(Statistics, InterquartileMeanTrimsAQuarterFromEachEnd) {
  // n = 8: drop 2 from each end of 1..8 -> mean(3, 4, 5, 6) = 4.5, whatever the outliers.
  EXPECT_DOUBLE_EQ(interquartile_mean({1, 2, 3, 4, 5, 6, 7, 8}), 4.5);
  EXPECT_DOUBLE_EQ(interquartile_mean({-1000, 2, 3, 4, 5, 6, 7, 1000}), 4.5);
  // n = 10: floor(10/4) = 2 from each end -> mean(1, 2, 3, 5, 6, 7) = 4.
  EXPECT_DOUBLE_EQ(interquartile_mean({0, 0, 1, 2, 3, 5, 6, 7, 100, 100}), 4);
  // n < 4 trims nothing.
  EXPECT_DOUBLE_EQ(interquartile_mean({1, 2, 6}), 3);
}

TEST(Statistics, BootstrapPercentileIntervalOfTheMean) {
  // Resampling {0, 1, 2} three times gives a mean of s/3 with P(sum = s) =
  // 1, 3, 6, 7, 6, 3, 1 (/27). So P(mean = 0) = 3.7% and P(mean <= 1/3) = 14.8%:
  // the 10% quantile is 1/3; P(mean <= 4/3) = 74%, P(mean <= 5/3) = 96.3%: the 90% quantile is 5/3.
  const Interval ci80 = bootstrap_ci({0, 1, 2}, mean, 0.80, 20000, 7);
  EXPECT_NEAR(ci80.low, 1.0 / 3, 1e-12);
  EXPECT_NEAR(ci80.high, 5.0 / 3, 1e-12);
  // 95%: the 2.5% quantile is 0 (3.7% of resamples), the 97.5% is 2.
  const Interval ci95 = bootstrap_ci({0, 1, 2}, mean, 0.95, 20000, 7);
  EXPECT_NEAR(ci95.low, 0, 1e-12);
  EXPECT_NEAR(ci95.high, 2, 1e-12);
  // Constant data: no spread at all. And the same seed gives the same interval.
  const Interval flat = bootstrap_ci({-3, -3, -3, -3}, interquartile_mean);
  EXPECT_EQ(flat.low, -3);
  EXPECT_EQ(flat.high, -3);
  const std::vector<double> v = {-150, -170, -400, -120, -160};
  EXPECT_EQ(bootstrap_ci(v, mean).low, bootstrap_ci(v, mean).low);
  EXPECT_LE(bootstrap_ci(v, mean).low, mean(v));
  EXPECT_GE(bootstrap_ci(v, mean).high, mean(v));
}

TEST(Statistics, WilsonIntervalMatchesPublishedTables) {
  // 0/10: [0, 0.2775]; 7/10: [0.3968, 0.8922]; 5/10: symmetric about 0.5.
  EXPECT_NEAR(wilson_interval(0, 10).low, 0, 1e-12);
  EXPECT_NEAR(wilson_interval(0, 10).high, 0.277533, 1e-6);
  EXPECT_NEAR(wilson_interval(7, 10).low, 0.396778, 1e-6);
  EXPECT_NEAR(wilson_interval(7, 10).high, 0.892209, 1e-6);
  EXPECT_NEAR(wilson_interval(5, 10).low + wilson_interval(5, 10).high, 1, 1e-12);
  EXPECT_NEAR(wilson_interval(10, 10).high, 1, 1e-12);
  EXPECT_THROW(wilson_interval(0, 0), Error);
}

TEST(Statistics, ProbabilityOfImprovementCountsTiesAsHalf) {
  // {1,2,3} vs {2,2}: of 6 pairs, 2 wins (3 > 2 twice) and 2 ties: (2 + 1) / 6 = 0.5.
  EXPECT_DOUBLE_EQ(probability_of_improvement({1, 2, 3}, {2, 2}), 0.5);
  // {3,4} vs {1,2,3}: 3 beats 1,2 and ties 3 (2.5); 4 beats all (3): 5.5 / 6.
  EXPECT_DOUBLE_EQ(probability_of_improvement({3, 4}, {1, 2, 3}), 5.5 / 6);
  EXPECT_DOUBLE_EQ(probability_of_improvement({1, 2, 3}, {3, 4}), 0.5 / 6);
  // Complete separation: every resample gives 1, so does the interval.
  const Interval ci = probability_of_improvement_ci({10, 11, 12}, {1, 2});
  EXPECT_EQ(ci.low, 1);
  EXPECT_EQ(ci.high, 1);
  const Interval mixed = probability_of_improvement_ci({1, 5, 9}, {2, 6, 8});
  EXPECT_LT(mixed.low, probability_of_improvement({1, 5, 9}, {2, 6, 8}));
  EXPECT_GT(mixed.high, probability_of_improvement({1, 5, 9}, {2, 6, 8}));
}

TEST(Statistics, SlumpsFollowTheRuleAsWritten) {
  const SlumpRule rule{-300, 100};  // reached -300, then below -400
  auto series = [](std::vector<double> means) {
    std::vector<TestPoint> points;
    for (std::size_t i = 0; i < means.size(); ++i) points.push_back({5.0 * (i + 1), means[i]});
    return points;
  };
  // Never at the level: falling further is no slump.
  Slumps s = find_slumps(series({-900, -700, -1200}), rule);
  EXPECT_FALSE(s.reached);
  EXPECT_EQ(s.count, 0);
  // Below -400 before reaching -300 does not count; after it does, once until back at -300.
  s = find_slumps(series({-900, -250, -390, -401, -800, -350, -299, -500, -280}), rule);
  EXPECT_TRUE(s.reached);
  EXPECT_EQ(s.count, 2);
  ASSERT_EQ(s.recoveries.size(), 2u);
  EXPECT_EQ(s.recoveries[0], 35 - 20);  // began at episode 20 (-401), back at the level at 35 (-299)
  EXPECT_EQ(s.recoveries[1], 45 - 40);
  EXPECT_FALSE(s.ends_in_slump);
  // -400 exactly is not below the mark; -300 exactly is the level. A slump still open at the end.
  s = find_slumps(series({-300, -400, -410, -350}), rule);
  EXPECT_EQ(s.count, 1);
  EXPECT_TRUE(s.recoveries.empty());
  EXPECT_TRUE(s.ends_in_slump);
  // MountainCar's rule: reached the goal in every test episode, then in none.
  s = find_slumps(series({-0.5, 93, 45, -0.2, 93.4}), SlumpRule{90, 90});
  EXPECT_EQ(s.count, 1);
  EXPECT_EQ(s.recoveries, std::vector<double>{5});
}

}  // namespace
}  // namespace ddpg

// The sign-flip test by hand: d = (1, 2, 3, 4) sums to 10, and of the 16 sign patterns only all-plus and
// all-minus reach |sum| 10: p = 2/16. d = (3, 1, 1): |sum| >= 5 for +++ and --- only, 2 of 8.
TEST(PairedStatistics, SignFlipPValuesCountedByHand) {
  const auto r = ddpg::paired_difference({1, 2, 3, 4}, {0, 0, 0, 0});
  EXPECT_TRUE(r.exact);
  EXPECT_EQ(r.pairs, 4u);
  EXPECT_DOUBLE_EQ(r.mean, 2.5);
  EXPECT_DOUBLE_EQ(r.median, 2.5);
  EXPECT_DOUBLE_EQ(r.p, 0.125);
  EXPECT_DOUBLE_EQ(ddpg::paired_difference({4, 2, 2}, {1, 1, 1}).p, 0.25);
  // No difference on average: every pattern reaches |sum| = 0.
  EXPECT_DOUBLE_EQ(ddpg::paired_difference({1, 0}, {0, 1}).p, 1.0);
  // The interval is over the differences: a constant shift has a point interval.
  const auto shift = ddpg::paired_difference({5, 6, 7, 8, 9}, {3, 4, 5, 6, 7});
  EXPECT_DOUBLE_EQ(shift.mean_ci.low, 2.0);
  EXPECT_DOUBLE_EQ(shift.mean_ci.high, 2.0);
  EXPECT_DOUBLE_EQ(shift.p, 2.0 / 32);
}

// Pairing is what the test is for: a seed effect far larger than the arm effect hides the arm effect
// from an unpaired test, not from the paired one.
TEST(PairedStatistics, PairingRemovesTheSeedEffect) {
  std::vector<double> a, b;
  for (int s = 0; s < 12; ++s) {
    const double seed_effect = 100.0 * ((s * 7) % 12);
    a.push_back(seed_effect + 1.0 + 0.1 * (s % 3));
    b.push_back(seed_effect);
  }
  EXPECT_DOUBLE_EQ(ddpg::paired_difference(a, b).p, 2.0 / 4096);  // every d > 0
  EXPECT_GT(ddpg::permutation_p(a, b, 5000, 1), 0.9);
}

// Past kExactSignFlipPairs the p-value is Monte Carlo: close to the exact count, done here by brute force.
TEST(PairedStatistics, MonteCarloSignFlipAgreesWithTheExactCount) {
  std::vector<double> a, b(21, 0.0);
  for (int i = 0; i < 21; ++i) a.push_back(((i * 37) % 11) - 3.0);
  double sum = 0;
  for (double v : a) sum += v;
  long long hits = 0;
  for (std::uint64_t signs = 0; signs < (std::uint64_t{1} << 21); ++signs) {
    double s = 0;
    for (int i = 0; i < 21; ++i) s += (signs >> i & 1) ? -a[i] : a[i];
    hits += std::fabs(s) >= std::fabs(sum) - 1e-9;
  }
  const double exact = static_cast<double>(hits) / (1 << 21);
  const auto r = ddpg::paired_difference(a, b, 0.95, 40000, 3);
  EXPECT_FALSE(r.exact);
  EXPECT_NEAR(r.p, exact, 0.01);
  EXPECT_THROW(ddpg::paired_difference({1, 2}, {1}), ddpg::Error);
}

// Of the C(6, 3) = 20 relabellings of (0, 0, 0) against (10, 10, 10), two reach |difference| 10.
TEST(PairedStatistics, PermutationPOfSeparatedSamples) {
  EXPECT_NEAR(ddpg::permutation_p({0, 0, 0}, {10, 10, 10}, 40000, 5), 0.1, 0.006);
  EXPECT_DOUBLE_EQ(ddpg::permutation_p({1, 2}, {2, 1}, 100, 5), 1.0);
}

// Holm by hand: sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> running max.
TEST(PairedStatistics, HolmStepDownByHand) {
  const auto adj = ddpg::holm_adjusted({0.01, 0.04, 0.03, 0.005});
  ASSERT_EQ(adj.size(), 4u);
  EXPECT_DOUBLE_EQ(adj[0], 0.03);
  EXPECT_DOUBLE_EQ(adj[1], 0.06);
  EXPECT_DOUBLE_EQ(adj[2], 0.06);
  EXPECT_DOUBLE_EQ(adj[3], 0.02);
  EXPECT_DOUBLE_EQ(ddpg::holm_adjusted({0.6, 0.9})[1], 1.0);  // capped at 1
  EXPECT_TRUE(ddpg::holm_adjusted({}).empty());
}

namespace ddpg {
namespace {

// The relative rule by hand: best so far -150, then -280 is more than 100 below it (a slump), -190 is
// within 50 of -150 (recovered, 20 episodes later); -330 after a best of -140 begins the second, never
// recovered.
TEST(SlumpRules, RelativeToTheRunsOwnBest) {
  const std::vector<TestPoint> points = {{10, -400}, {20, -150}, {30, -280}, {40, -240}, {50, -190},
                                         {60, -140}, {70, -330}};
  const Slumps s = find_relative_slumps(points, 100);
  EXPECT_TRUE(s.reached);
  EXPECT_EQ(s.count, 2);
  ASSERT_EQ(s.recoveries.size(), 1u);
  EXPECT_DOUBLE_EQ(s.recoveries[0], 20);
  EXPECT_TRUE(s.ends_in_slump);
  // A run that only improves never slumps, however low it starts.
  EXPECT_EQ(find_relative_slumps({{1, -1500}, {2, -900}, {3, -200}}, 100).count, 0);
  EXPECT_FALSE(find_relative_slumps({}, 100).reached);
}

TEST(SlumpRules, MovingMeanOfTrainingReturns) {
  const auto p = moving_mean_points({1, 2, 3, 4, 5}, 3);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_DOUBLE_EQ(p[0].episodes, 3);
  EXPECT_DOUBLE_EQ(p[0].mean, 2);
  EXPECT_DOUBLE_EQ(p[2].episodes, 5);
  EXPECT_DOUBLE_EQ(p[2].mean, 4);
  EXPECT_TRUE(moving_mean_points({1, 2}, 3).empty());
  EXPECT_THROW(moving_mean_points({1}, 0), Error);
}

}  // namespace
}  // namespace ddpg
