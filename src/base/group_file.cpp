#include "ddpg/base/group_file.h"

#include <filesystem>
#include <sstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {

namespace fs = std::filesystem;

void write_group_files(const GroupFiles& group) {
  const fs::path base = fs::path(group.group_file).parent_path();
  toml::array list;
  for (const auto& m : group.members) {
    std::error_code ec;
    fs::create_directories((base / m.config_file).parent_path(), ec);
    write_file_atomically((base / m.config_file).string(), to_toml(m.config));
    list.push_back(toml::table{{"dir", m.dir}, {"config", m.config_file}});
  }
  toml::table t{{"run", std::move(list)}};
  std::ostringstream os;
  os << "# A batched group of runs: ddpg train --group this-file (see include/ddpg/base/group_file.h)\n"
     << toml::toml_formatter{t} << "\n";
  write_file_atomically(group.group_file, os.str());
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
