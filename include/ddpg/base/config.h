#pragma once
// Every hyperparameter of a training run, with its default and its source.
//
// The defaults are the "report" preset: exactly what the report's PyTorch
// code (main.py / model.py of DDPG-RL-final) does. paper_preset() gives the
// setup of Lillicrap et al. 2015, cleanrl_preset() CleanRL's
// ddpg_continuous_action.py. Every key is documented in config.cpp's
// field table (shown by `ddpg train --help-config`); config files are flat
// TOML with those keys; `--set key=value` overrides on the command line.
#include <cstdint>
#include <string>
#include <vector>

namespace ddpg {

struct Config {
  std::string preset = "report";
  std::string env = "Pendulum-v1";
  std::uint64_t seed = 1024;
  std::string device = "cpu";
  int threads = 1;
  std::string engine = "auto";  // auto: the CPU engine where it applies (cpu_engine.h); reference
  bool cuda_graphs = true;      // on CUDA: the batched update and acting replayed as CUDA graphs (cuda_graph.h)
  bool fused_optimizer = true;  // on CUDA: Adam and the soft update one kernel each (src/agent/cuda_kernels.cu)
  bool fused_batch_norm = true;  // on CUDA: each batch norm layer of a group one torch::batch_norm (batched_ddpg.h)
  bool regroup_tail = true;     // a batched group goes on as a smaller one once half its runs are done
  // The noise-free tests act through: "exported" (each run's TorchScript policy, as `ddpg eval` runs it),
  // "batched" (the group's actor, every due run's test steps at once) or "auto" (batched on CUDA).
  std::string test_actor = "auto";
  // Batched tests: how many of a run's test episodes play at once, each on a test env of its own.
  int test_episodes_at_once = 16;

  // Budget
  int episodes = 100;
  std::int64_t total_timesteps = 0;  // > 0: the budget in env steps, warm-up included (episodes unused)
  int warmup_episodes = 2;
  int warmup_steps = 0;  // > 0: the first N env steps take random actions (CleanRL's learning_starts)
  int test_episodes = 10;
  int test_every = 10;
  // > 0: also evaluate every N env steps (warm-up included), mid-episode where it falls, as Fujimoto et
  // al. 2018 evaluate (10 episodes every 5,000 steps); 0: by episodes only.
  std::int64_t test_every_steps = 0;
  int final_test_episodes = 0;  // > 0: the final evaluation's episode count (0: test_episodes)
  int checkpoint_every = 10;  // episodes; 0 = only at the end
  int keep_checkpoints = 2;
  bool keep_best = false;  // also keep the policy with the best noise-free test mean (agent_best.pt, actor_best.pt)
  bool tensorboard = false;  // also write TensorBoard event files (RUN/tensorboard/) with CleanRL's scalar names
  int critic_probe = 0;    // > 0: the critic on the run's first N transitions after each training episode (probe.csv)

  // Networks
  std::vector<std::int64_t> actor_hidden = {256, 64};
  std::vector<std::int64_t> critic_hidden = {256, 64};
  int critic_action_layer = 1;
  double final_layer_init = 0.0;
  bool batch_norm = false;                    // the paper's batch normalization (networks.h)
  std::string target_batch_norm = "running";  // the targets normalize with: running (statistics) or batch

  // DDPG update
  double gamma = 0.95;
  double tau = 0.01;
  int batch_size = 256;
  int buffer_size = 10000;
  double actor_lr = 1e-3;
  double critic_lr = 1e-3;
  double critic_weight_decay = 0.0;
  bool mask_terminals = false;
  int policy_frequency = 1;            // the actor and both targets update on every N-th env step
  bool replay_with_replacement = false;  // minibatch indices drawn with replacement (SB3's buffer)

  // Exploration
  std::string noise = "ou";
  double ou_theta = 0.15;
  double ou_sigma = 0.2;
  double ou_mu = 0.0;
  double ou_dt = 1.0;
  std::string ou_reset = "never";
  double gauss_sigma = 0.2;
  double eps_start = 0.9;
  double eps_decay = 0.95;
  double eps_min = 0.05;

  // Action handling
  bool scale_actions = false;
  bool clip_actions = false;

  bool operator==(const Config& other) const;
  bool operator!=(const Config& other) const { return !(*this == other); }
};

// The noise weight eps_k = max(eps_min, eps_start * decay^k) for training episode k (0-based):
// the report's Fig. 3 (0.9 at k = 0, the floor 0.05 from k = 57).
struct EpsilonSchedule {
  double start, decay, minimum;
  double operator()(int episode) const;
};

Config report_preset();
Config paper_preset();
Config cleanrl_preset();
// Throws UsageError for an unknown name.
Config preset(const std::string& name);

// Applies the keys of a flat TOML table. `source` names the file in errors.
// A `preset` key, if present, is applied first and resets every other key to
// that preset's value. Unknown keys and wrong types are UsageErrors naming
// the key and the source.
void apply_toml(Config& config, const std::string& toml_text, const std::string& source);
Config load_config_file(const std::string& path);
// One `key=value` override (value in TOML syntax or bare: 0.99, true, ou, 256,64).
void apply_override(Config& config, const std::string& assignment);
// Refuses (UsageError, one line) an override that the final config ignores: `episodes` where
// total_timesteps > 0 makes the budget env steps (the cleanrl preset's 1M), so that a user's
// --set episodes=3 is not silently a 1M-step run.
void check_overrides_take_effect(const Config& config, const std::vector<std::string>& assignments);

// Checks ranges and names; throws UsageError naming the key and `source`.
void validate(const Config& config, const std::string& source);

// One key's value as TOML text ("0.95", "\"ou\"", "[256, 64]"); UsageError for an unknown key.
std::string value_text(const Config& config, const std::string& key);
// Whether a key holds a list (actor_hidden, critic_hidden).
bool is_list_key(const std::string& key);

// Keys whose values differ between a and b, in table order.
std::vector<std::string> differing_keys(const Config& a, const Config& b);
// Keys a resumed run may change: budgets, checkpointing, device, threads, how it computes (not what).
const std::vector<std::string>& resume_changeable_keys();
bool resume_may_change(const std::string& key);

// The whole config as TOML, every key, loadable by apply_toml.
std::string to_toml(const Config& config);
// A table of every key: name, default (report / paper), meaning, source.
std::string config_reference();

}  // namespace ddpg
