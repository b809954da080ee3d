#pragma once
// test_actor = batched: the due noise-free tests of a group's runs, acting through the group's actor
// together (one act for every run still testing, on CUDA one replay of the acting graph) instead of one
// exported TorchScript policy per run. Each run's test still runs its own rollout() on its own test env.
#include <vector>

#include "agents.h"
#include "run.h"

namespace ddpg {

// Whether a group's tests act through its actor: test_actor = batched, or auto on CUDA.
bool tests_act_batched(const Config& config, const std::string& device);

// The tests of `due` (each run's whole test, all its episodes), one thread a run, their steps' mu
// computed together; returns when every test is done, rethrowing the first failure.
void run_tests_together(const std::vector<Run*>& due, Agents& agents, const TrainObserver& observer);

}  // namespace ddpg
