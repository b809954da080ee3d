// A run's checkpoints: every part of its state (checkpoint.h), its progress as JSON.
#include <filesystem>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "ddpg/base/errors.h"
#include "run.h"

namespace ddpg {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Progress, episode, in_episode, env_seeded, total_steps, warmup_steps,
                                                episode_return, episode_length, eps, wall_seconds, final_returns,
                                                observation, config_toml, best_test_mean, best_after_episode,
                                                best_total_steps)

void refuse_changes(const Config& original, const Config& now, const std::string& what) {
  for (const auto& key : differing_keys(original, now)) {
    if (resume_may_change(key)) continue;
    const auto& keys = resume_changeable_keys();
    throw UsageError(fmt::format("cannot resume {} with a different '{}' (the run has {}); only {} and {} may change",
                                 what, key, value_text(original, key),
                                 fmt::join(keys.begin(), keys.end() - 1, ", "), keys.back()));
  }
}

ReplayCheckpoint& Run::replay_checkpoint(Agents& agents) {
  if (!replay_checkpoint_) replay_checkpoint_ = std::make_unique<ReplayCheckpoint>(agents.replay(index_));
  return *replay_checkpoint_;
}

// A snapshot of everything now (the agent copied out, the replay memory's new transitions copied), written
// by the writer: the new replay segment, then the checkpoint and its manifest.
void Run::save_checkpoint(Agents& agents) {
  settle_test(/*wait=*/true);  // a checkpoint holds no test still playing: a resume replays from it
  ReplayCheckpoint& replay = replay_checkpoint(agents);
  auto snapshot = std::make_shared<ReplayCheckpoint::Snapshot>(replay.snapshot());
  std::shared_ptr<torch::serialize::OutputArchive> archive = checkpoint_archive(checkpoint_parts(agents, snapshot.get()));
  const std::string dir = (std::filesystem::path(files_.dir()) / "checkpoints").string();
  const std::int64_t steps = p_.total_steps;
  const int keep = config_.keep_checkpoints;
  last_checkpoint_ = (std::filesystem::path(dir) / fmt::format("checkpoint-{:012d}.pt", steps)).string();
  write([&replay, snapshot, archive, dir, steps, keep] {
    store_checkpoint_archive(*archive, dir, steps, keep, replay.write_segment(*snapshot, dir));
  });
}

void Run::load_checkpoint(const std::string& file, Agents& agents, const torch::Device& device) {
  loading_from_ = file;
  replay_checkpoint(agents);
  read_checkpoint(file, checkpoint_parts(agents, nullptr), device);
  last_checkpoint_ = file;
}

std::vector<CheckpointPart> Run::checkpoint_parts(Agents& agents, const ReplayCheckpoint::Snapshot* replay) {
  return {
      {"progress",
       [this](torch::serialize::OutputArchive& a) {
         Progress p = p_;
         p.wall_seconds = wall_seconds();
         p.config_toml = to_toml(config_);
         a.write("json", c10::IValue(nlohmann::json(p).dump()));
       },
       [this](torch::serialize::InputArchive& a) {
         c10::IValue json;
         a.read("json", json);
         Progress p = nlohmann::json::parse(json.toStringRef()).get<Progress>();
         // The checkpoint's own config, not only config.toml (which a person may have edited).
         Config saved;
         apply_toml(saved, p.config_toml, "the checkpoint");
         refuse_changes(saved, config_, "from '" + loading_from_ + "'");
         if (p.observation.size() != env_->observation_size())
           throw Error("the checkpoint's observation has the wrong size");
         p_ = std::move(p);
         wall_before_ = p_.wall_seconds;
         t0_ = Clock::now();
       }},
      agents.agent_part(index_),
      {"replay", [replay](torch::serialize::OutputArchive& a) { ReplayCheckpoint::write_part(*replay, a); },
       [this](torch::serialize::InputArchive& a) {
         replay_checkpoint_->restore(a, std::filesystem::path(loading_from_).parent_path().string(),
                                     checkpoint_needs(loading_from_));
       }},
      {"noise", [this](torch::serialize::OutputArchive& a) { noise_->save(a); },
       [this](torch::serialize::InputArchive& a) { noise_->load(a); }},
      env_part("train_env", *env_),
      rng_part("warmup_rng", warmup_rng_),
      rng_part("noise_rng", noise_rng_),
      rng_part("sampling_rng", sampling_rng_),
      torch_rng_part(),
      files_.checkpoint_part(),
      probe_part(),
  };
}

// critic_probe's transitions; checkpoints from before it lack the part (an empty probe).
CheckpointPart Run::probe_part() {
  CheckpointPart part{"probe",
                      [this](torch::serialize::OutputArchive& a) {
                        a.write("rows", torch::tensor(probe_, torch::kFloat32), /*is_buffer=*/true);
                      },
                      [this](torch::serialize::InputArchive& a) {
                        torch::Tensor rows;
                        a.read("rows", rows, /*is_buffer=*/true);
                        const auto t = rows.to(torch::kCPU).contiguous();
                        probe_.assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
                      }};
  part.optional = true;
  return part;
}

}  // namespace ddpg
