#include "ddpg/base/checkpoint_files.h"

#include <algorithm>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {

namespace fs = std::filesystem;

namespace {

// checkpoint-<steps>.pt.json
struct Manifest {
  std::string file;
  int format_version = 0;
  std::int64_t total_steps = 0;
  std::uint64_t size = 0;
  std::string fnv1a64;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(Manifest, file, format_version, total_steps, size, fnv1a64)

std::string checkpoint_name(std::int64_t total_steps) { return fmt::format("checkpoint-{:012d}.pt", total_steps); }

std::vector<std::string> checkpoint_names(const std::string& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("checkpoint-", 0) == 0 && e.path().extension() == ".pt") names.push_back(n);
  }
  std::sort(names.rbegin(), names.rend());  // newest first: names sort by step count
  return names;
}

}  // namespace

std::string store_checkpoint(const std::string& dir, std::int64_t total_steps, const std::string& bytes, int keep) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error("cannot create '" + dir + "': " + ec.message());
  const std::string name = checkpoint_name(total_steps);
  const std::string path = (fs::path(dir) / name).string();
  write_file_atomically(path, bytes);
  const Manifest manifest{name, kCheckpointFormatVersion, total_steps, bytes.size(), fnv1a64_hex(bytes)};
  write_file_atomically(path + ".json", nlohmann::json(manifest).dump(2) + "\n");
  const auto names = checkpoint_names(dir);
  for (std::size_t i = static_cast<std::size_t>(keep); i < names.size(); ++i) {
    fs::remove(fs::path(dir) / (names[i] + ".json"), ec);  // manifest first: never a manifest without its file
    fs::remove(fs::path(dir) / names[i], ec);
  }
  return path;
}

CheckpointSearch find_latest_checkpoint(const std::string& dir) {
  CheckpointSearch result;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return result;
  for (const auto& n : checkpoint_names(dir)) {
    const std::string path = (fs::path(dir) / n).string();
    if (!fs::exists(path + ".json", ec)) {
      result.problems.push_back(path + " has no manifest (interrupted while writing)");
      continue;
    }
    Manifest m;
    try {
      m = nlohmann::json::parse(read_text_file(path + ".json")).get<Manifest>();
    } catch (const std::exception& e) {
      result.problems.push_back(path + ": unreadable manifest (" + e.what() + ")");
      continue;
    }
    if (m.format_version != kCheckpointFormatVersion)
      throw Error(fmt::format("{} is in checkpoint format {}, and this ddpg reads format {}: resume it with the "
                              "ddpg that wrote it",
                              path, m.format_version, kCheckpointFormatVersion));
    const auto size = fs::file_size(path, ec);
    if (ec || size != m.size) {
      result.problems.push_back(fmt::format("{} is truncated or corrupt ({} bytes, manifest says {})", path,
                                            ec ? 0 : size, m.size));
      continue;
    }
    if (fnv1a64_hex_of_file(path) != m.fnv1a64) {
      result.problems.push_back(path + " is corrupt (checksum mismatch)");
      continue;
    }
    result.latest = path;
    return result;
  }
  return result;
}

}  // namespace ddpg
