// The CUDA path (scripts/gpu_check.sh runs these on the GPU machine; elsewhere they skip).

#include <cmath>

#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/cuda_graph.h"
#include "ddpg/agent/reference_update.h"
#include "ddpg/envs/registry.h"
#include "ddpg/policy/policy.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/train/run_directory.h"
#include "ddpg/base/run_files.h"
#include "ddpg/base/seeding.h"
#include "ddpg/train/group.h"
#include "ddpg/train/trainer.h"
#include "agents.h"
#include "test_util.h"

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
  std::copy_n(rows.data_ptr<float>(), rows.numel(), b.minibatch(k));
}

// The fused optimizer kernels (fused_optimizer) against the ATen form they replace: masked Adam, with
// and without weight decay, for agents that step and agents that do not, bit for bit; the soft update
// within a float's rounding of torch.lerp (the compiler may fuse its multiply-add either way).
TEST(Cuda, TheFusedOptimizerKernelsComputeTheAtenForm) {
  REQUIRE_CUDA();
  if (!fused_kernels_built()) GTEST_SKIP() << "this CUDA build has no CUDA compiler's kernels";
  const auto f = torch::TensorOptions().device(torch::kCUDA);
  const std::int64_t agents = 5, per_agent = 1000;
  const auto agent_of = torch::arange(agents, f.dtype(torch::kInt64)).repeat_interleave(per_agent);
  const auto update = torch::tensor({true, false, true, true, false}, torch::kBool).to(torch::kCUDA);
  const auto lr = torch::tensor({1e-3, 3e-4, 1e-4, 2e-3, 1e-3}, torch::kFloat64).to(torch::kCUDA);
  for (const double wd : {0.0, 1e-2}) {
    torch::manual_seed(7);
    auto p = torch::randn({agents * per_agent}, f), grad = torch::randn_like(p), m = torch::randn_like(p) * 0.1,
         v = torch::rand_like(p) * 0.01;
    auto step = torch::tensor({0.0, 4.0, 17.0, 1.0, 0.0}, torch::kFloat64).to(torch::kCUDA);
    auto p2 = p.clone(), m2 = m.clone(), v2 = v.clone(), step2 = step.clone();
    const auto options = torch::optim::AdamOptions().weight_decay(wd);
    for (int i = 0; i < 3; ++i) {
      masked_adam(p, grad, m, v, step, update, agent_of, lr, options, /*fused=*/false);
      masked_adam(p2, grad, m2, v2, step2, update, agent_of, lr, options, /*fused=*/true);
    }
    EXPECT_TRUE(torch::equal(step, step2));
    EXPECT_TRUE(torch::equal(p, p2)) << "weight decay " << wd << ": up to " << (p - p2).abs().max().item<double>();
    EXPECT_TRUE(torch::equal(m, m2));
    EXPECT_TRUE(torch::equal(v, v2));
  }
  // The soft update, through two agents' networks (one stepping its actor, one not).
  Config c = test::reference_config(1, false);
  std::vector<Config> configs = {c, test::reference_config(2, false)};
  configs[1].tau = 0.3;
  std::vector<Config> aten = configs;
  for (auto& x : aten) x.fused_optimizer = false;
  auto fused_ptr = test::batched(configs, 3, 1, torch::kCUDA), aten_ptr = test::batched(aten, 3, 1, torch::kCUDA);
  for (int u = 0; u < 6; ++u) {
    for (int k = 0; k < 2; ++k) {
      fill_rows(*fused_ptr, k, static_cast<std::uint64_t>(10 * u + k));
      fill_rows(*aten_ptr, k, static_cast<std::uint64_t>(10 * u + k));
    }
    fused_ptr->update({true, u % 2 == 0}, {true, u % 2 == 0});
    aten_ptr->update({true, u % 2 == 0}, {true, u % 2 == 0});
  }
  for (int k = 0; k < 2; ++k) {
    auto a = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1), b = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1);
    fused_ptr->copy_agent(k, *a);
    aten_ptr->copy_agent(k, *b);
    for (std::size_t i = 0; i < 4; ++i)
      EXPECT_LE((test::nets(*a)[i] - test::nets(*b)[i]).abs().max().item<double>(),
                4 * 0x1.0p-24 * test::nets(*b)[i].abs().max().item<double>())
          << "agent " << k << " network " << i;
  }
}

