// The study report's statistics (study_report.h) on hand-made records with known answers.
#include <gtest/gtest.h>

#include <cmath>

#include "ddpg/study/study.h"
#include "ddpg/study/study_report.h"

namespace ddpg::report {
namespace {

// A study of two Pendulum arms that differ in tau, 4 seeds each, and records whose final returns and
// test points the tests set.
struct Fixture {
  Study study = parse_study(R"(
name = "t"
seeds = [1, 2, 3, 4]
[set]
env = "Pendulum-v1"
[[sweep]]
tau = [0.05]
[success_threshold]
"Pendulum-v1" = -200
)",
                            "t.toml");
  std::vector<ArmRecords> records;
  Fixture() {
    records.resize(study.arms.size());
    for (std::size_t a = 0; a < study.arms.size(); ++a) records[a].arm = &study.arms[a];
    for (const auto& run : study.runs) {
      RunRecord r;
      r.run = &run;
      r.finished = true;
      records[static_cast<std::size_t>(run.arm)].runs.push_back(r);
    }
  }
  void finals(std::size_t arm, const std::vector<double>& values) {
    for (std::size_t i = 0; i < values.size(); ++i) records[arm].runs[i].final_return = values[i];
  }
};

TEST(StudyReport, ArmStatsOfKnownFinalReturns) {
  Fixture f;
  f.finals(0, {-100, -300, -200, -400});
  f.records[0].runs[3].finished = false;  // not counted
  f.records[0].runs[0].test_points = {{10, -350}, {20, -190}, {30, -150}};
  f.records[0].runs[1].test_points = {{10, -250}};
  const ArmStats s = arm_stats(f.records[0]);
  EXPECT_EQ(s.runs, 4u);
  EXPECT_EQ(s.finished, 3u);
  EXPECT_DOUBLE_EQ(s.summary.mean, -200);
  EXPECT_DOUBLE_EQ(s.median, -200);
  EXPECT_DOUBLE_EQ(s.iqm, -200);  // 3 values: floor(3/4) = 0 trimmed from each end
  EXPECT_LE(s.mean_ci.low, -200);
  EXPECT_GE(s.mean_ci.high, -200);
  // Pendulum's threshold -200: run 0 ends at -100 (a success) and first reached it after 20 episodes.
  EXPECT_EQ(s.successes, 2);  // -100 and -200
  EXPECT_EQ(s.never, 2);      // runs 1 and 2 never reached -200 in a test
  EXPECT_DOUBLE_EQ(first_success_episode(f.records[0].runs[0].test_points, -200), 20);
}

TEST(StudyReport, SlumpsFromKnownTestCurves) {
  Fixture f;
  // Run 0: reaches -300, falls below -400 (a slump), recovers 15 episodes later. Run 1: never reaches -300.
  // Run 2: reaches it and ends in a slump. Run 3: reaches it, never slumps.
  f.records[0].runs[0].test_points = {{5, -500}, {10, -250}, {15, -450}, {20, -350}, {30, -280}};
  f.records[0].runs[1].test_points = {{5, -600}, {10, -450}};
  f.records[0].runs[2].test_points = {{5, -290}, {10, -420}};
  f.records[0].runs[3].test_points = {{5, -290}, {10, -310}};
  const SlumpStats s = slump_stats(f.records[0], {-300, 100});
  EXPECT_EQ(s.finished, 4u);
  EXPECT_EQ(s.reached, 3);
  EXPECT_EQ(s.slumping, 2);
  EXPECT_EQ(s.slumps, 2);
  EXPECT_EQ(s.ending, 1);
  ASSERT_EQ(s.recoveries.size(), 1u);
  EXPECT_DOUBLE_EQ(s.recoveries[0], 15);  // from the slump's first point (15) to the first back at -300 (30)
}

TEST(StudyReport, TheGoalFromKnownTrainingReturns) {
  Fixture f;
  f.records[0].runs[0].training_returns = {-5, -3, 80, -1};  // first at the goal: episode 3
  f.records[0].runs[1].training_returns = {-5, -3};
  f.records[0].runs[2].training_returns = {90, 95};
  f.records[0].runs[3].finished = false;
  const GoalStats g = goal_stats(f.records[0], 0);
  EXPECT_EQ(g.finished, 3);
  EXPECT_EQ(g.reached, 2);
  ASSERT_EQ(g.first.size(), 3u);
  EXPECT_EQ(g.first[0], 3);
  EXPECT_TRUE(std::isinf(g.first[1]));
  EXPECT_EQ(g.first[2], 1);
  EXPECT_DOUBLE_EQ(g.share, 3.0 / 8.0);
}

TEST(StudyReport, ArmsThatDifferInOneKeyAreCompared) {
  Fixture f;
  ASSERT_EQ(f.study.arms.size(), 2u);
  f.finals(0, {1, 2, 3, 4});
  f.finals(1, {5, 6, 7, 8});
  const auto cmp = compare_arms(f.study, f.records);
  ASSERT_EQ(cmp.size(), 1u);
  EXPECT_EQ(cmp[0].key, "tau");
  EXPECT_DOUBLE_EQ(cmp[0].p, 0.0);  // every run of the base loses to every run of tau 0.05
  EXPECT_LE(cmp[0].ci.high, 0.0 + 1e-12);
}

}  // namespace
}  // namespace ddpg::report
