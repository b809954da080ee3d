#pragma once
// Checkpoints: a list of named parts, each saving and restoring its own state,
// in one LibTorch archive. The archive is made in memory, written atomically
// (run_files.h), then a manifest (size + FNV-1a 64 checksum) is written the
// same way. A checkpoint counts only when its manifest matches, so a kill or a
// full disk at any moment leaves the previous one as the latest.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <torch/serialize/archive.h>

namespace ddpg {

class Env;
class Rng;

// 3: the agent, the replay memory, the noise, the env and each generator are
// parts of their own; Adam's state per parameter tensor (the report's optimizers).
inline constexpr int kCheckpointFormatVersion = 3;

struct CheckpointPart {
  std::string name;
  std::function<void(torch::serialize::OutputArchive&)> save;
  std::function<void(torch::serialize::InputArchive&)> load;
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

struct CheckpointSearch {
  std::optional<std::string> latest;  // newest checkpoint whose manifest matches
  std::vector<std::string> problems;  // one line per corrupt or incomplete newer one
};
// Error when the newest checkpoint is of another format version (naming both).
CheckpointSearch find_latest_checkpoint(const std::string& dir);

}  // namespace ddpg