// The captured graph replays what the update does when it runs as it is: the same kernels.
TEST(Cuda, TheGraphedUpdateIsTheEagerUpdate) {
  REQUIRE_CUDA();
  for (const bool bn : {false, true}) {
  SCOPED_TRACE(bn ? "batch norm" : "no batch norm");
  const std::vector<Config> configs = {test::reference_config(1, bn), test::reference_config(2, bn)};
  std::vector<Config> eager_configs = configs;
  for (auto& c : eager_configs) c.cuda_graphs = false;
  std::vector<std::string> warnings;
  GraphOptions g;
  g.warn = [&](const std::string& m) { warnings.push_back(m); };
  auto graphed_ptr = test::batched(configs, 3, 1, torch::kCUDA, g), eager_ptr = test::batched(eager_configs, 3, 1, torch::kCUDA);
  BatchedDDPG &graphed = *graphed_ptr, &eager = *eager_ptr;
  for (int u = 0; u < 12; ++u) {
    for (int k = 0; k < 2; ++k) {
      fill_rows(graphed, k, static_cast<std::uint64_t>(100 * u + k));
      fill_rows(eager, k, static_cast<std::uint64_t>(100 * u + k));
    }
    const std::vector<bool> on = {true, u % 3 != 0};
    graphed.update(on);
    eager.update(on);
  }
  EXPECT_TRUE(graphed.update_captured()) << graphed.graph_status();
  EXPECT_TRUE(warnings.empty()) << warnings.front();
  EXPECT_FALSE(eager.update_captured());
  EXPECT_NE(eager.graph_status().find("run as it is"), std::string::npos) << eager.graph_status();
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
  std::cout << "graph replay and eager update" << (bn ? " (batch norm) " : " ")
            << (bitwise ? "agree bit for bit" : "differ by rounding") << "\n";
  }
}

// On CUDA as on the CPU: an agent trains like DDPG's reference on the same minibatches
// (the whole-agent budget of cpu_engine_test.cpp, over 10 updates), and like itself beside others.
TEST(Cuda, AnAgentTrainsLikeTheCpuReferenceAndLikeItselfInAGroup) {
  REQUIRE_CUDA();
  for (const bool bn : {false, true}) {
  SCOPED_TRACE(bn ? "batch norm" : "no batch norm");
  const auto config = [bn](std::uint64_t seed) { return test::reference_config(seed, bn); };
  const int updates = 10;
  auto reference = test::agent_of(config(2), 3, 1);
  ReferenceUpdate reference_update(*reference);
  auto alone_ptr = test::batched({config(2)}, 3, 1, torch::kCUDA);
  auto group_ptr =
      test::batched({config(1), config(2), config(3)}, 3, 1, torch::kCUDA);
  BatchedDDPG &alone = *alone_ptr, &group = *group_ptr;
  const auto start = test::nets(*reference);
  for (int u = 0; u < updates; ++u) {
    fill_rows(alone, 0, static_cast<std::uint64_t>(u));
    for (int k = 0; k < 3; ++k) fill_rows(group, k, static_cast<std::uint64_t>(k == 1 ? u : 1000 + u));
    torch::manual_seed(static_cast<std::uint64_t>(u));
    const std::int64_t n = 256;
    const Batch b{torch::randn({n, 3}), torch::rand({n, 1}) * 2 - 1, -torch::rand({n, 1}) * 10, torch::randn({n, 3}),
                  (torch::rand({n, 1}) < 0.1).to(torch::kFloat32)};
    reference_update.update(b);
    alone.update({true});
    group.update({true, true, true});
  }
  auto a = test::agent_of(config(2), 3, 1), g = test::agent_of(config(2), 3, 1);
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
}

// A real CUDA capture that fails (the work waits for the host, which a graph cannot record) ends
// the capture, warns once, and leaves the stream usable: later work, and the fallback, run.
TEST(Cuda, AFailedCaptureEndsTheCaptureAndFallsBack) {
  REQUIRE_CUDA();
  auto x = torch::zeros({4}, torch::kCUDA);
  double seen = 0;
  std::vector<std::string> warnings;
  GraphedCall call([&] { x.add_(1); seen = x.sum().item<double>(); }, [&] { return std::vector<torch::Tensor>{x}; },
                   cuda_graph_api(torch::kCUDA), [&](const std::string& m) { warnings.push_back(m); }, 1);
  for (int i = 0; i < 4; ++i) call();
  EXPECT_FALSE(call.captured());
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("CUDA graphs off, the capture failed: "), std::string::npos) << warnings[0];
  EXPECT_EQ(seen, 16.0);  // four calls, each adding 1 to 4 values: the failed capture's call counted once
  EXPECT_EQ(x.sum().item<double>(), 16.0);
  auto y = torch::ones({8}, torch::kCUDA) * 2;  // the device still works after the failed capture
  EXPECT_EQ(y.sum().item<double>(), 16.0);
}

