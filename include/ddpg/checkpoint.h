#pragma once
// Checkpoint files on disk, independent of what they hold: written to a
// temporary file in the same directory, fsync'ed, renamed into place, then a
// manifest (size + FNV-1a 64 checksum) is written the same way. A checkpoint
// counts only when its manifest matches, so a kill at any moment leaves the
// previous one as the latest valid checkpoint.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace ddpg {

// 3: Adam state per parameter tensor again (the report's optimizers), the agent's state as one part.
inline constexpr int kCheckpointFormatVersion = 3;

std::uint64_t fnv1a64_file(const std::string& path);
// Writes through `write(temporary_path)`, fsyncs, renames to `path`, fsyncs the directory.
void write_file_atomically(const std::string& path, const std::function<void(const std::string&)>& write);

// dir/checkpoint-<total_steps>.pt plus its manifest; removes all but the newest `keep`.
std::string commit_checkpoint(const std::string& dir, std::int64_t total_steps,
                              const std::function<void(const std::string&)>& write, int keep);

struct CheckpointSearch {
  std::optional<std::string> latest;  // newest checkpoint whose manifest matches
  std::vector<std::string> problems;  // one line per corrupt or incomplete newer one
};
CheckpointSearch find_latest_checkpoint(const std::string& dir);

}  // namespace ddpg
