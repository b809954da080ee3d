#pragma once
// The DDPG update (Algorithm 1's inner loop, after the env step): for each
// agent that updates now, a minibatch from its replay memory, a critic step on
// MSE(Q(s, a), y), and, on the steps that policy_frequency gives it, an actor
// step on -mean Q(s, mu(s)) and the soft update of both targets.
//
// One interface, three implementations, each built from the state it trains:
//   ReferenceUpdate  the report's update() through autograd and torch::optim::Adam (reference_update.h)
//   CpuEngine        the same update as plain loops and BLAS calls on the CPU (cpu_engine.h)
//   BatchedDDPG      K agents as one: [K, ...] tensors, batched products, CUDA graphs (batched_ddpg.h)
// choose_update() is the one place that decides which runs, and says why.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/types.h>

#include "ddpg/agent/agent_state.h"

namespace ddpg {

class GraphApi;

// A minibatch of N transitions, as separate [N, ...] tensors on the training device.
struct Batch {
  torch::Tensor states;       // [N, obs]
  torch::Tensor actions;      // [N, act]
  torch::Tensor rewards;      // [N, 1]
  torch::Tensor next_states;  // [N, obs]
  torch::Tensor terminals;    // [N, 1], 1.0 where s' is a true terminal state
};

// Floats in one minibatch row: s, a, r, s', terminal (ReplayBuffer::sample_rows writes them).
inline std::int64_t minibatch_row_size(std::int64_t observation_size, std::int64_t action_size) {
  return 2 * observation_size + action_size + 2;
}

class Update {
 public:
  virtual ~Update() = default;
  // The agents it trains: 1, but for BatchedDDPG.
  virtual std::int64_t size() const = 0;
  // mu(s) without noise for every agent: observations [K, obs] in, actions [K, act] out (host memory),
  // in the actor's output units ([-1, 1], its tanh).
  virtual void act(const float* observations, float* actions) = 0;
  // mu(s) for `rows` observations of every agent at once (a batched test's episodes side by side):
  // [K, rows, obs] in, [K, rows, act] out. Each row is the action act() gives its observation, up to the
  // rounding of a product over more rows.
  virtual void act_rows(const float* observations, float* actions, std::int64_t rows) = 0;
  // Where agent k's minibatch goes before update(): N rows of s, a, r, s', terminal, host memory.
  virtual float* minibatch(std::int64_t k) = 0;
  // One update of the agents whose `updating` is set, each on its minibatch; of those, the agents
  // whose `actor` is unset step only their critic (policy_frequency). `actor` empty: all of them.
  virtual void update(const std::vector<bool>& updating, const std::vector<bool>& actor = {}) = 0;
  // Agent k's means since its last take_update_stats().
  virtual UpdateStats take_update_stats(std::int64_t k) = 0;
  // Agent k's state as it is now (BatchedDDPG copies it out: valid until its next call), and agent k
  // made `state` (a checkpoint's, or another group's).
  virtual const AgentState& agent(std::int64_t k) = 0;
  virtual void load_agent(std::int64_t k, const AgentState& state) = 0;
  // Which computation this is, for the logs (on CUDA: whether its graphs replay).
  virtual std::string describe() const = 0;
};

// The running sums into UpdateStats means, then zeroed (every path's take_update_stats()).
UpdateStats take_stats(UpdateSums& sums);

enum class UpdatePath { kReference, kCpuEngine, kBatched };
const char* path_name(UpdatePath path);  // "reference", "CPU engine", "batched"

struct UpdateChoice {
  UpdatePath path = UpdatePath::kReference;
  // Why: where a faster path declines, its one-line reason; else what the path is.
  std::string why;
};
// The one place that chooses. A single run: the CPU engine on the CPU where it computes the config's
// networks (engine = "auto"), a batch of one on CUDA (its graphs), else the reference. A group of
// runs (`group`): BatchedDDPG where it computes them, else each run on its own single-run path.
UpdateChoice choose_update(const Config& config, const torch::Device& device, bool group = false);
// The choice as one line: "the CPU engine" or "the reference (the CPU engine declines: ...)".
std::string describe(const UpdateChoice& choice);

// Which update runs where, for `ddpg --version`: choose_update() for the report preset on the CPU and
// on CUDA, two lines.
std::string describe_update_paths(bool cuda_built);

// How a BatchedDDPG captures its update and acting (cuda_graph.h).
struct GraphOptions {
  // The graph API of each captured call; empty: CUDA's, where the device is CUDA and the config's
  // cuda_graphs is on. Tests pass a stand-in to exercise the fallback without a GPU.
  std::function<std::unique_ptr<GraphApi>()> api;
  // Where the one warning goes when a capture is given up; empty: a line on stderr.
  std::function<void(const std::string&)> warn;
};

// The agents of `configs` (one each) on `device`, each starting as its run starts (initial_state), trained
// by the path choose_update() picks: for a single run, or for a group (`group`: any number of runs that
// share BatchedDDPG::shared_keys(); a group of one is still a group, so that a seed trains alike in both).
std::unique_ptr<Update> make_update(const std::vector<Config>& configs, std::int64_t observation_size,
                                    std::int64_t action_size, torch::Device device, bool group,
                                    const GraphOptions& graphs = {});

// The agents `states` (copied in, each with its own config) as one batched group on `device`: a group's
// unfinished runs going on as a smaller group. Only for states that choose_update() trains batched.
std::unique_ptr<Update> make_batched_update(const std::vector<const AgentState*>& states, torch::Device device,
                                            const GraphOptions& graphs = {});

// One agent's minibatch rows in host memory and the same minibatch as a Batch of contiguous tensors
// on the training device (what the single-agent paths compute on).
class MinibatchRows {
 public:
  MinibatchRows(std::int64_t batch_size, std::int64_t observation_size, std::int64_t action_size,
                torch::Device device);
  float* rows() { return rows_.data_ptr<float>(); }
  // The rows as they are now, split into the Batch's tensors.
  const Batch& batch();

 private:
  std::int64_t n_, obs_, act_;
  torch::Tensor rows_, device_rows_;
  Batch batch_;
};

}  // namespace ddpg
