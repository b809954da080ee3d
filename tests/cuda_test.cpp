// The CUDA path (scripts/gpu_check.sh runs these on the GPU machine; elsewhere they skip).
#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include "ddpg/batched_ddpg.h"
#include "ddpg/ddpg.h"
#include "ddpg/seeding.h"
#include "agents.h"

namespace ddpg {
namespace {

#define REQUIRE_CUDA() \
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device (the GPU machine runs these)";

void fill_rows(BatchedDDPG& b, std::int64_t k, std::uint64_t seed) {
  torch::manual_seed(seed);
  const std::int64_t n = 256;
  const auto rows = torch::cat({torch::randn({n, 3}), torch::rand({n, 1}) * 2 - 1, -torch::rand({n, 1}) * 10,
                                torch::randn({n, 3}), (torch::rand({n, 1}) < 0.1).to(torch::kFloat32)},
                               1).contiguous();
  std::copy_n(rows.data_ptr<float>(), rows.numel(), b.minibatch_rows(k));
}

// The captured graph replays what the update does when it runs as it is: the same kernels.
TEST(Cuda, TheGraphedUpdateIsTheEagerUpdate) {
  REQUIRE_CUDA();
  const std::vector<Config> configs = {test::reference_config(1), test::reference_config(2)};
  BatchedDDPG graphed(configs, 3, 1, torch::kCUDA), eager(configs, 3, 1, torch::kCUDA, /*cuda_graphs=*/false);
  for (int u = 0; u < 12; ++u) {
    for (int k = 0; k < 2; ++k) {
      fill_rows(graphed, k, static_cast<std::uint64_t>(100 * u + k));
      fill_rows(eager, k, static_cast<std::uint64_t>(100 * u + k));
    }
    const std::vector<bool> on = {true, u % 3 != 0};
    graphed.update(on);
    eager.update(on);
  }
  EXPECT_TRUE(graphed.update_captured());
  EXPECT_FALSE(eager.update_captured());
  bool bitwise = true;
  for (int k = 0; k < 2; ++k) {
    auto a = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1), b = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1);
    graphed.copy_agent(k, *a);
    eager.copy_agent(k, *b);
    auto start = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1);
    for (std::size_t i = 0; i < 4; ++i) {
      bitwise = bitwise && torch::equal(test::nets(*a)[i], test::nets(*b)[i]);
      const double moved = (test::nets(*b)[i] - test::nets(*start)[i]).norm().item<double>();
      EXPECT_LE((test::nets(*a)[i] - test::nets(*b)[i]).norm().item<double>(), 2.5e-3 * moved + 72 * 0x1.0p-24 * test::nets(*b)[i].norm().item<double>())
          << "agent " << k << " network " << i;
    }
    EXPECT_EQ(graphed.take_update_stats(k).updates, eager.take_update_stats(k).updates);
  }
  std::cout << "graph replay and eager update " << (bitwise ? "agree bit for bit" : "differ by rounding") << "\n";
}

// On CUDA as on the CPU: an agent trains like DDPG's reference on the same minibatches
// (the whole-agent budget of cpu_engine_test.cpp, over 10 updates), and like itself beside others.
TEST(Cuda, AnAgentTrainsLikeTheCpuReferenceAndLikeItselfInAGroup) {
  REQUIRE_CUDA();
  const int updates = 10;
  auto reference = test::agent_of(test::reference_config(2), 3, 1);
  BatchedDDPG alone({test::reference_config(2)}, 3, 1, torch::kCUDA);
  BatchedDDPG group({test::reference_config(1), test::reference_config(2), test::reference_config(3)}, 3, 1, torch::kCUDA);
  const auto start = test::nets(*reference);
  for (int u = 0; u < updates; ++u) {
    fill_rows(alone, 0, static_cast<std::uint64_t>(u));
    for (int k = 0; k < 3; ++k) fill_rows(group, k, static_cast<std::uint64_t>(k == 1 ? u : 1000 + u));
    torch::manual_seed(static_cast<std::uint64_t>(u));
    const std::int64_t n = 256;
    const Batch b{torch::randn({n, 3}), torch::rand({n, 1}) * 2 - 1, -torch::rand({n, 1}) * 10, torch::randn({n, 3}),
                  (torch::rand({n, 1}) < 0.1).to(torch::kFloat32)};
    reference->update(b);
    alone.update({true});
    group.update({true, true, true});
  }
  auto a = test::agent_of(test::reference_config(2), 3, 1), g = test::agent_of(test::reference_config(2), 3, 1);
  alone.copy_agent(0, *a);
  group.copy_agent(1, *g);
  const auto ref = test::nets(*reference), mine = test::nets(*a), in_group = test::nets(*g);
  for (std::size_t i = 0; i < 4; ++i) {
    const double moved = (ref[i] - start[i]).norm().item<double>();
    const double budget = 2.5e-3 * moved + 6 * updates * 0x1.0p-24 * ref[i].norm().item<double>();
    EXPECT_LE((mine[i] - ref[i]).norm().item<double>(), budget) << "network " << i << " against the CPU reference";
    EXPECT_LE((in_group[i] - mine[i]).norm().item<double>(), budget) << "network " << i << " in a group";
  }
}

TEST(Cuda, ASingleCudaRunAndItsEvalAgree) {
  REQUIRE_CUDA();
  // DDPG's reference update on CUDA (engine = "reference") still works, eagerly.
  Config c = test::reference_config(3);
  c.device = "cuda";
  DDPG agent(c, 3, 1, torch::kCUDA);
  EXPECT_FALSE(agent.uses_cpu_engine());
  torch::manual_seed(0);
  const Batch b{torch::randn({256, 3}).cuda(), torch::rand({256, 1}).cuda(), torch::randn({256, 1}).cuda(),
                torch::randn({256, 3}).cuda(), torch::zeros({256, 1}).cuda()};
  agent.update(b);
  EXPECT_EQ(agent.take_update_stats().updates, 1);
  float obs[3] = {0.1f, 0.2f, 0.3f}, a = 0;
  agent.act(obs, &a);
  EXPECT_TRUE(std::isfinite(a));
}

}  // namespace
}  // namespace ddpg
