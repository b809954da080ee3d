#include "ddpg/base/config.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <variant>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"

namespace ddpg {
namespace {

using Member = std::variant<std::string Config::*, std::uint64_t Config::*, int Config::*, std::int64_t Config::*,
                            double Config::*, bool Config::*, std::vector<std::int64_t> Config::*>;

struct Field {
  const char* key;
  Member member;
  const char* help;
  const char* source;
};

// Every key, once: its meaning and where its default comes from. Defaults
// themselves are Config's member initializers (the report) and paper_preset().
const std::vector<Field>& fields() {
  static const std::vector<Field> table = {
      {"preset", &Config::preset, "base values: report, paper or cleanrl (other keys override it)", "-"},
      {"env", &Config::env, "environment id (ddpg env list)", "report: Pendulum-v1 or MountainCarContinuous-v0"},
      {"seed", &Config::seed, "seed of every random stream (envs, noise, sampling, init)", "report main.py: 1024"},
      {"device", &Config::device, "cpu, cuda, cuda:N or auto", "report: --cuda off"},
      {"threads", &Config::threads, "LibTorch intra-op threads (1 is fastest for these nets)", "measured, BENCHMARKS.md"},
      {"engine", &Config::engine, "update path: auto (the CPU engine where it applies) or reference (autograd)", "ours: cpu_engine.h"},
      {"cuda_graphs", &Config::cuda_graphs, "on CUDA, replay the batched update and acting as CUDA graphs (false: run them eagerly)", "ours: cuda_graph.h"},
      {"fused_optimizer", &Config::fused_optimizer, "on CUDA, each network's Adam step and soft update as one kernel over its parameters, rounding as the ATen ops do (false: as ATen ops, about 30 kernels)", "ours: cuda_kernels.h"},
      {"fused_batch_norm", &Config::fused_batch_norm, "on CUDA, each batch norm layer of a group's agents as one torch::batch_norm over their features side by side, rounding as LibTorch's batch norm (false: written out per agent, about 20 kernels a layer)", "ours: batched_ddpg.h"},
      {"test_actor", &Config::test_actor, "what the noise-free tests act through: exported (each run's TorchScript policy, as ddpg eval runs it), batched (the group's actor, all due runs' test steps at once), background (a copy of each run's actor on the CPU engine, the exported policy's ops, played on threads of their own while the group trains on) or auto (batched on CUDA, else exported)", "ours: trainer.cpp"},
      {"test_episodes_at_once", &Config::test_episodes_at_once, "batched tests: how many of a run's test episodes play at once, each on a test env of its own (1: one after another); each episode starts from its own seed, so the episodes are the same either way", "ours: batched_tests.cpp"},
      {"regroup_tail", &Config::regroup_tail, "a batched group whose runs are half done goes on as a group of the unfinished ones (each run's bytes as before on the CPU; on CUDA the smaller batch may round differently)", "ours: agents.h"},
      {"episodes", &Config::episodes, "training episodes after the warm-up (the budget unless total_timesteps > 0)", "report main.py --episode 100 (figures: 300)"},
      {"total_timesteps", &Config::total_timesteps, "> 0: the budget in env steps, warm-up included; episodes is then unused", "CleanRL ddpg_continuous_action.py total_timesteps 1e6"},
      {"warmup_episodes", &Config::warmup_episodes, "episodes of uniform random actions, stored, no updates", "report main.py --warm-episode 2"},
      {"warmup_steps", &Config::warmup_steps, "> 0 (with warmup_episodes 0): env steps 0..N-1 take uniform random actions; updates after step N", "CleanRL learning_starts 25e3"},
      {"test_episodes", &Config::test_episodes, "noise-free test episodes at each evaluation", "report main.py --test-episode 10"},
      {"test_every", &Config::test_every, "evaluate every K training episodes (0: only at the end)", "ours"},
      {"test_every_steps", &Config::test_every_steps, "> 0: also evaluate every N env steps (warm-up included), mid-episode where it falls; 0: by episodes only", "Fujimoto et al. 2018 (TD3) main.py eval_freq 5e3"},
      {"final_test_episodes", &Config::final_test_episodes, "> 0: noise-free test episodes of the final evaluation (0: test_episodes), so a run's final return measures its policy more than its test starts", "ours"},
      {"checkpoint_every", &Config::checkpoint_every, "write a checkpoint every K training episodes (0: only at the end)", "ours"},
      {"keep_checkpoints", &Config::keep_checkpoints, "how many recent checkpoints to keep", "ours"},
      {"keep_best", &Config::keep_best, "also keep the policy of the best test mean: agent_best.pt, actor_best.pt", "ours"},
      {"tensorboard", &Config::tensorboard, "also write TensorBoard event files into RUN/tensorboard/ as training goes, with CleanRL's scalar names (charts/episodic_return, charts/SPS, losses/qf1_loss, losses/actor_loss, losses/qf1_values)", "CleanRL's SummaryWriter"},
      {"critic_probe", &Config::critic_probe, "> 0: after every training episode, the critic's TD error and Q on the run's first N transitions (its warm-up, which the replay memory overwrites first): probe.csv", "ours"},
      {"actor_hidden", &Config::actor_hidden, "actor hidden layer sizes, any number of layers", "report model.py [256, 64]; paper [400, 300]"},
      {"critic_hidden", &Config::critic_hidden, "critic hidden layer sizes, any number of layers", "report model.py [256, 64]; paper [400, 300]"},
      {"critic_action_layer", &Config::critic_action_layer, "layer where the action enters the critic (1: its input; up to its output layer)", "report: 1; paper: 2"},
      {"final_layer_init", &Config::final_layer_init, "U(+-x) init of both final layers; 0 = PyTorch default", "report: 0; paper: 3e-3"},
      {"batch_norm", &Config::batch_norm, "batch normalization of the state input, every actor layer's input and the critic's up to the action", "paper sec. 3 and 7; report: none"},
      {"target_batch_norm", &Config::target_batch_norm, "the target networks normalize with their running statistics (soft-updated, eval mode) or each minibatch's (batch, train mode)", "ours (the paper does not say)"},
      {"gamma", &Config::gamma, "discount factor", "report: 0.95; paper: 0.99"},
      {"tau", &Config::tau, "soft target update rate", "report: 0.01; paper: 0.001"},
      {"batch_size", &Config::batch_size, "minibatch size N", "report: 256; paper: 64"},
      {"buffer_size", &Config::buffer_size, "replay capacity (transitions)", "report: 10000; paper: 1e6"},
      {"actor_lr", &Config::actor_lr, "Adam learning rate of the actor", "report: 1e-3; paper: 1e-4"},
      {"critic_lr", &Config::critic_lr, "Adam learning rate of the critic", "report: 1e-3; paper: 1e-3"},
      {"critic_weight_decay", &Config::critic_weight_decay, "L2 weight decay of the critic (Adam)", "report: 0; paper: 1e-2"},
      {"mask_terminals", &Config::mask_terminals, "y = r at true terminals (bootstrap through truncations)", "report: false (never masks); correct: true"},
      {"policy_frequency", &Config::policy_frequency, "the actor and both targets update on env steps t with t % N == 0 (the critic on every step)", "report: 1; CleanRL policy_frequency 2 (TD3's delay)"},
      {"replay_with_replacement", &Config::replay_with_replacement, "draw a minibatch's indices with replacement", "report: false (random.sample); CleanRL: true (SB3's ReplayBuffer)"},
      {"noise", &Config::noise, "exploration noise: ou or gauss", "report --noise OU / Gauss"},
      {"ou_theta", &Config::ou_theta, "OU mean reversion theta", "report model.py: 0.15; paper 0.15"},
      {"ou_sigma", &Config::ou_sigma, "OU scale sigma", "report model.py: 0.2; paper 0.2"},
      {"ou_mu", &Config::ou_mu, "OU mean mu", "report model.py: 0"},
      {"ou_dt", &Config::ou_dt, "OU time step dt", "report: 1 (implicit); SB3/baselines: 1e-2"},
      {"ou_reset", &Config::ou_reset, "reset OU to mu: never or episode", "report: never"},
      {"gauss_sigma", &Config::gauss_sigma, "std of the Gaussian noise", "report model.py: 0.2"},
      {"eps_start", &Config::eps_start, "noise weight eps at training episode 0", "report main.py --eps 0.9"},
      {"eps_decay", &Config::eps_decay, "eps multiplier per training episode", "report main.py --eps-decay 0.95"},
      {"eps_min", &Config::eps_min, "floor of eps", "report main.py --eps-min 0.05"},
      {"scale_actions", &Config::scale_actions, "map the actor's tanh output to the env's action bounds", "report: false (unscaled); correct: true"},
      {"clip_actions", &Config::clip_actions, "clip the noisy action to the bounds before stepping/storing", "report: false (clip result discarded); correct: true"},
  };
  return table;
}

const Field* find_field(const std::string& key) {
  for (const auto& f : fields())
    if (key == f.key) return &f;
  return nullptr;
}

std::string known_keys() {
  std::string s;
  for (const auto& f : fields()) s += (s.empty() ? "" : ", ") + std::string(f.key);
  return s;
}

// Sets t[key] to one field's value as TOML.
void insert_value(toml::table& t, const char* key, const Config& c, const Member& m) {
  std::visit(
      [&](auto member) {
        const auto& v = c.*member;
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, std::vector<std::int64_t>>) {
          toml::array a;
          for (auto x : v) a.push_back(x);
          t.insert_or_assign(key, std::move(a));
        } else if constexpr (std::is_same_v<T, std::uint64_t> || std::is_same_v<T, int> ||
                             std::is_same_v<T, std::int64_t>) {
          t.insert_or_assign(key, static_cast<std::int64_t>(v));
        } else {
          t.insert_or_assign(key, v);
        }
      },
      m);
}

// toml++'s formatter with basic ("double-quoted") strings, as TOML is most often written.
constexpr auto kTomlFlags = toml::toml_formatter::default_flags & ~toml::format_flags::allow_literal_strings;

std::string toml_text(const toml::node& n) {
  std::ostringstream os;
  os << toml::toml_formatter{n, kTomlFlags};
  return os.str();
}

std::string value_text(const Config& c, const Member& m) {
  toml::table t;
  insert_value(t, "v", c, m);
  return toml_text(*t.get("v"));
}

[[noreturn]] void bad_type(const std::string& key, const std::string& source, const char* expected) {
  throw UsageError(fmt::format("{}: key '{}' must be {}", source, key, expected));
}

// Sets one field from a TOML node, checking its type.
void set_from_node(Config& c, const Field& f, const toml::node& node, const std::string& source) {
  const std::string key = f.key;
  std::visit(
      [&](auto member) {
        auto& v = c.*member;
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, std::string>) {
          if (!node.is_string()) bad_type(key, source, "a string");
          v = *node.value<std::string>();
        } else if constexpr (std::is_same_v<T, bool>) {
          if (!node.is_boolean()) bad_type(key, source, "true or false");
          v = *node.value<bool>();
        } else if constexpr (std::is_same_v<T, double>) {
          if (!node.is_number()) bad_type(key, source, "a number");
          v = *node.value<double>();
        } else if constexpr (std::is_same_v<T, std::vector<std::int64_t>>) {
          const toml::array* arr = node.as_array();
          if (!arr) bad_type(key, source, "an array of integers, e.g. [256, 64]");
          std::vector<std::int64_t> out;
          for (const auto& e : *arr) {
            if (!e.is_integer()) bad_type(key, source, "an array of integers, e.g. [256, 64]");
            out.push_back(*e.value<std::int64_t>());
          }
          v = out;
        } else {
          if (!node.is_integer()) bad_type(key, source, "an integer");
          const std::int64_t x = *node.value<std::int64_t>();
          if constexpr (std::is_same_v<T, std::int64_t>) {
            v = x;
          } else if constexpr (std::is_same_v<T, std::uint64_t>) {
            if (x < 0) bad_type(key, source, "a non-negative integer");
            v = static_cast<std::uint64_t>(x);
          } else {
            if (x < INT32_MIN || x > INT32_MAX) bad_type(key, source, "a 32-bit integer");
            v = static_cast<int>(x);
          }
        }
      },
      f.member);
}

