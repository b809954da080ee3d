// ddpg: one program, many subcommands (train, eval, export, env ...).
// Errors become one line on stderr and an exit code: 2 for usage and
// configuration errors, 1 for everything else. Nothing aborts.
#include <cstdlib>
#include <iostream>

#include <c10/util/Exception.h>
#include <fmt/format.h>

#include "commands.h"
#include "ddpg/agent/update.h"
#include "ddpg/train/build_info.h"
#include "ddpg/base/errors.h"

namespace {

// The first non-blank line: the one-line message (LibTorch's start with a newline at times).
std::string first_line(const std::string& s) {
  std::size_t start = 0;
  while (start < s.size()) {
    const auto nl = s.find('\n', start);
    const std::string line = s.substr(start, nl == std::string::npos ? std::string::npos : nl - start);
    if (line.find_first_not_of(" \t\r") != std::string::npos) return line;
    if (nl == std::string::npos) break;
    start = nl + 1;
  }
  return "unknown error";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"ddpg: Deep Deterministic Policy Gradient (Lillicrap et al. 2015) in LibTorch, "
               "reproducing the report's experiments"};
  app.require_subcommand(1);
  app.add_flag_callback(
      "--version",
      [] {
        std::cout << ddpg::describe_build() << ddpg::describe_update_paths(ddpg::build_info().torch_has_cuda);
        throw CLI::Success();
      },
      "print version, LibTorch, CUDA and BLAS facts, then exit");

  std::vector<ddpg::cli::Command> commands;
  for (auto add : {ddpg::cli::add_env_commands, ddpg::cli::add_train_commands, ddpg::cli::add_policy_commands,
                   ddpg::cli::add_render_commands, ddpg::cli::add_study_commands})
    for (auto& c : add(app)) commands.push_back(c);

  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string names;
    for (const auto* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      known = known || sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "ddpg: unknown command '" << argv[1] << "' (commands: " << names << ")\n";
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // also --help (CallForHelp and CallForAllHelp are Successes)
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "ddpg: " << first_line(e.what()) << " (see ddpg --help)\n";
    return 2;
  }

  try {
    for (auto& c : commands)
      if (c.app->parsed()) return c.run();
    std::cerr << "ddpg: no command given (see ddpg --help)\n";
    return 2;
  } catch (const ddpg::UsageError& e) {
    std::cerr << "ddpg: " << first_line(e.what()) << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "ddpg: " << first_line(e.what()) << "\n";
    return 2;
  } catch (const c10::Error& e) {
    std::cerr << "ddpg: LibTorch error: " << first_line(e.what_without_backtrace()) << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "ddpg: " << first_line(e.what()) << "\n";
    if (std::getenv("DDPG_DEBUG")) std::cerr << e.what() << "\n";
    return 1;
  }
}
