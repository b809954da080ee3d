#pragma once
// Checkpoints: a list of named parts, each saving and restoring its own state,
// in one LibTorch archive, made in memory and stored with its manifest
// (base/checkpoint_files.h, which also finds the latest valid one).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <torch/serialize/archive.h>

#include "ddpg/base/checkpoint_files.h"

namespace ddpg {

class Env;
class Rng;

struct CheckpointPart {
  std::string name;
  std::function<void(torch::serialize::OutputArchive&)> save;
  std::function<void(torch::serialize::InputArchive&)> load;
  bool optional = false;  // a part newer than some checkpoints: where absent, it is not loaded
};

// Parts for what knows nothing of LibTorch: a generator, an env (its state,
// time-limit counter and generator), and LibTorch's own CPU generator.
CheckpointPart rng_part(const std::string& name, Rng& rng);
CheckpointPart env_part(const std::string& name, Env& env);
CheckpointPart torch_rng_part();

// dir/checkpoint-<total_steps>.pt with every part, then its manifest; removes
// all but the newest `keep`. Returns the checkpoint's path.
std::string write_checkpoint(const std::string& dir, std::int64_t total_steps, const std::vector<CheckpointPart>& parts,
                             int keep);
// Restores every part from a checkpoint file; Error naming the file and the part on failure.
void read_checkpoint(const std::string& file, const std::vector<CheckpointPart>& parts, const torch::Device& device);


}  // namespace ddpg