toml::table parse_toml(const std::string& text, const std::string& source) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& where = e.source().begin;
    throw UsageError(fmt::format("{}:{}:{}: invalid TOML: {}", source, where.line, where.column,
                                 e.description()));
  }
}

}  // namespace

bool Config::operator==(const Config& other) const {
  for (const auto& f : fields())
    if (value_text(*this, f.member) != value_text(other, f.member)) return false;
  return true;
}

double EpsilonSchedule::operator()(int episode) const {
  return std::max(minimum, start * std::pow(decay, episode));
}

Config report_preset() { return Config{}; }

Config paper_preset() {
  Config c;
  c.preset = "paper";
  c.actor_hidden = {400, 300};
  c.critic_hidden = {400, 300};
  c.critic_action_layer = 2;
  c.final_layer_init = 3e-3;
  c.batch_norm = true;
  c.gamma = 0.99;
  c.tau = 0.001;
  c.batch_size = 64;
  c.buffer_size = 1000000;
  c.actor_lr = 1e-4;
  c.critic_lr = 1e-3;
  c.critic_weight_decay = 1e-2;
  // The paper's algorithm has none of the report code's quirks.
  c.mask_terminals = true;
  c.scale_actions = true;
  c.clip_actions = true;
  return c;
}

// CleanRL's ddpg_continuous_action.py (vwxyzjn/cleanrl at fe8d8a03; line numbers there):
// Args (lines 47-64), QNetwork and Actor (82-115), Adam (157-158), the loop (172-229).
Config cleanrl_preset() {
  Config c;
  c.preset = "cleanrl";
  c.total_timesteps = 1000000;        // total_timesteps = 1000000 (line 47)
  c.episodes = 0;                     // the budget is in steps
  c.warmup_episodes = 0;
  c.warmup_steps = 25000;             // learning_starts = 25e3 (61): random actions before, updates after (174, 204)
  c.actor_hidden = {256, 256};        // Actor: fc1, fc2 256, fc_mu, tanh (100-114)
  c.critic_hidden = {256, 256};       // QNetwork: fc1(obs + act, 256), fc2, fc3 (85-93)
  c.critic_action_layer = 1;          // torch.cat([x, a], 1) before fc1 (90)
  c.final_layer_init = 0.0;           // PyTorch's default init
  c.gamma = 0.99;                     // (53)
  c.tau = 0.005;                      // (55)
  c.batch_size = 256;                 // (57)
  c.buffer_size = 1000000;            // buffer_size = int(1e6) (51)
  c.actor_lr = 3e-4;                  // learning_rate = 3e-4 for both optimizers (49, 157-158)
  c.critic_lr = 3e-4;
  c.critic_weight_decay = 0.0;
  c.mask_terminals = true;            // (1 - dones) with dones = terminations (198, 209; handle_timeout_termination=False)
  c.policy_frequency = 2;             // policy_frequency = 2 (63): actor and targets when global_step % 2 == 0 (219-229)
  c.replay_with_replacement = true;   // cleanrl_utils' SB3 ReplayBuffer samples indices with replacement
  c.noise = "gauss";                  // actor(obs) + N(0, action_scale * exploration_noise) (178-179)
  c.gauss_sigma = 0.1;                // exploration_noise = 0.1 (59), in the actor's [-1, 1] units
  c.eps_start = 1.0;                  // no decay
  c.eps_decay = 1.0;
  c.eps_min = 0.0;
  c.scale_actions = true;             // tanh * action_scale + action_bias (115)
  c.clip_actions = true;              // .clip(low, high) (180)
  c.checkpoint_every = 100;           // a 1e6 replay memory makes each checkpoint ~170 MB on the MuJoCo tasks
  return c;
}

