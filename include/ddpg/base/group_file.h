#pragma once
// A group file (TOML): the runs that one process trains as one batched group,
// written by `ddpg train --seeds` (DIR/group.toml) and by `ddpg study` on a GPU,
// read by `ddpg train --group FILE` and `ddpg train --resume DIR`:
//   [[run]]
//   dir = "seed1"                  # the run directory
//   config = "configs/seed1.toml"  # its config file
// Paths are relative to the file's own directory.
#include <string>
#include <vector>

#include "ddpg/train/trainer.h"

namespace ddpg {

struct GroupEntry {
  std::string dir, config;  // as written in the file
};

void write_group_file(const std::string& path, const std::vector<GroupEntry>& runs);
// The runs with their configs loaded; UsageError naming the file and what is wrong.
std::vector<GroupRun> read_group_file(const std::string& path);

}  // namespace ddpg
