#pragma once
// The `ddpg` program's subcommands. Each add_* registers its options on the
// app and returns what to run when it was chosen.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace ddpg::cli {

using Run = std::function<int()>;
struct Command {
  CLI::App* app;
  Run run;
};

std::vector<Command> add_env_commands(CLI::App& app);
std::vector<Command> add_train_commands(CLI::App& app);
std::vector<Command> add_policy_commands(CLI::App& app);
std::vector<Command> add_render_commands(CLI::App& app);
std::vector<Command> add_study_commands(CLI::App& app);

// `ddpg study run-task DIR I` (study_task.cpp): 0, kCheckpointedForRequeue, or 128 + a stop signal.
int run_study_task(const std::string& dir, int index, const std::atomic<int>* stop_signal);

// SIGINT/SIGTERM: the first sets the returned flag (checkpoint and stop
// cleanly); a second one exits at once.
const std::atomic<int>* install_stop_handlers();
// Readable once that flag is set: a wait on child processes wakes at once (process.h).
int stop_wake_fd();

// Strict number parsing for user input: the whole text, finite.
double parse_finite(const std::string& text, const std::string& what);
// "1.5,-2" -> {1.5, -2}
std::vector<double> parse_finite_list(const std::string& text, const std::string& what);
// "1-10", "1,3,5", "1-3,7" -> the seeds, in order; UsageError naming `what` (the option) and the problem.
std::vector<std::uint64_t> parse_seed_list(const std::string& text, const std::string& what);

// Option checks whose messages say what is wrong ("must be > 0, got 0"; CLI11's
// PositiveNumber says "Value 0 not in range 0.000000 to 1.797...e308").
inline const CLI::Validator kPositive(
    [](std::string& text) -> std::string {
      double v = 0;
      return CLI::detail::lexical_cast(text, v) && v > 0 ? std::string() : "must be > 0, got " + text;
    },
    "POSITIVE");
inline const CLI::Validator kNonNegative(
    [](std::string& text) -> std::string {
      double v = 0;
      return CLI::detail::lexical_cast(text, v) && v >= 0 ? std::string() : "must be >= 0, got " + text;
    },
    "NONNEGATIVE");

}  // namespace ddpg::cli