Config preset(const std::string& name) {
  if (name == "report") return report_preset();
  if (name == "paper") return paper_preset();
  if (name == "cleanrl") return cleanrl_preset();
  throw UsageError("unknown preset '" + name + "' (known: report, paper, cleanrl)");
}

void apply_toml(Config& config, const std::string& toml_text, const std::string& source) {
  const toml::table table = parse_toml(toml_text, source);
  if (const auto* p = table.get("preset")) {
    if (!p->is_string()) bad_type("preset", source, "a string");
    try {
      config = preset(*p->value<std::string>());
    } catch (const UsageError& e) {
      throw UsageError(source + ": key 'preset': " + e.what());
    }
  }
  for (const auto& [key, node] : table) {
    const std::string k(key.str());
    const Field* f = find_field(k);
    if (!f) throw UsageError(fmt::format("{}: unknown key '{}' (known keys: {})", source, k, known_keys()));
    set_from_node(config, *f, node, source);
  }
}

Config load_config_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError("cannot read config file '" + path + "': " + std::strerror(errno));
  std::stringstream buffer;
  buffer << in.rdbuf();
  Config c;
  apply_toml(c, buffer.str(), path);
  validate(c, path);
  return c;
}

void check_overrides_take_effect(const Config& config, const std::vector<std::string>& assignments) {
  const auto key_of = [](const std::string& a) { return a.substr(0, a.find('=')); };
  bool steps_set = false;  // the user's own step budget beside it: both are theirs to give
  for (const auto& a : assignments) steps_set = steps_set || key_of(a) == "total_timesteps";
  for (const auto& a : assignments)
    if (key_of(a) == "episodes" && config.total_timesteps > 0 && !steps_set)
      throw UsageError(fmt::format("--set {}: has no effect, total_timesteps = {} makes the budget env steps; set "
                                   "total_timesteps instead (or also total_timesteps=0 to train by episodes)",
                                   a, config.total_timesteps));
}

