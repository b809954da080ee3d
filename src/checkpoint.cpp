#include "ddpg/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "ddpg/errors.h"
#include "ddpg/run_files.h"

namespace ddpg {
namespace fs = std::filesystem;
namespace {

void fsync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) throw Error("cannot open '" + path + "' to sync: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) throw Error("cannot sync '" + path + "': " + std::strerror(err));
}

std::string checkpoint_name(std::int64_t total_steps) { return fmt::format("checkpoint-{:012d}.pt", total_steps); }

}  // namespace

std::uint64_t fnv1a64_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read '" + path + "'");
  std::uint64_t h = 0xcbf29ce484222325ULL;
  char buffer[1 << 16];
  while (in) {
    in.read(buffer, sizeof buffer);
    for (std::streamsize i = 0; i < in.gcount(); ++i) {
      h ^= static_cast<unsigned char>(buffer[i]);
      h *= 0x100000001b3ULL;
    }
  }
  return h;
}

void write_file_atomically(const std::string& path, const std::function<void(const std::string&)>& write) {
  const fs::path target(path);
  const std::string tmp = (target.parent_path() / (".tmp-" + target.filename().string())).string();
  try {
    write(tmp);
    fsync_path(tmp, false);
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) throw Error("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
    fsync_path(target.parent_path().empty() ? "." : target.parent_path().string(), true);
  } catch (...) {
    std::error_code ignore;
    fs::remove(tmp, ignore);
    throw;
  }
}

std::string commit_checkpoint(const std::string& dir, std::int64_t total_steps,
                              const std::function<void(const std::string&)>& write, int keep) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error("cannot create '" + dir + "': " + ec.message());
  const std::string name = checkpoint_name(total_steps);
  const std::string path = (fs::path(dir) / name).string();
  write_file_atomically(path, write);
  nlohmann::json manifest;
  manifest["file"] = name;
  manifest["format_version"] = kCheckpointFormatVersion;
  manifest["total_steps"] = total_steps;
  manifest["size"] = fs::file_size(path);
  manifest["fnv1a64"] = fmt::format("{:016x}", fnv1a64_file(path));
  write_file_atomically(path + ".json", [&](const std::string& tmp) { write_text_file(tmp, manifest.dump(2) + "\n"); });

  // Keep the newest `keep` (names sort by step count).
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("checkpoint-", 0) == 0 && e.path().extension() == ".pt") names.push_back(n);
  }
  std::sort(names.rbegin(), names.rend());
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
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("checkpoint-", 0) == 0 && e.path().extension() == ".pt") names.push_back(n);
  }
  std::sort(names.rbegin(), names.rend());
  for (const auto& n : names) {
    const std::string path = (fs::path(dir) / n).string();
    try {
      if (!fs::exists(path + ".json")) {
        result.problems.push_back(path + " has no manifest (interrupted while writing)");
        continue;
      }
      const auto m = nlohmann::json::parse(read_text_file(path + ".json"));
      if (m.at("format_version").get<int>() != kCheckpointFormatVersion) {
        result.problems.push_back(fmt::format("{} has format version {}, this build reads {}", path,
                                              m.at("format_version").get<int>(), kCheckpointFormatVersion));
        continue;
      }
      const auto size = fs::file_size(path);
      if (size != m.at("size").get<std::uintmax_t>()) {
        result.problems.push_back(fmt::format("{} is truncated or corrupt ({} bytes, manifest says {})", path, size,
                                              m.at("size").get<std::uintmax_t>()));
        continue;
      }
      if (fmt::format("{:016x}", fnv1a64_file(path)) != m.at("fnv1a64").get<std::string>()) {
        result.problems.push_back(path + " is corrupt (checksum mismatch)");
        continue;
      }
      result.latest = path;
      return result;
    } catch (const std::exception& e) {
      result.problems.push_back(path + ": unreadable manifest (" + e.what() + ")");
    }
  }
  return result;
}

}  // namespace ddpg
