// `ddpg study report`: seed-level statistics of a study's finished runs
// (reference-setup.md sec. 4), as CSV, JSON and a Markdown table.
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "ddpg/base/errors.h"
#include "ddpg/base/run_summary.h"
#include "ddpg/base/run_files.h"
#include "ddpg/base/statistics.h"
#include "ddpg/study/study.h"

namespace ddpg {
namespace {

// The "episodes" cell of an arm: its training episodes, or "N steps" where total_timesteps is the budget.
std::string budget_text(const Config& c) {
  return c.total_timesteps > 0 ? fmt::format("{} steps", c.total_timesteps) : std::to_string(c.episodes);
}

namespace fs = std::filesystem;

// Percentile bootstrap settings for every interval in the report.
constexpr int kResamples = 10000;
constexpr std::uint64_t kBootstrapSeed = 2015;

struct RunResult {
  const StudyRun* run = nullptr;
  bool finished = false;
  double final_return = 0;          // mean of the final noise-free test episodes
  double first_success = kNever;    // training episodes until the test mean first reached the threshold
  Slumps slumps;                    // with the arm's slump rule
  double first_goal = kNever;       // the first episodes.csv row (from 1, after the warm-up episodes) above the goal
  int goal_episodes = 0, episodes = 0;  // training episodes that reached the goal, of all
  long long total_steps = 0;
  double wall_seconds = 0, steps_per_second = 0;
  std::string blas;                 // summary.json's BLAS and kernel; empty where not recorded
  std::string device;               // summary.json's: on "cuda..." the BLAS served only the host side
};

// eval.csv: after_episode,total_steps,test_episode,return,length,terminated. One point per evaluation:
// the training episodes done (after_episode + 1) and the mean of its test returns.
std::vector<TestPoint> test_points(const fs::path& eval_csv) {
  std::ifstream in(eval_csv);
  std::string line;
  std::getline(in, line);
  std::map<long, std::pair<double, int>> sums;  // after_episode -> (sum, count)
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string after, steps, index, ret;
    if (!std::getline(row, after, ',') || !std::getline(row, steps, ',') || !std::getline(row, index, ',') ||
        !std::getline(row, ret, ','))
      continue;
    auto& s = sums[std::stol(after)];
    s.first += std::stod(ret);
    s.second += 1;
  }
  std::vector<TestPoint> points;
  for (const auto& [after, s] : sums) points.push_back({static_cast<double>(after + 1), s.first / s.second});
  return points;
}

// episodes.csv: episode,total_steps,return,...: each training episode's return, in order.
std::vector<double> training_returns(const fs::path& episodes_csv) {
  std::ifstream in(episodes_csv);
  std::string line;
  std::getline(in, line);
  std::vector<double> returns;
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string episode, steps, ret;
    if (std::getline(row, episode, ',') && std::getline(row, steps, ',') && std::getline(row, ret, ','))
      returns.push_back(std::stod(ret));
  }
  return returns;
}

double first_success_episode(const std::vector<TestPoint>& points, double threshold) {
  for (const TestPoint& p : points)
    if (p.mean >= threshold) return p.episodes;
  return kNever;
}

RunResult read_run(const StudyRun& run, const StudyArm& arm, const fs::path& out) {
  RunResult r;
  r.run = &run;
  const fs::path dir = out / run.dir;
  std::error_code ec;
  if (!fs::exists(dir / "summary.json", ec)) return r;
  const RunSummary summary = read_run_summary(dir.string());
  r.finished = true;
  r.final_return = summary.final_test_mean;
  r.total_steps = summary.total_steps;
  r.wall_seconds = summary.wall_seconds;
  r.steps_per_second = summary.train_steps_per_second;
  r.blas = summary.blas;
  r.device = summary.device;
  const std::vector<TestPoint> points = test_points(dir / "eval.csv");
  if (arm.success_threshold) r.first_success = first_success_episode(points, *arm.success_threshold);
  if (arm.slump) r.slumps = find_slumps(points, *arm.slump);
  if (arm.goal_return) {
    const std::vector<double> returns = training_returns(dir / "episodes.csv");
    r.episodes = static_cast<int>(returns.size());
    for (std::size_t e = 0; e < returns.size(); ++e)
      if (returns[e] > *arm.goal_return) {
        if (std::isinf(r.first_goal)) r.first_goal = static_cast<double>(e + 1);
        ++r.goal_episodes;
      }
  }
  return r;
}