void apply_override(Config& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw UsageError("--set '" + assignment + "': expected key=value");
  const std::string key = assignment.substr(0, eq);
  std::string value = assignment.substr(eq + 1);
  const Field* f = find_field(key);
  if (!f) throw UsageError(fmt::format("--set: unknown key '{}' (known keys: {})", key, known_keys()));
  // Bare words and lists are accepted: ou -> "ou", 256,64 -> [256, 64].
  const bool is_string_field = std::holds_alternative<std::string Config::*>(f->member);
  const bool is_list_field = std::holds_alternative<std::vector<std::int64_t> Config::*>(f->member);
  toml::table t;
  if (is_string_field && (value.empty() || (value.front() != '"' && value.front() != '\''))) {
    t.insert("v", value);
  } else {
    if (is_list_field && (value.empty() || value.front() != '[')) value = "[" + value + "]";
    t = parse_toml("v = " + value, "--set " + key);
  }
  const toml::node& node = *t.get("v");
  if (key == "preset") {
    if (!node.is_string()) bad_type("preset", "--set", "a string");
    config = preset(*node.value<std::string>());
    return;
  }
  set_from_node(config, *f, node, "--set");
}

void validate(const Config& c, const std::string& source) {
  auto fail = [&](const std::string& key, const std::string& what) {
    throw UsageError(fmt::format("{}: key '{}' {}", source, key, what));
  };
  if (!is_registered_env(c.env)) {
    std::string known;
    for (const auto& id : registered_env_ids()) known += (known.empty() ? "" : ", ") + id;
    fail("env", "names an unknown environment '" + c.env + "' (known: " + known + ")");
  }
  if (c.preset != "report" && c.preset != "paper" && c.preset != "cleanrl") fail("preset", "must be report, paper or cleanrl");
  if (c.threads < 1) fail("threads", "must be >= 1");
  if (c.engine != "auto" && c.engine != "reference") fail("engine", "must be auto or reference, not '" + c.engine + "'");
  if (c.test_episodes_at_once < 1) fail("test_episodes_at_once", "must be >= 1");
  if (c.test_actor != "auto" && c.test_actor != "exported" && c.test_actor != "batched" && c.test_actor != "background")
    fail("test_actor", "must be auto, exported, batched or background, not '" + c.test_actor + "'");
  if (c.total_timesteps < 0) fail("total_timesteps", "must be >= 0 (0: the budget is episodes)");
  if (c.total_timesteps == 0 && c.episodes < 1) fail("episodes", "must be >= 1 (or set total_timesteps)");
  if (c.episodes < 0) fail("episodes", "must be >= 0");
  if (c.warmup_episodes < 0) fail("warmup_episodes", "must be >= 0");
  if (c.warmup_steps < 0) fail("warmup_steps", "must be >= 0");
  if (c.warmup_steps > 0 && c.warmup_episodes > 0)
    fail("warmup_steps", "and warmup_episodes cannot both be > 0 (a warm-up of steps or of whole episodes)");
  if (c.policy_frequency < 1) fail("policy_frequency", "must be >= 1");
  if (c.test_episodes < 0) fail("test_episodes", "must be >= 0");
  if (c.test_every < 0) fail("test_every", "must be >= 0");
  if (c.test_every_steps < 0) fail("test_every_steps", "must be >= 0");
  if (c.final_test_episodes < 0) fail("final_test_episodes", "must be >= 0 (0: test_episodes)");
  if (c.critic_probe < 0) fail("critic_probe", "must be >= 0 (0: no probe)");
  if (c.checkpoint_every < 0) fail("checkpoint_every", "must be >= 0");
  if (c.keep_checkpoints < 1) fail("keep_checkpoints", "must be >= 1");
  for (auto [key, hidden] : {std::pair{"actor_hidden", &c.actor_hidden}, std::pair{"critic_hidden", &c.critic_hidden}})
    for (auto h : *hidden)
      if (h < 1) fail(key, "sizes must be >= 1");
  // The action joins the critic at one of its layers: the first (the report's) up to its output layer.
  const int critic_layers = static_cast<int>(c.critic_hidden.size()) + 1;
  if (c.critic_action_layer < 1 || c.critic_action_layer > critic_layers)
    fail("critic_action_layer", fmt::format("must be a layer of the critic: 1 to {} (its {} hidden layers and the output)",
                                            critic_layers, critic_layers - 1));
  if (!(c.final_layer_init >= 0 && c.final_layer_init < 1)) fail("final_layer_init", "must be in [0, 1)");
  if (c.target_batch_norm != "running" && c.target_batch_norm != "batch")
    fail("target_batch_norm", "must be running or batch, not '" + c.target_batch_norm + "'");
  if (!(c.gamma >= 0 && c.gamma <= 1)) fail("gamma", "must be in [0, 1]");
  if (!(c.tau > 0 && c.tau <= 1)) fail("tau", "must be in (0, 1]");
  if (c.buffer_size < 1) fail("buffer_size", "must be >= 1");
  if (c.batch_size < 1) fail("batch_size", "must be >= 1");
  if (c.batch_norm && c.batch_size < 2)  // LibTorch refuses it in train mode; the fast paths would divide by zero
    fail("batch_size", "must be >= 2 with batch_norm = true (one row has no variance to normalize by)");
  if (c.batch_size > c.buffer_size) fail("batch_size", fmt::format("({}) must not exceed buffer_size ({})", c.batch_size, c.buffer_size));
  if (!(c.actor_lr > 0 && std::isfinite(c.actor_lr))) fail("actor_lr", "must be > 0");
  if (!(c.critic_lr > 0 && std::isfinite(c.critic_lr))) fail("critic_lr", "must be > 0");
  if (!(c.critic_weight_decay >= 0 && std::isfinite(c.critic_weight_decay))) fail("critic_weight_decay", "must be >= 0");
  if (c.noise != "ou" && c.noise != "gauss") fail("noise", "must be ou or gauss, not '" + c.noise + "'");
  if (!(c.ou_theta >= 0 && std::isfinite(c.ou_theta))) fail("ou_theta", "must be >= 0");
  if (!(c.ou_sigma >= 0 && std::isfinite(c.ou_sigma))) fail("ou_sigma", "must be >= 0");
  if (!std::isfinite(c.ou_mu)) fail("ou_mu", "must be finite");
  if (!(c.ou_dt > 0 && std::isfinite(c.ou_dt))) fail("ou_dt", "must be > 0");
  if (c.ou_reset != "never" && c.ou_reset != "episode") fail("ou_reset", "must be never or episode");
  if (!(c.gauss_sigma >= 0 && std::isfinite(c.gauss_sigma))) fail("gauss_sigma", "must be >= 0");
  if (!(c.eps_start >= 0 && std::isfinite(c.eps_start))) fail("eps_start", "must be >= 0");
  if (!(c.eps_decay > 0 && c.eps_decay <= 1)) fail("eps_decay", "must be in (0, 1]");
  if (!(c.eps_min >= 0 && std::isfinite(c.eps_min))) fail("eps_min", "must be >= 0");
}

