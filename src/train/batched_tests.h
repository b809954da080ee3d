#pragma once
// test_actor = batched: the due noise-free tests of a group's runs, acting through the group's actor
// together (one act for every episode still playing, on CUDA one replay of the acting graph) instead of
// one exported TorchScript policy per run. The runs' tests go step by step side by side, several episodes
// of each at once (each on a test env of its own): each step, one act for all of them, then every playing
// episode's env steps on the group's workers (the same pool as its training envs), then each test
// records its ended episodes in their order.
#include <vector>

#include "agents.h"
#include "run.h"
#include "worker_pool.h"

namespace ddpg {

// Whether a group's tests act through its actor: test_actor = batched, or auto on CUDA.
bool tests_act_batched(const Config& config, const std::string& device);

// The tests of `due` (each run's whole test, all its episodes), their steps' mu computed together;
// returns when every test is done, rethrowing the first failure.
void run_tests_together(const std::vector<Run*>& due, Agents& agents, const TrainObserver& observer, WorkerPool& pool);

}  // namespace ddpg
