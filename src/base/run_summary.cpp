#include "ddpg/base/run_summary.h"

#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunSummary, env, noise, seed, episodes, total_steps,
                                                final_test_returns, final_test_mean, final_test_std, wall_seconds,
                                                train_steps_per_second, device, threads, blas, best_test_mean,
                                                best_after_episode, best_total_steps)

RunSummary read_run_summary(const std::string& run_dir) {
  const std::string file = (std::filesystem::path(run_dir) / "summary.json").string();
  try {
    return nlohmann::json::parse(read_text_file(file)).get<RunSummary>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: unreadable ({})", file, e.what()));
  }
}

void write_run_summary(const std::string& run_dir, const RunSummary& summary) {
  write_file_atomically((std::filesystem::path(run_dir) / "summary.json").string(), nlohmann::json(summary).dump(2) + "\n");
}

}  // namespace ddpg