std::vector<std::string> differing_keys(const Config& a, const Config& b) {
  std::vector<std::string> keys;
  for (const auto& f : fields())
    if (value_text(a, f.member) != value_text(b, f.member)) keys.push_back(f.key);
  return keys;
}

const std::vector<std::string>& resume_changeable_keys() {
  static const std::vector<std::string> keys = {
      "episodes", "total_timesteps", "checkpoint_every", "keep_checkpoints", "device",     "tensorboard",
      "threads",  "engine",          "cuda_graphs",      "fused_optimizer",  "fused_batch_norm", "regroup_tail",
      "test_actor", "test_episodes_at_once"};
  return keys;
}

bool resume_may_change(const std::string& key) {
  const auto& keys = resume_changeable_keys();
  return std::find(keys.begin(), keys.end(), key) != keys.end();
}

std::string value_text(const Config& c, const std::string& key) {
  const Field* f = find_field(key);
  if (!f) throw UsageError(fmt::format("unknown config key '{}'", key));
  return value_text(c, f->member);
}

bool is_list_key(const std::string& key) {
  const Field* f = find_field(key);
  return f && std::holds_alternative<std::vector<std::int64_t> Config::*>(f->member);
}

std::string to_toml(const Config& c) {
  toml::table t;
  for (const auto& f : fields()) insert_value(t, f.key, c, f.member);
  return toml_text(t) + "\n";
}

std::string config_reference() {
  const Config report = report_preset();
  const Config paper = paper_preset();
  const Config cleanrl = cleanrl_preset();
  std::string s = "| key | report (default) | paper | cleanrl | meaning | source |\n| --- | --- | --- | --- | --- | --- |\n";
  for (const auto& f : fields()) {
    s += fmt::format("| `{}` | {} | {} | {} | {} | {} |\n", f.key, value_text(report, f.member),
                     value_text(paper, f.member), value_text(cleanrl, f.member), f.help, f.source);
  }
  return s;
}

}  // namespace ddpg
