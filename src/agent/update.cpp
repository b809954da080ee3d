#include "ddpg/agent/update.h"

#include <torch/torch.h>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/cpu_engine.h"
#include "ddpg/agent/reference_update.h"

namespace ddpg {
namespace {

// A group that BatchedDDPG declines: each agent its own state, on its own single-run path, updated in turn.
class EachAlone final : public Update {
 public:
  EachAlone(const std::vector<Config>& configs, std::int64_t obs, std::int64_t act, torch::Device device,
            const UpdateChoice& single) {
    for (const auto& c : configs) {
      states_.push_back(initial_state(c, obs, act, device));
      AgentState& s = *states_.back();
      if (single.path == UpdatePath::kCpuEngine) paths_.push_back(std::make_unique<CpuEngine>(s));
      else paths_.push_back(std::make_unique<ReferenceUpdate>(s));
    }
    row_floats_ = minibatch_row_size(obs, act);
    obs_ = obs;
    act_ = act;
  }
  std::int64_t size() const override { return static_cast<std::int64_t>(paths_.size()); }
  void act(const float* observations, float* actions) override {
    for (std::size_t k = 0; k < paths_.size(); ++k)
      paths_[k]->act(observations + static_cast<std::int64_t>(k) * obs_, actions + static_cast<std::int64_t>(k) * act_);
  }
  void act_rows(const float* observations, float* actions, std::int64_t rows) override {
    for (std::size_t k = 0; k < paths_.size(); ++k) {
      const auto at = static_cast<std::int64_t>(k) * rows;
      paths_[k]->act_rows(observations + at * obs_, actions + at * act_, rows);
    }
  }
  float* minibatch(std::int64_t k) override { return of(k).minibatch(0); }
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor) override {
    for (std::size_t k = 0; k < paths_.size(); ++k)
      if (updating[k]) paths_[k]->update({true}, {actor.empty() || actor[k]});
  }
  UpdateStats take_update_stats(std::int64_t k) override { return of(k).take_update_stats(0); }
  const AgentState& agent(std::int64_t k) override { return of(k).agent(0); }
  void load_agent(std::int64_t k, const AgentState& state) override { of(k).load_agent(0, state); }
  std::string describe() const override {
    return "each run alone, " + (paths_.empty() ? std::string("-") : paths_.front()->describe());
  }

 private:
  Update& of(std::int64_t k) { return *paths_.at(static_cast<std::size_t>(k)); }
  std::vector<std::unique_ptr<AgentState>> states_;
  std::vector<std::unique_ptr<Update>> paths_;
  std::int64_t row_floats_ = 0, obs_ = 0, act_ = 0;
};

// A single agent that owns its state (make_update's single runs).
template <typename Path>
class Owning final : public Update {
 public:
  explicit Owning(std::unique_ptr<AgentState> state) : state_(std::move(state)), path_(*state_) {}
  std::int64_t size() const override { return 1; }
  void act(const float* observations, float* actions) override { path_.act(observations, actions); }
  void act_rows(const float* observations, float* actions, std::int64_t rows) override {
    path_.act_rows(observations, actions, rows);
  }
  float* minibatch(std::int64_t k) override { return path_.minibatch(k); }
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor) override {
    path_.update(updating, actor);
  }
  UpdateStats take_update_stats(std::int64_t k) override { return path_.take_update_stats(k); }
  const AgentState& agent(std::int64_t k) override { return path_.agent(k); }
  void load_agent(std::int64_t k, const AgentState& state) override { path_.load_agent(k, state); }
  std::string describe() const override { return path_.describe(); }

 private:
  std::unique_ptr<AgentState> state_;
  Path path_;
};

}  // namespace

UpdateStats take_stats(UpdateSums& sums) {
  UpdateStats s;
  s.updates = sums.count;
  if (s.updates > 0) {
    const double n = static_cast<double>(s.updates);
    s.critic_loss = sums.critic_loss.item<double>() / n;
    s.mean_q = sums.q.item<double>() / n;
  }
  if (sums.actor_count > 0) s.actor_loss = sums.actor_loss.item<double>() / static_cast<double>(sums.actor_count);
  torch::NoGradGuard no_grad;
  sums.critic_loss.zero_();
  sums.actor_loss.zero_();
  sums.q.zero_();
  sums.count = 0;
  sums.actor_count = 0;
  return s;
}

const char* path_name(UpdatePath path) {
  switch (path) {
    case UpdatePath::kReference: return "reference";
    case UpdatePath::kCpuEngine: return "CPU engine";
    case UpdatePath::kBatched: return "batched";
  }
  return "?";
}

UpdateChoice choose_update(const Config& config, const torch::Device& device, bool group) {
  // The specs' shapes do not matter to what the paths compute, only their kind of layers.
  const NetworkSpec actor = actor_spec(config, 1, 1), critic = critic_spec(config, 1, 1);
  const std::string batched = BatchedDDPG::declines(actor, critic);
  if (group || (device.is_cuda() && config.engine == "auto")) {
    if (batched.empty())
      return {UpdatePath::kBatched, group ? "the runs as one batched group (BatchedDDPG)"
                                          : "a batch of one (BatchedDDPG), its update and acting as CUDA graphs"};
    if (!group) return {UpdatePath::kReference, "BatchedDDPG declines: " + batched};
  }
  if (config.engine == "reference")
    return {UpdatePath::kReference, "the config asks for the reference (engine = \"reference\")"};
  const std::string engine = CpuEngine::declines(actor, critic, device);
  if (engine.empty()) return {UpdatePath::kCpuEngine, "the CPU engine (" + cpu_engine_build_description() + ")"};
  return {UpdatePath::kReference, (group ? "BatchedDDPG declines: " + batched + "; " : std::string()) +
                                      "the CPU engine declines: " + engine};
}

