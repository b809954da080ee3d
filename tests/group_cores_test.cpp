// Groups that train at once share the host's cores by their env work (group.h, share_cores): the
// shares a six-task MuJoCo study gets, and the bounds every share keeps.
#include <gtest/gtest.h>

#include <cstdlib>
#include <numeric>
#include <vector>

#include "ddpg/base/group_file.h"
#include "ddpg/envs/registry.h"
#include "ddpg/train/group.h"

namespace ddpg {
namespace {

int sum(const std::vector<int>& v) { return std::accumulate(v.begin(), v.end(), 0); }

TEST(GroupCores, EqualWorkSharesEvenlyAndUsesEveryCore) {
  EXPECT_EQ(share_cores(16, {1.0, 1.0}), (std::vector<int>{8, 8}));
  EXPECT_EQ(share_cores(16, std::vector<double>(6, 1.0)), (std::vector<int>{3, 3, 3, 3, 2, 2}));
  EXPECT_EQ(share_cores(16, std::vector<double>(6, 0.0)), (std::vector<int>{3, 3, 3, 3, 2, 2}))
      << "no work measured (CPU groups): shared evenly";
}

TEST(GroupCores, AGroupOfCostlyPhysicsGetsMostCoresAndTheOthersKeepOne) {
  // Ten runs each of CleanRL's six tasks, an env step's seconds as measured on the H200 host's cores
  // (Humanoid-v4 about 1.1 ms; the others tens of microseconds): equal shares gave Humanoid's group 2.
  const std::vector<double> work = {10 * 50e-6, 10 * 30e-6, 10 * 40e-6, 10 * 10e-6, 10 * 1.1e-3, 10 * 50e-6};
  const std::vector<int> shares = share_cores(16, work);
  EXPECT_EQ(sum(shares), 16);
  EXPECT_EQ(shares[4], 10) << "Humanoid's group";
  for (std::size_t g : {0u, 1u, 2u, 3u, 5u}) EXPECT_GE(shares[g], 1) << g;
  EXPECT_LE(shares[0], 2);
}

TEST(GroupCores, MoreGroupsThanCoresGetOneEach) {
  EXPECT_EQ(share_cores(2, {5.0, 1.0, 1.0}), (std::vector<int>{1, 1, 1}));
  EXPECT_EQ(share_cores(3, {5.0, 1.0, 1.0}), (std::vector<int>{1, 1, 1}));
  EXPECT_EQ(share_cores(4, {5.0, 1.0, 1.0}), (std::vector<int>{2, 1, 1}));
}

TEST(GroupCores, CpuGroupsTakeNoShare) {
  // A CPU run works on its own `threads`; its group takes no share (0) and its env is not stepped to
  // weigh it: were it probed, ten Humanoid runs would take nearly every core beside one Pendulum run.
  if (!is_registered_env("Humanoid-v4")) GTEST_SKIP() << "a build without MuJoCo";
  std::vector<std::vector<GroupRun>> groups(2);
  Config c;
  c.device = "cpu";
  c.env = "Humanoid-v4";
  for (int k = 0; k < 10; ++k) groups[0].push_back({c, "unused"});
  c.env = "Pendulum-v1";
  groups[1].push_back({c, "unused"});
  EXPECT_EQ(host_core_shares(groups, 16), (std::vector<int>{0, 0}));
}

}  // namespace
}  // namespace ddpg
