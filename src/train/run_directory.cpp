#include "ddpg/train/run_directory.h"

#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <torch/torch.h>

#include "ddpg/base/errors.h"
#include "ddpg/agent/agent_state.h"
#include "ddpg/policy/policy.h"
#include "ddpg/train/probe.h"

namespace ddpg {

namespace {

const std::vector<std::string> kEpisodeColumns = {"episode", "total_steps", "return", "length", "eps",
                                                  "critic_loss", "actor_loss", "mean_q", "updates", "wall_s"};
const std::vector<std::string> kEvalColumns = {"after_episode", "total_steps", "test_episode",
                                               "return", "length", "terminated"};
const std::vector<std::string> kProbeColumns = {"episode", "total_steps", "td_mse", "q_mean", "q_policy"};

}  // namespace

RunDirectory RunDirectory::create(const std::string& dir, const Config& config) {
  RunDirectory d(dir);
  d.write_config(config);
  d.episodes_ = CsvWriter(d.path("episodes.csv"), kEpisodeColumns);
  d.evals_ = CsvWriter(d.path("eval.csv"), kEvalColumns);
  if (config.critic_probe > 0) d.probes_ = CsvWriter(d.path("probe.csv"), kProbeColumns);
  return d;
}

RunDirectory RunDirectory::reopen(const std::string& dir) { return RunDirectory(dir); }

void RunDirectory::write_config(const Config& config) {
  write_file_atomically(path("config.toml"), to_toml(config));
  tensorboard_on_ = config.tensorboard;
}

std::string RunDirectory::path(const std::string& name) const { return (std::filesystem::path(dir_) / name).string(); }

void RunDirectory::record_episode(const EpisodeRecord& r) {
  const double nan = std::nan("");
  const bool any = r.stats.updates > 0;
  episodes_.row({std::to_string(r.episode), std::to_string(r.total_steps), format_number(r.episode_return),
                 std::to_string(r.length), format_number(r.eps), format_number(any ? r.stats.critic_loss : nan),
                 format_number(any ? r.stats.actor_loss : nan), format_number(any ? r.stats.mean_q : nan),
                 std::to_string(r.stats.updates), fmt::format("{:.3f}", r.wall_seconds)});
  if (!tensorboard_on_) return;
  // CleanRL's names and x axis (global_step: env steps), so that its runs and ours lay over each other.
  // Its losses are logged every 100 steps; here they are the episode's means, at the episode's end.
  if (!tensorboard_) tensorboard_ = std::make_shared<EventFileWriter>(path("tensorboard"));
  tensorboard_->scalar("charts/episodic_return", r.total_steps, r.episode_return);
  tensorboard_->scalar("charts/episodic_length", r.total_steps, r.length);
  if (r.wall_seconds > 0) tensorboard_->scalar("charts/SPS", r.total_steps, r.total_steps / r.wall_seconds);
  if (!any) return;
  tensorboard_->scalar("losses/qf1_loss", r.total_steps, r.stats.critic_loss);
  tensorboard_->scalar("losses/qf1_values", r.total_steps, r.stats.mean_q);
  if (!std::isnan(r.stats.actor_loss)) tensorboard_->scalar("losses/actor_loss", r.total_steps, r.stats.actor_loss);
}

void RunDirectory::record_test_episode(int after_episode, std::int64_t total_steps, int test_episode,
                                       const EpisodeResult& r) {
  evals_.row({std::to_string(after_episode), std::to_string(total_steps), std::to_string(test_episode),
              format_number(r.total_reward), std::to_string(r.length), r.reached_terminal ? "1" : "0"});
  if (!tensorboard_on_) return;
  if (!tensorboard_) tensorboard_ = std::make_shared<EventFileWriter>(path("tensorboard"));
  tensorboard_->scalar("eval/episodic_return", total_steps, r.total_reward);  // noise-free: apart from charts/
}

void RunDirectory::record_probe(int episode, std::int64_t total_steps, const ProbeStats& p) {
  probes_.row({std::to_string(episode), std::to_string(total_steps), format_number(p.td_mse), format_number(p.q_mean),
               format_number(p.q_policy)});
}

CheckpointPart RunDirectory::checkpoint_part() {
  return {"run_files",
          [this](torch::serialize::OutputArchive& a) {
            a.write("episodes_csv_bytes", c10::IValue(episodes_.offset()));
            a.write("eval_csv_bytes", c10::IValue(evals_.offset()));
            if (probes_.is_open()) a.write("probe_csv_bytes", c10::IValue(probes_.offset()));
          },
          [this](torch::serialize::InputArchive& a) {
            c10::IValue episodes, evals;
            a.read("episodes_csv_bytes", episodes);
            a.read("eval_csv_bytes", evals);
            episodes_ = CsvWriter::reopen(path("episodes.csv"), episodes.toInt());
            evals_ = CsvWriter::reopen(path("eval.csv"), evals.toInt());
            c10::IValue probes;  // runs with a critic probe
            if (a.try_read("probe_csv_bytes", probes)) probes_ = CsvWriter::reopen(path("probe.csv"), probes.toInt());
          }};
}

void RunDirectory::finish(const AgentState& agent, const ActionMap& actions, const PolicyMetadata& metadata,
                          const RunSummary& summary) {
  agent.save(path("agent.pt"));
  export_actor(agent.actor(), actions, metadata, path("actor.pt"));
  write_run_summary(dir_, summary);
}

void RunDirectory::save_best(const AgentState& agent, const ActionMap& actions, const PolicyMetadata& metadata) {
  agent.save(path("agent_best.pt"));
  export_actor(agent.actor(), actions, metadata, path("actor_best.pt"));
}

}  // namespace ddpg
