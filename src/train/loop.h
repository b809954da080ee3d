#pragma once
// Algorithm 1's loop over the runs of one training process (trainer.cpp), for a single run
// (trainer.h's train, resume) and a batched group (group.h's train_group).
#include <memory>
#include <string>
#include <vector>

#include "agents.h"
#include "ddpg/base/checkpoint_files.h"
#include "run.h"

namespace ddpg {

// Trains every run not marked `done` (finished with its final files) to its end, or until the stop
// signal, after which each unfinished run has a checkpoint. Results in the runs' order.
std::vector<TrainResult> run_group(std::vector<std::unique_ptr<Run>>& runs, Agents& agents, const std::string& device,
                                   const std::vector<bool>& done, const TrainOptions& options);
// The observer's warning for each checkpoint the search skipped as unreadable.
void warn_skipped(const TrainObserver& observer, int run, const CheckpointSearch& found);

}  // namespace ddpg