// Medians and quartiles of episode counts can be halves and quarters: shown as they are, not rounded.
std::string episodes_text(double e) { return std::isinf(e) ? "never" : fmt::format("{:g}", e); }
std::string ci_text(const Interval& ci, int decimals) {
  return fmt::format("[{:.{}f}, {:.{}f}]", ci.low, decimals, ci.high, decimals);
}
std::string episodes_cell(double e) { return std::isinf(e) ? "never" : format_number(e); }
nlohmann::json episodes_json(double e) { return std::isinf(e) ? nlohmann::json(nullptr) : nlohmann::json(e); }

}  // namespace

std::string write_study_report(const Study& study, const std::string& out_dir) {
  const fs::path out(out_dir);
  std::vector<std::vector<RunResult>> by_arm(study.arms.size());
  for (const auto& run : study.runs)
    by_arm[static_cast<std::size_t>(run.arm)].push_back(read_run(run, study.arms[static_cast<std::size_t>(run.arm)], out));

  std::vector<std::vector<std::string>> runs_rows, stats_rows, cmp_rows;
  const std::vector<std::string> runs_header = {"arm", "env", "noise", "seed", "episodes", "finished", "final_test_return", "success",
                      "first_episode_at_threshold", "total_steps", "wall_s", "train_steps_per_s", "dir", "blas", "device"};
  const std::vector<std::string> stats_header = {"arm", "env", "noise", "episodes", "runs", "finished", "mean", "mean_ci_low", "mean_ci_high",
                       "iqm", "iqm_ci_low", "iqm_ci_high", "median", "min", "max", "threshold", "successes",
                       "success_rate", "success_ci_low", "success_ci_high", "episodes_to_threshold_median",
                       "episodes_to_threshold_q25", "episodes_to_threshold_q75", "never_reached"};
  nlohmann::json json;
  json["study"] = study.name;
  json["seeds"] = study.seeds;
  json["bootstrap"] = {{"resamples", kResamples}, {"level", 0.95}, {"seed", kBootstrapSeed}, {"method", "percentile"}};
  json["success_interval"] = "Wilson score, 95%";

  std::string md = fmt::format(
      "Study `{}`: {} arms x {} seeds ({}). Final test return = mean of the noise-free test episodes after the "
      "last training episode. 95% intervals: percentile bootstrap over seeds ({} resamples) for mean and IQM, "
      "Wilson for the success rate.\n\n"
      "| arm | episodes | runs | mean [95% CI] | IQM [95% CI] | median | min .. max | success | episodes to "
      "threshold: median [IQR], never |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
      study.name, study.arms.size(), study.seeds.size(),
      [&] {
        std::string s;
        for (auto seed : study.seeds) s += (s.empty() ? "" : ", ") + std::to_string(seed);
        return "seeds " + s;
      }(),
      kResamples);

  std::vector<std::vector<double>> finals(study.arms.size());
  for (std::size_t a = 0; a < study.arms.size(); ++a) {
    const StudyArm& arm = study.arms[a];
    const std::optional<double>& threshold = arm.success_threshold;
    const std::string threshold_cell = threshold ? format_number(*threshold) : "";
    std::vector<double> firsts;
    int successes = 0;
    nlohmann::json runs = nlohmann::json::array();
    for (const auto& r : by_arm[a]) {
      runs.push_back({{"seed", r.run->seed}, {"dir", r.run->dir}, {"finished", r.finished},
                      {"final_test_return", r.finished ? nlohmann::json(r.final_return) : nlohmann::json(nullptr)},
                      {"first_episode_at_threshold", r.finished ? episodes_json(r.first_success) : nullptr}});
      const bool success = r.finished && threshold && r.final_return >= *threshold;
      runs_rows.push_back({arm.name, arm.config.env, arm.config.noise, std::to_string(r.run->seed),
                    std::to_string(arm.config.episodes), r.finished ? "1" : "0",
                    r.finished ? format_number(r.final_return) : "",
                    r.finished && threshold ? (success ? "1" : "0") : "",
                    r.finished && threshold && !std::isinf(r.first_success) ? format_number(r.first_success) : "",
                    r.finished ? std::to_string(r.total_steps) : "", r.finished ? format_number(r.wall_seconds) : "",
                    r.finished ? format_number(r.steps_per_second) : "", r.run->dir, r.blas, r.device});
      if (!r.finished) continue;
      finals[a].push_back(r.final_return);
      firsts.push_back(r.first_success);
      successes += success;
    }
    nlohmann::json axes = nlohmann::json::object();
    for (const auto& [k, v] : arm.axes) axes[k] = v;
    std::vector<double> eps;
    const EpsilonSchedule schedule{arm.config.eps_start, arm.config.eps_decay, arm.config.eps_min};
    for (int k = 0; k < arm.config.episodes; ++k) eps.push_back(schedule(k));
    nlohmann::json j = {{"name", arm.name},
                        {"env", arm.config.env},
                        {"noise", arm.config.noise},
                        {"episodes", arm.config.episodes},
                        {"total_timesteps", arm.config.total_timesteps},
                        {"warmup_episodes", arm.config.warmup_episodes},
                        {"axes", axes},
                        {"sweep", arm.sweep_base ? nlohmann::json{{"base", true}}
                                  : arm.sweep_key.empty()
                                      ? nlohmann::json(nullptr)
                                      : nlohmann::json{{"base", false}, {"key", arm.sweep_key},
                                                       {"value", arm.sweep_value}, {"of", arm.sweep_of}}},
                        {"threshold", threshold ? nlohmann::json(*threshold) : nlohmann::json(nullptr)},
                        {"eps_schedule", eps},
                        {"eps", {{"start", arm.config.eps_start}, {"decay", arm.config.eps_decay}, {"min", arm.config.eps_min}}},
                        {"runs", runs},
                        {"finished", finals[a].size()}};
    const std::size_t n = finals[a].size();
    if (n == 0) {
      md += fmt::format("| {} | {} | 0 of {} finished | | | | | | |\n", arm.name, budget_text(arm.config),
                        by_arm[a].size());
      stats_rows.push_back({arm.name, arm.config.env, arm.config.noise, std::to_string(arm.config.episodes),
                     std::to_string(by_arm[a].size()), "0", "", "", "", "", "", "", "", "", "",
                     threshold_cell, "", "", "", "", "", "", "", ""});
      json["arms"].push_back(j);
      continue;
    }
    const Summary s = summarize(finals[a]);
    const double iqm = interquartile_mean(finals[a]);
    const Interval mean_ci = bootstrap_ci(finals[a], mean, 0.95, kResamples, kBootstrapSeed);
    const Interval iqm_ci = bootstrap_ci(finals[a], interquartile_mean, 0.95, kResamples, kBootstrapSeed);
    const Interval rate_ci = wilson_interval(successes, static_cast<int>(n));
    const double med = median(finals[a]);
    const double e50 = median(firsts), e25 = quantile(firsts, 0.25), e75 = quantile(firsts, 0.75);
    const long never = std::count_if(firsts.begin(), firsts.end(), [](double e) { return std::isinf(e); });
    j["mean"] = s.mean;
    j["mean_ci"] = {mean_ci.low, mean_ci.high};
    j["iqm"] = iqm;
    j["iqm_ci"] = {iqm_ci.low, iqm_ci.high};
    j["median"] = med;
    j["min"] = s.min;
    j["max"] = s.max;
    std::vector<std::string> success_cells(8, "");
    std::string success_md = "- | -";  // no threshold for this env: returns only
    if (threshold) {
      j["successes"] = successes;
      j["success_rate"] = static_cast<double>(successes) / n;
      j["success_ci"] = {rate_ci.low, rate_ci.high};
      j["episodes_to_threshold"] = {{"median", episodes_json(e50)}, {"q25", episodes_json(e25)},
                                    {"q75", episodes_json(e75)}, {"never", never}};
      success_cells = {std::to_string(successes), format_number(static_cast<double>(successes) / n),
                       format_number(rate_ci.low), format_number(rate_ci.high), episodes_cell(e50), episodes_cell(e25),
                       episodes_cell(e75), std::to_string(never)};
      success_md = fmt::format("{}/{} ({:.0f}%, CI {:.0f}-{:.0f}%) at >= {:g} | {} [{}, {}], never {}/{}", successes,
                               n, 100.0 * successes / n, 100 * rate_ci.low, 100 * rate_ci.high, *threshold,
                               episodes_text(e50), episodes_text(e25), episodes_text(e75), never, n);
    }
    json["arms"].push_back(j);
    std::vector<std::string> row = {arm.name, arm.config.env, arm.config.noise, std::to_string(arm.config.episodes),
                   std::to_string(by_arm[a].size()), std::to_string(n), format_number(s.mean),
                   format_number(mean_ci.low), format_number(mean_ci.high), format_number(iqm),
                   format_number(iqm_ci.low), format_number(iqm_ci.high), format_number(med), format_number(s.min),
                   format_number(s.max), threshold_cell};
    row.insert(row.end(), success_cells.begin(), success_cells.end());
    stats_rows.push_back(std::move(row));
    md += fmt::format("| {} | {} | {}{} | {:.1f} {} | {:.1f} {} | {:.1f} | {:.1f} .. {:.1f} | {} |\n", arm.name,
                      budget_text(arm.config), n, n < by_arm[a].size() ? fmt::format(" of {}", by_arm[a].size()) : "",
                      s.mean, ci_text(mean_ci, 1), iqm, ci_text(iqm_ci, 1), med, s.min, s.max, success_md);
  }

  // Slumps, per arm with a rule: of the finished runs that reached the level, how many slumped, how
  // often, how long until they recovered, and how many ended inside a slump.
  const std::vector<std::string> slump_header = {
      "arm", "env", "level", "drop", "finished", "reached", "slumping", "slumping_ci_low", "slumping_ci_high",
      "slumps_per_run", "recovered", "recovery_median", "recovery_q25", "recovery_q75", "ending_in_slump",
      "ending_ci_low", "ending_ci_high"};
  std::vector<std::vector<std::string>> slump_rows;
  std::string slump_md;
  for (std::size_t a = 0; a < study.arms.size(); ++a) {
    const StudyArm& arm = study.arms[a];
    if (!arm.slump || finals[a].empty()) continue;
    int reached = 0, slumping = 0, ending = 0, slumps = 0;
    std::vector<double> recoveries;
    for (const auto& r : by_arm[a]) {
      if (!r.finished || !r.slumps.reached) continue;
      ++reached;
      slumping += r.slumps.count > 0;
      ending += r.slumps.ends_in_slump;
      slumps += r.slumps.count;
      recoveries.insert(recoveries.end(), r.slumps.recoveries.begin(), r.slumps.recoveries.end());
    }
    const std::string rule = fmt::format("reached {:g}, then below {:g}", arm.slump->level, arm.slump->level - arm.slump->drop);
    nlohmann::json js = {{"level", arm.slump->level}, {"drop", arm.slump->drop}, {"reached", reached},
                         {"finished", finals[a].size()}};
    if (reached == 0) {
      slump_md += fmt::format("| {} | {} | 0/{} | | | | |\n", arm.name, rule, finals[a].size());
      slump_rows.push_back({arm.name, arm.config.env, format_number(arm.slump->level), format_number(arm.slump->drop),
                            std::to_string(finals[a].size()), "0", "", "", "", "", "", "", "", "", "", "", ""});
      json["arms"][a]["slumps"] = js;
      continue;
    }
    const Interval slump_ci = wilson_interval(slumping, reached), end_ci = wilson_interval(ending, reached);
    const double per_run = static_cast<double>(slumps) / reached;
    std::string recovery_md = "-";
    std::vector<std::string> recovery_cells(3, "");
    if (!recoveries.empty()) {
      const double m = median(recoveries), q25 = quantile(recoveries, 0.25), q75 = quantile(recoveries, 0.75);
      recovery_md = fmt::format("{} [{}, {}] ({} recovered)", episodes_text(m), episodes_text(q25), episodes_text(q75),
                                recoveries.size());
      recovery_cells = {format_number(m), format_number(q25), format_number(q75)};
      js["recovery_episodes"] = {{"median", m}, {"q25", q25}, {"q75", q75}, {"recovered", recoveries.size()}};
    }
    js["slumping"] = slumping;
    js["slumping_ci"] = {slump_ci.low, slump_ci.high};
    js["slumps_per_run"] = per_run;
    js["ending_in_slump"] = ending;
    js["ending_ci"] = {end_ci.low, end_ci.high};
    json["arms"][a]["slumps"] = js;
    slump_rows.push_back({arm.name, arm.config.env, format_number(arm.slump->level), format_number(arm.slump->drop),
                          std::to_string(finals[a].size()), std::to_string(reached), std::to_string(slumping),
                          format_number(slump_ci.low), format_number(slump_ci.high), format_number(per_run),
                          std::to_string(recoveries.size()), recovery_cells[0], recovery_cells[1], recovery_cells[2],
                          std::to_string(ending), format_number(end_ci.low), format_number(end_ci.high)});
    slump_md += fmt::format("| {} | {} | {}/{} | {}/{} ({:.0f}%, CI {:.0f}-{:.0f}%) | {:.2f} | {} | "
                            "{}/{} ({:.0f}%, CI {:.0f}-{:.0f}%) |\n",
                            arm.name, rule, reached, finals[a].size(), slumping, reached, 100.0 * slumping / reached,
                            100 * slump_ci.low, 100 * slump_ci.high, per_run, recovery_md, ending, reached,
                            100.0 * ending / reached, 100 * end_ci.low, 100 * end_ci.high);
  }
  if (!slump_md.empty())
    md += "\nSlumps, from each run's noise-free test means in eval.csv: once a test mean reached the level, a test "
          "mean below the lower mark begins a slump, which ends (recovers) at the next test mean back at the level. "
          "Shares are of the runs that reached the level, with 95% Wilson intervals; recovery in training episodes "
          "from a slump's first test point:\n\n"
          "| arm | slump rule | runs that reached it | runs that slumped | slumps per run | episodes to recover: "
          "median [IQR] | runs ending in a slump |\n| --- | --- | --- | --- | --- | --- | --- |\n" +
          slump_md;

  // The goal, per arm with a goal return: how many runs ever reached it in training, and when first.
  const std::vector<std::string> goal_header = {"arm", "env", "goal_return", "finished", "reached", "reached_ci_low",
                                                "reached_ci_high", "first_median", "first_q25", "first_q75",
                                                "goal_episode_share", "warmup_episodes"};
  std::vector<std::vector<std::string>> goal_rows;
  std::string goal_md;
  for (std::size_t a = 0; a < study.arms.size(); ++a) {
    const StudyArm& arm = study.arms[a];
    if (!arm.goal_return || finals[a].empty()) continue;
    int reached = 0;
    long long goal_episodes = 0, episodes = 0;
    std::vector<double> firsts;
    for (const auto& r : by_arm[a]) {
      if (!r.finished) continue;
      reached += !std::isinf(r.first_goal);
      firsts.push_back(r.first_goal);
      goal_episodes += r.goal_episodes;
      episodes += r.episodes;
    }
    const int n = static_cast<int>(firsts.size());
    const Interval ci = wilson_interval(reached, n);
    const double f50 = median(firsts), f25 = quantile(firsts, 0.25), f75 = quantile(firsts, 0.75);
    const double share = episodes > 0 ? static_cast<double>(goal_episodes) / static_cast<double>(episodes) : 0.0;
    json["arms"][a]["goal"] = {{"return_above", *arm.goal_return}, {"finished", n}, {"reached", reached},
                               {"reached_ci", {ci.low, ci.high}},
                               {"first_episode", {{"median", episodes_json(f50)}, {"q25", episodes_json(f25)},
                                                  {"q75", episodes_json(f75)}}},
                               {"goal_episode_share", share}, {"warmup_episodes", arm.config.warmup_episodes}};
    goal_rows.push_back({arm.name, arm.config.env, format_number(*arm.goal_return), std::to_string(n),
                         std::to_string(reached), format_number(ci.low), format_number(ci.high), episodes_cell(f50),
                         episodes_cell(f25), episodes_cell(f75), format_number(share),
                         std::to_string(arm.config.warmup_episodes)});
    goal_md += fmt::format("| {} | {}/{} ({:.0f}%, CI {:.0f}-{:.0f}%) | {} [{}, {}] | {:.1f}% | {} |\n", arm.name,
                           reached, n, 100.0 * reached / n, 100 * ci.low, 100 * ci.high, episodes_text(f50),
                           episodes_text(f25), episodes_text(f75), 100 * share, arm.config.warmup_episodes);
  }
  if (!goal_md.empty())
    md += "\nThe goal in training, from each run's episodes.csv: an episode whose return is above the goal return "
          "reached the goal (MountainCar: above 0). Runs that ever reached it, with 95% Wilson intervals; the first "
          "such training episode, counted from 1 after the random warm-up episodes, which episodes.csv does not "
          "list (never: the run never did); and the share of all training episodes that reached it:\n\n"
          "| arm | runs that reached the goal | first episode at the goal: median [IQR] | episodes at the goal | "
          "warm-up episodes |\n| --- | --- | --- | --- | --- |\n" +
          goal_md;

  // Pairs of arms on one env that differ in one config key (the episode
  // budget aside: the report trained MountainCar Gauss for 100 episodes).
  const std::vector<std::string> cmp_header = {"env", "arm_a", "arm_b", "differs_in", "p_a_beats_b",
                                               "ci_low", "ci_high", "runs_a", "runs_b"};
  std::string cmp_md;
  json["comparisons"] = nlohmann::json::array();
  for (std::size_t a = 0; a < study.arms.size(); ++a)
    for (std::size_t b = a + 1; b < study.arms.size(); ++b) {
      if (study.arms[a].config.env != study.arms[b].config.env || finals[a].empty() || finals[b].empty()) continue;
      std::vector<std::string> keys;
      for (const auto& k : differing_keys(study.arms[a].config, study.arms[b].config))
        if (k != "episodes") keys.push_back(k);
      if (keys.size() != 1) continue;
      const double p = probability_of_improvement(finals[a], finals[b]);
      const Interval ci = probability_of_improvement_ci(finals[a], finals[b], 0.95, kResamples, kBootstrapSeed);
      const std::string& A = study.arms[a].name;
      const std::string& B = study.arms[b].name;
      cmp_rows.push_back({study.arms[a].config.env, A, B, keys[0], format_number(p), format_number(ci.low),
                   format_number(ci.high), std::to_string(finals[a].size()), std::to_string(finals[b].size())});
      json["comparisons"].push_back({{"env", study.arms[a].config.env}, {"arm_a", A}, {"arm_b", B},
                                     {"differs_in", keys[0]}, {"p_a_beats_b", p}, {"ci", {ci.low, ci.high}}});
      // Beyond seed noise: the interval leaves out 0.5, a coin flip between the two arms' seeds.
      const char* beyond = ci.low > 0.5 ? "A" : ci.high < 0.5 ? "B" : "";
      cmp_md += fmt::format("| {} | {} | {} | {} | {:.2f} {} | {} |\n", study.arms[a].config.env, A, B, keys[0], p,
                            ci_text(ci, 2), beyond);
    }
  if (!cmp_md.empty())
    md += "\nP(a random run of arm A ends with a higher final test return than a random run of arm B), ties "
          "counting half, with a 95% bootstrap interval (seeds resampled within each arm); the last column names "
          "the better arm where the interval leaves out 0.5, a difference beyond seed noise:\n\n"
          "| env | arm A | arm B | differs in | P(A beats B) [95% CI] | better beyond seed noise |\n"
          "| --- | --- | --- | --- | --- | --- |\n" +
          cmp_md;
  // A seed is the same run on two machines only where its arithmetic rounds alike: the same BLAS kernel on
  // the CPU, or the GPU (where the BLAS serves only the host side). Say so when the runs disagree, and how
  // many runs do not say (trained before summary.json recorded it).
  std::map<std::string, int> blas_runs;
  int unrecorded = 0;
  for (const auto& arm_runs : by_arm)
    for (const auto& r : arm_runs) {
      if (!r.finished) continue;
      if (r.blas.empty())
        ++unrecorded;
      else
        ++blas_runs[r.device.rfind("cuda", 0) == 0 ? "CUDA (host BLAS " + r.blas + ")" : r.blas];
    }
  if (blas_runs.size() > 1 || (!blas_runs.empty() && unrecorded > 0)) {
    std::string kinds, sep;
    for (const auto& [blas, n] : blas_runs) kinds += std::exchange(sep, "; ") + fmt::format("{} runs: {}", n, blas);
    md += blas_runs.size() > 1
              ? fmt::format("\nThese runs were trained with {} different devices, BLAS builds or kernels (runs.csv, "
                            "columns device and blas), so one seed is not the same run across them, only another "
                            "draw: {}.",
                            blas_runs.size(), kinds)
              : fmt::format("\nThe runs that record their BLAS (runs.csv, column blas) used one: {}.", kinds);
    if (unrecorded > 0)
      md += fmt::format(" {} runs do not record theirs (trained before summary.json said it).", unrecorded);
    md += "\n";
  }
  write_file_atomically((out / "runs.csv").string(), csv_text(runs_header, runs_rows));
  write_file_atomically((out / "stats.csv").string(), csv_text(stats_header, stats_rows));
  write_file_atomically((out / "comparisons.csv").string(), csv_text(cmp_header, cmp_rows));
  write_file_atomically((out / "slumps.csv").string(), csv_text(slump_header, slump_rows));
  write_file_atomically((out / "goal.csv").string(), csv_text(goal_header, goal_rows));
  write_file_atomically((out / "stats.json").string(), json.dump(2) + "\n");
  write_file_atomically((out / "stats.md").string(), md);
  return md;
}

}  // namespace ddpg
