#pragma once
// The planning shared by `ddpg study`'s launchers (study_runner.cpp runs the
// plan here, study_slurm.cpp hands it to Slurm): where each run stands, and
// the units of work, each one training process (a run, or a batched group).
//
// Planning is pure: plan_study() reads the study directory (which runs finished,
// which can resume) and writes nothing; materialize() then writes the files the
// units need (each run's config file, each group's group file), after every
// group has passed the fit check.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ddpg/base/group_file.h"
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
  std::string device;                // where it trains: the study's device, or cuda:i for a group
  std::string config_file;           // one run: its config file, relative to the study directory
  std::optional<GroupFiles> group;   // a group: its files (group.group_file relative to the study directory)
  std::string log;
  long long remaining() const;
};

struct Plan {
  std::vector<Task> tasks;  // every run of the study, in its order
  std::vector<Unit> units;  // the unfinished ones, longest first
  int done = 0;
};
// Refuses a directory of another study, plans every run, and groups the unfinished ones into units
// (batched groups by options.group_key when options.batched or the device is not the CPU, spread
// over options.gpus GPUs on CUDA). Reads `out`, writes nothing.
Plan plan_study(const Study& study, const fs::path& out, const StudyOptions& options);
// Writes what the plan's units need into `out`: each unit's config files and each group's file,
// after options.check_group_fits has passed every group (nothing is written for a group too large).
void materialize(const Study& study, const Plan& plan, const fs::path& out, const StudyOptions& options);

// Which device each batched group trains on, a line each ("" without groups): from a plan (its start)
// and from a study directory's group files (`ddpg study status`).
std::string group_assignment(const Plan& plan);
std::string group_assignment(const fs::path& out);

// An upper bound of the env steps a run of this config takes: its step budget, or its episodes at
// the env's time limit (the env registry's spec; no env is built).
long long expected_steps(const Config& config);
long long recorded_steps(const fs::path& run_dir);
std::string run_name(const Study& study, const Task& t);
std::string file_stem(const Study& study, const Task& t);
std::string last_line_of(const std::string& path);
std::string outcome(const fs::path& run_dir);
// One warning line when finished CPU runs were trained with another BLAS kernel than this process uses
// (OpenBLAS picks it per CPU model): the runs trained now are then other draws of their seeds. "" otherwise.
std::string blas_warning(const Plan& plan, const fs::path& out, const std::string& blas_now);

}  // namespace ddpg::study_plan