// A single run on CUDA trains through the trainer (a batched group of one, its update and acting
// CUDA graphs), and its exported actor.pt, run by `ddpg eval`'s code on the CPU from the run's
// seed, repeats the run's final test episodes exactly: same starts, same arithmetic.
// test_actor = exported: the run's test episodes are actor.pt's, bit for bit; batched (auto's choice on
// CUDA): the group's actor on the GPU plays the same episodes up to float rounding, which a swing-up
// can amplify (2026-12-22, H100: 0.6% at most over 1,000 Pendulum test episodes).
TEST(Cuda, ASingleCudaRunAndItsEvalAgree) {
  REQUIRE_CUDA();
  for (const std::string actor : {"exported", "batched"}) {
    Config c = test::reference_config(3);
    c.engine = "auto";
    c.device = "cuda";
    c.episodes = 4;
    c.test_episodes = 3;
    c.test_every = 0;
    c.test_actor = actor;
    const std::string dir = test::temp_dir("cuda_single_run_" + actor) + "/run";
    std::vector<std::string> warnings;
    TrainOptions options;
    options.observer.on_warning = [&](int, const std::string& m) { warnings.push_back(m); };
    const TrainResult r = train(c, dir, options);
    EXPECT_TRUE(warnings.empty()) << warnings.front();
    ASSERT_EQ(r.episodes, 4);
    const RunSummary summary = read_run_summary(dir);
    ASSERT_EQ(summary.final_test_returns.size(), 3u);
    Policy policy = Policy::load(dir + "/actor.pt");
    auto env = make_env(c.env);
    for (int i = 0; i < 3; ++i) {
      const ActionFn act = [&](const float* s, double* a) {
        const auto out = policy.act(std::vector<float>(s, s + env->observation_size()));
        std::copy(out.begin(), out.end(), a);
      };
      const EpisodeResult e = rollout(*env, test_episode_seed(c.seed, i), act);
      const double trained = summary.final_test_returns[static_cast<std::size_t>(i)];
      if (actor == "exported") EXPECT_EQ(e.total_reward, trained) << "test episode " << i;
      else EXPECT_NEAR(e.total_reward, trained, 0.01 * std::abs(e.total_reward)) << "test episode " << i;
      EXPECT_EQ(e.length, 200);
    }
    EXPECT_NEAR(r.final_test_mean, summary.final_test_mean, 0);
  }
}

