#pragma once
// Many runs as one batched group (`ddpg train --seeds` and `--group`, a study on a GPU): every run
// steps its own env in turn and one Update trains all their agents at once (BatchedDDPG, update.h).
// Each run is still the experiment of its own seed, with its own ordinary run directory,
// checkpoints included.
#include <cstdint>
#include <functional>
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
// Several batched groups at once in one process (a study's groups on one GPU): each on a host thread
// of its own, with on CUDA a stream of its own (cuda_graph.h's OwnStream) so that the card runs their
// kernels side by side, and its share of the host's cores: `cores[g]`, host_core_shares's numbers (computed
// here when `cores` is empty), unless `options_of(g)` sets host_cores. Each group trains exactly as train_group
// trains it alone. A group's failure is its own: the others train on, and its outcome says why.
// `options_of(g)` gives group g its options (its observer); the stop signal reaches all of them.
struct GroupOutcome {
  std::vector<TrainResult> results;  // in the group's runs' order; empty when it failed
  std::string error;                 // why it failed, "" when it did not
  bool usage_error = false;          // refused as given (a UsageError), not failed while training
};
std::vector<GroupOutcome> train_groups(const std::vector<std::vector<GroupRun>>& groups,
                                       const std::function<TrainOptions(std::size_t group)>& options_of,
                                       std::vector<int> cores = {});
// The host's cores for groups that train at once (train_groups): in proportion to each group's env
// work, `work[g]` seconds an env step summed over its runs, each group at least one core and all
// together at most `cores` (one each where there are more groups than cores), the whole parts first and
// the cores left by largest remainder. Equal shares gave Humanoid-v4's ten envs 2 of 16 cores beside
// five cheap groups, the slowest of them (BENCHMARKS.md, "A whole study per lease").
std::vector<int> share_cores(int cores, const std::vector<double>& work);
// share_cores over this host's cores (or `cores`, where > 0), each group's work its runs' env step as
// measured here (a few hundred steps of a fresh env per task, probed once per process). A CPU group gets
// 0 and is not probed: there a run works on its own `threads`, not on a share.
std::vector<int> host_core_shares(const std::vector<std::vector<GroupRun>>& groups, int cores = 0);
// Refuses the batched groups that are to train at once (UsageError, one line naming both sides) when
// what they need exceeds what this machine has: the memory of BatchedDDPG on each group's device,
// summed over the groups of a device (BatchedDDPG::device_bytes), the host memory of all their replay
// slots and of each run's envs and buffers, and three open files per run. Called before anything is
// written. check_group_fits: one group alone.
void check_groups_fit(const std::vector<GroupSize>& together);
void check_group_fits(const Config& config, std::int64_t runs, std::int64_t replay_transitions);
// What runs of one group must share, as one text: their env's observation and action sizes (runs of
// different tasks of one shape may share a group) and the config keys BatchedDDPG::shared_keys() names,
// with their values.
std::string group_key(const Config& config);

}  // namespace ddpg
