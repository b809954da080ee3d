#pragma once
// The planning shared by `ddpg study`'s launchers (study_runner.cpp runs the
// plan here, study_slurm.cpp hands it to Slurm): where each run stands, and
// the units of work, each one training process (a run, or a batched group).
#include <filesystem>
#include <string>
#include <vector>

#include "ddpg/study/study.h"

namespace ddpg::study_plan {

namespace fs = std::filesystem;

enum class RunState { kDone, kResume, kStart };

// Where one run stands, and what running the study must do with it.
struct Task {
  const StudyRun* run = nullptr;
  RunState state = RunState::kStart;
  std::vector<std::string> resume_sets;  // --set key=value for keys a resume may change
  long long expected = 0;                // env steps when finished (an upper bound)
  long long steps_at_start = 0;          // env steps done before this invocation
};

// What one training process does: one run, or a batched group of runs.
struct Unit {
  std::string name;
  std::vector<Task*> tasks;
  std::string group_file;  // a batched group's, relative to the study directory ("" for one run)
  std::string log;
  long long remaining() const;
};

struct Plan {
  std::vector<Task> tasks;  // every run of the study, in its order
  std::vector<Unit> units;  // the unfinished ones, longest first
  int done = 0;
};
// Refuses a directory of another study, plans every run, and groups the
// unfinished ones into units (batched groups when options.batched).
Plan plan_study(const Study& study, const fs::path& out, const StudyOptions& options);

long long recorded_steps(const fs::path& run_dir);
std::string run_name(const Study& study, const Task& t);
std::string file_stem(const Study& study, const Task& t);
// A run's config file in the study directory (configs/<stem>.toml), written from the study.
std::string write_run_config(const Study& study, const Task& t, const fs::path& out, const std::string& device = "");
std::string last_line_of(const std::string& path);
std::string outcome(const fs::path& run_dir);
// One warning line when finished CPU runs were trained with another BLAS kernel than this process uses
// (OpenBLAS picks it per CPU model): the runs trained now are then other draws of their seeds. "" otherwise.
std::string blas_warning(const Plan& plan, const fs::path& out, const std::string& blas_now);

}  // namespace ddpg::study_plan