// A CUDA group stopped after its checkpoints resumes (its runs' agents pass through a CPU agent while
// the checkpoint is read to CUDA: on 2026-12-21 that refused every resume) and trains on as it
// would have without the stop.
TEST(Cuda, AGroupResumesFromItsCheckpointsAndTrainsOnAsWithoutTheStop) {
  REQUIRE_CUDA();
  const std::string root = test::temp_dir("cuda_group_resume");
  auto group = [&](const std::string& name, int episodes) {
    std::vector<GroupRun> runs;
    for (std::uint64_t seed : {1, 2}) {
      Config c = test::reference_config(seed);
      c.engine = "auto";
      c.device = "cuda";
      c.episodes = episodes;
      c.test_every = 1;
      c.test_episodes = 2;
      c.checkpoint_every = 1;
      runs.push_back({c, root + "/" + name + "/seed" + std::to_string(seed)});
    }
    return runs;
  };
  train_group(group("stopped", 2), {});
  const auto resumed = train_group(group("stopped", 3), {});
  train_group(group("straight", 3), {});
  for (std::size_t k = 0; k < resumed.size(); ++k) {
    EXPECT_EQ(resumed[k].episodes, 3);
    const std::string seed = "/seed" + std::to_string(k + 1);
    EXPECT_EQ(read_text_file(root + "/stopped" + seed + "/eval.csv"),
              read_text_file(root + "/straight" + seed + "/eval.csv"))
        << "seed " << k + 1;
  }
}

// Two groups at once in one process (train_groups), each on its own thread and stream, train what each
// trains alone on the card: the same kernels on the same inputs, only side by side.
TEST(Cuda, GroupsAtOnceTrainAsEachAlone) {
  REQUIRE_CUDA();
  const std::string root = test::temp_dir("cuda_groups_at_once");
  auto group = [&](const std::string& name, std::uint64_t first, const std::string& env) {
    std::vector<GroupRun> runs;
    for (std::uint64_t seed : {first, first + 1}) {
      Config c = test::reference_config(seed);
      c.engine = "auto";
      c.device = "cuda";
      c.env = env;
      c.episodes = 3;
      c.test_every = 1;
      c.test_episodes = 2;
      c.checkpoint_every = 2;
      runs.push_back({c, root + "/" + name + "/seed" + std::to_string(seed)});
    }
    return runs;
  };
  const auto outcomes = train_groups({group("together", 1, "Pendulum-v1"), group("together", 5, "MountainCarContinuous-v0")},
                                     [](std::size_t) { return TrainOptions{}; });
  for (const auto& o : outcomes) ASSERT_EQ(o.error, "");
  train_group(group("alone", 1, "Pendulum-v1"), {});
  train_group(group("alone", 5, "MountainCarContinuous-v0"), {});
  for (std::uint64_t seed : {1, 2, 5, 6}) {
    const std::string s = "/seed" + std::to_string(seed);
    EXPECT_EQ(read_text_file(root + "/together" + s + "/eval.csv"), read_text_file(root + "/alone" + s + "/eval.csv"))
        << "seed " << seed;
  }
}

