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