std::string describe(const UpdateChoice& choice) {
  if (choice.path == UpdatePath::kReference) return "the reference (autograd + torch::optim::Adam): " + choice.why;
  return choice.why;
}

std::string describe_update_paths(bool cuda_built) {
  const UpdateChoice cpu = choose_update(report_preset(), torch::kCPU);
  std::string s = "update on the CPU: " + describe(cpu) +
                  (cpu.path == UpdatePath::kCpuEngine ? "; the reference with engine = \"reference\"" : "") + "\n";
  if (!cuda_built) return s + "update on CUDA: none, this LibTorch has no CUDA\n";
  const UpdateChoice cuda = choose_update(report_preset(), torch::Device(torch::kCUDA, 0));
  return s + "update on CUDA: " + describe(cuda) +
         " (cuda_graphs = true; a capture that fails or whose first replay disagrees falls back to the eager batched "
         "update, with a warning); cuda_graphs = false runs it eagerly; engine = \"reference\" runs a single run's "
         "reference update eagerly\n";
}

std::unique_ptr<Update> make_update(const std::vector<Config>& configs, std::int64_t obs, std::int64_t act,
                                    torch::Device device, bool group, const GraphOptions& graphs) {
  if (configs.empty()) throw std::invalid_argument("make_update: no agents");
  if (!group && configs.size() > 1) throw std::invalid_argument("make_update: several agents are a group");
  const UpdateChoice choice = choose_update(configs.front(), device, group);
  if (choice.path == UpdatePath::kBatched) {
    std::vector<std::unique_ptr<AgentState>> starts;
    std::vector<const AgentState*> views;
    for (const auto& c : configs) {
      Config cpu = c;
      cpu.device = "cpu";  // built on the CPU, each from its own seed, then copied to the device
      starts.push_back(initial_state(cpu, obs, act, torch::kCPU));
      views.push_back(starts.back().get());
    }
    return std::make_unique<BatchedDDPG>(views, device, graphs);
  }
  if (group) {
    const UpdateChoice single = choose_update(configs.front(), device, false);
    return std::make_unique<EachAlone>(configs, obs, act, device, single);
  }
  auto state = initial_state(configs.front(), obs, act, device);
  if (choice.path == UpdatePath::kCpuEngine) return std::make_unique<Owning<CpuEngine>>(std::move(state));
  return std::make_unique<Owning<ReferenceUpdate>>(std::move(state));
}

std::unique_ptr<Update> make_batched_update(const std::vector<const AgentState*>& states, torch::Device device,
                                            const GraphOptions& graphs) {
  if (states.empty()) throw std::invalid_argument("make_batched_update: no agents");
  return std::make_unique<BatchedDDPG>(states, device, graphs);
}

MinibatchRows::MinibatchRows(std::int64_t n, std::int64_t obs, std::int64_t act, torch::Device device)
    : n_(n), obs_(obs), act_(act) {
  const auto host = torch::TensorOptions().dtype(torch::kFloat32).pinned_memory(device.is_cuda());
  rows_ = torch::zeros({n, minibatch_row_size(obs, act)}, host);
  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  if (device.is_cuda()) device_rows_ = torch::zeros({n, minibatch_row_size(obs, act)}, f);
  batch_ = {torch::empty({n, obs}, f), torch::empty({n, act}, f), torch::empty({n, 1}, f), torch::empty({n, obs}, f),
            torch::empty({n, 1}, f)};
}

const Batch& MinibatchRows::batch() {
  torch::NoGradGuard no_grad;
  if (!device_rows_.defined()) {  // on the CPU: the rows' pieces copied straight, without dispatch
    const float* row = rows_.data_ptr<float>();
    float *s = batch_.states.data_ptr<float>(), *a = batch_.actions.data_ptr<float>();
    float *r = batch_.rewards.data_ptr<float>(), *s2 = batch_.next_states.data_ptr<float>();
    float* d = batch_.terminals.data_ptr<float>();
    for (std::int64_t i = 0; i < n_; ++i) {
      s = std::copy_n(row, obs_, s);
      a = std::copy_n(row + obs_, act_, a);
      *r++ = row[obs_ + act_];
      s2 = std::copy_n(row + obs_ + act_ + 1, obs_, s2);
      *d++ = row[2 * obs_ + act_ + 1];
      row += 2 * obs_ + act_ + 2;
    }
    return batch_;
  }
  const torch::Tensor& rows = device_rows_.copy_(rows_);
  std::int64_t column = 0;
  for (auto [to, width] : {std::pair{&batch_.states, obs_}, std::pair{&batch_.actions, act_},
                           std::pair{&batch_.rewards, std::int64_t{1}}, std::pair{&batch_.next_states, obs_},
                           std::pair{&batch_.terminals, std::int64_t{1}}}) {
    to->copy_(rows.narrow(1, column, width));
    column += width;
  }
  return batch_;
}

}  // namespace ddpg
