#include "ddpg/base/group_file.h"

#include <filesystem>
#include <sstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {

namespace fs = std::filesystem;

void write_group_file(const std::string& path, const std::vector<GroupEntry>& runs) {
  toml::array list;
  for (const auto& r : runs) list.push_back(toml::table{{"dir", r.dir}, {"config", r.config}});
  toml::table t{{"run", std::move(list)}};
  std::ostringstream os;
  os << "# A batched group of runs: ddpg train --group this-file (see include/ddpg/base/group_file.h)\n"
     << toml::toml_formatter{t} << "\n";
  write_file_atomically(path, os.str());
}

std::vector<GroupRun> read_group_file(const std::string& path) {
  toml::table t;
  try {
    t = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw UsageError(fmt::format("group file {}: {}", path, e.description()));
  }
  const toml::array* list = t["run"].as_array();
  if (!list || list->empty() || !list->is_array_of_tables())
    throw UsageError("group file " + path + ": needs [[run]] tables with dir and config");
  const fs::path base = fs::path(path).parent_path();
  std::vector<GroupRun> runs;
  for (const auto& node : *list) {
    const toml::table& r = *node.as_table();
    const auto dir = r["dir"].value<std::string>();
    const auto config = r["config"].value<std::string>();
    if (!dir || !config) throw UsageError("group file " + path + ": each [[run]] needs dir and config strings");
    runs.push_back({load_config_file((base / *config).string()), (base / *dir).string()});
  }
  return runs;
}

}  // namespace ddpg
