#pragma once
// Many runs as one batched group (`ddpg train --seeds` and `--group`, a study on a GPU): every run
// steps its own env in turn and one Update trains all their agents at once (BatchedDDPG, update.h).
// Each run is still the experiment of its own seed, with its own ordinary run directory,
// checkpoints included.
#include <cstdint>
#include <string>
#include <vector>

#include "ddpg/base/config.h"
#include "ddpg/base/group_file.h"
#include "ddpg/train/trainer.h"

namespace ddpg {

// Trains the runs (base/group_file.h) as one batched group on their device: a directory with a valid
// checkpoint resumes from it, a finished one is left alone, any other starts afresh. They must agree
// in everything the update shares (group_key()). Results in the runs' order.
std::vector<TrainResult> train_group(const std::vector<GroupRun>& runs, const TrainOptions& options);
// Refuses a batched group of `runs` runs of `config` (UsageError, one line naming both sides) when
// what it needs exceeds what this machine has: the memory of BatchedDDPG on the group's device
// (BatchedDDPG::device_bytes), the host memory of its `replay_transitions` replay slots in all and
// of each run's envs and buffers, and three open files per run. Called before anything is written.
void check_group_fits(const Config& config, std::int64_t runs, std::int64_t replay_transitions);
// The config keys that runs of one group must share (BatchedDDPG::shared_keys()) with their values,
// as one text.
std::string group_key(const Config& config);

}  // namespace ddpg
