#pragma once
// A run's checkpoint files, apart from what is in them (train/checkpoint.h makes and reads the
// archive): checkpoints/checkpoint-<total_steps>.pt, written atomically (run_files.h), then its
// manifest (size + FNV-1a 64 checksum) the same way. A checkpoint counts only when its manifest
// matches, so a kill or a full disk at any moment leaves the previous one as the latest.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace ddpg {

// 3: the agent, the replay memory, the noise, the env and each generator are
// parts of their own; Adam's state per parameter tensor (the report's optimizers).
inline constexpr int kCheckpointFormatVersion = 3;

// dir/checkpoint-<total_steps>.pt holding `bytes`, then its manifest; removes all but the newest
// `keep`. Returns the checkpoint's path.
std::string store_checkpoint(const std::string& dir, std::int64_t total_steps, const std::string& bytes, int keep);

struct CheckpointSearch {
  std::optional<std::string> latest;  // newest checkpoint whose manifest matches
  std::vector<std::string> problems;  // one line per corrupt or incomplete newer one
};
// Error when the newest checkpoint is of another format version (naming both).
CheckpointSearch find_latest_checkpoint(const std::string& dir);

}  // namespace ddpg