// A batched test's acting on CUDA: act_rows replays a graph of its own ([K, rows, obs], captured after
// its warm-up calls) and gives each row what the same agents give it one row at a time on the CPU.
TEST(Cuda, ActingOnRowsReplaysItsOwnGraphAndActsAsEachRowAlone) {
  REQUIRE_CUDA();
  for (const bool bn : {false, true}) {
    SCOPED_TRACE(bn ? "batch norm" : "no batch norm");
    const std::vector<Config> cpu_configs = {test::reference_config(1, bn), test::reference_config(2, bn)};
    std::vector<Config> configs = cpu_configs;
    for (auto& c : configs) c.device = "cuda";
    std::vector<std::string> warnings;
    GraphOptions g;
    g.warn = [&](const std::string& m) { warnings.push_back(m); };
    auto gpu_ptr = test::batched(configs, 3, 1, torch::kCUDA, g), cpu_ptr = test::batched(cpu_configs, 3, 1, torch::kCPU);
    BatchedDDPG &gpu = *gpu_ptr, &cpu = *cpu_ptr;
    const int rows = 5;
    std::vector<float> many(2 * rows * 3), many_mu(2 * rows), one(2 * 3), one_mu(2);
    for (int call = 0; call < 6; ++call) {  // past the warm-up: the later calls replay the capture
      for (std::size_t i = 0; i < many.size(); ++i) many[i] = std::sin(0.3f * static_cast<float>(i + 7 * call));
      gpu.act_rows(many.data(), many_mu.data(), rows);
      for (int r = 0; r < rows; ++r) {
        for (int k = 0; k < 2; ++k) std::copy_n(many.data() + (k * rows + r) * 3, 3, one.data() + k * 3);
        cpu.act(one.data(), one_mu.data());
        for (int k = 0; k < 2; ++k)
          EXPECT_NEAR(many_mu[static_cast<std::size_t>(k * rows + r)], one_mu[static_cast<std::size_t>(k)], 1e-5)
              << "call " << call << " agent " << k << " row " << r;
      }
    }
    EXPECT_TRUE(warnings.empty()) << warnings.front();
    EXPECT_NE(gpu.graph_status().find("acting on 5 rows CUDA graphs: captured, checked, replayed"), std::string::npos)
        << gpu.graph_status();
  }
}

// DDPG's reference update (engine = "reference") still runs on CUDA, eagerly: from the same start
// and minibatch it changes the networks as the CPU reference does, up to float rounding.
TEST(Cuda, TheReferenceUpdateRunsEagerlyOnCuda) {
  REQUIRE_CUDA();
  Config c = test::reference_config(3);
  auto cpu = test::agent_of(c, 3, 1);
  c.device = "cuda";
  ReferenceUpdate cpu_update(*cpu);
  const auto state = initial_state(c, 3, 1, torch::kCUDA);  // the CPU agent's initial weights, moved
  ReferenceUpdate agent(*state);
  EXPECT_EQ(choose_update(c, torch::kCUDA).path, UpdatePath::kReference);  // engine = "reference"
  Config automatic = c;
  automatic.engine = "auto";
  EXPECT_EQ(choose_update(automatic, torch::kCUDA).path, UpdatePath::kBatched);  // a batch of one
  const auto start = test::nets(*state);
  for (std::size_t i = 0; i < 4; ++i) ASSERT_TRUE(torch::equal(start[i], test::nets(*cpu)[i]));
  torch::manual_seed(0);
  const Batch b{torch::randn({256, 3}), torch::rand({256, 1}), torch::randn({256, 1}), torch::randn({256, 3}),
                torch::zeros({256, 1})};
  cpu_update.update(b);
  agent.update(Batch{b.states.cuda(), b.actions.cuda(), b.rewards.cuda(), b.next_states.cuda(), b.terminals.cuda()});
  EXPECT_EQ(agent.take_update_stats(0).updates, 1);
  const auto ours = test::nets(*state), ref = test::nets(*cpu);
  for (std::size_t i = 0; i < 4; ++i) {
    const double moved = (ref[i] - start[i]).norm().item<double>();
    EXPECT_GT(moved, 0.0);
    EXPECT_LE((ours[i] - ref[i]).norm().item<double>(), 2.5e-3 * moved + 6 * 0x1.0p-24 * ref[i].norm().item<double>())
        << "network " << i;
  }
  float obs[3] = {0.1f, 0.2f, 0.3f}, a = 0, a_cpu = 0;
  agent.act(obs, &a);
  cpu_update.act(obs, &a_cpu);
  EXPECT_NEAR(a, a_cpu, 1e-4);
}

}  // namespace
}  // namespace ddpg
