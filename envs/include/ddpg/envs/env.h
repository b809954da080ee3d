#pragma once
// The environment interface, modeled on Gymnasium's: a declarative spec kept
// apart from the dynamics, reset(seed) -> observation, step(action) ->
// observation, reward, terminated, truncated.
//
// The time limit (Gymnasium's TimeLimit wrapper) lives here, in Env::step,
// and nowhere else: ports implement only the task's own dynamics.
// The core calls work on caller-owned buffers so that a training loop does no
// per-step allocation; vector-returning conveniences sit on top.
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "ddpg/envs/random.h"

namespace ddpg {

// A box-shaped space: low[i] <= x[i] <= high[i].
struct Box {
  std::vector<double> low;
  std::vector<double> high;
  std::size_t size() const { return low.size(); }
};

struct EnvSpec {
  std::string id;
  Box observation_space;
  Box action_space;
  int max_episode_steps = 0;              // Gymnasium's TimeLimit; the step reaching it truncates
  std::optional<double> reward_threshold;  // Gymnasium's "solved" return, if any
  std::vector<std::string> state_names;    // the internal state set_state() takes
  std::string upstream;                    // the Gymnasium file the port reproduces
};

struct StepResult {
  double reward = 0.0;
  bool terminated = false;  // the task reached a terminal state
  bool truncated = false;   // the time limit cut the episode
};

class Env {
 public:
  virtual ~Env() = default;

  virtual const EnvSpec& spec() const = 0;
  std::size_t observation_size() const { return spec().observation_space.size(); }
  std::size_t action_size() const { return spec().action_space.size(); }

  // Starts an episode. With a seed, reseeds the env's generator first (like
  // Gymnasium's reset(seed=...)); without, continues its stream.
  void reset(std::optional<std::uint64_t> seed, float* observation);
  // Applies one action (any finite value; the dynamics clip as Gymnasium does).
  StepResult step(const double* action, float* observation);

  // Puts the env in an explicit internal state (see spec().state_names) with
  // the time-limit counter at `elapsed_steps` (0: a fresh episode).
  void set_state(const std::vector<double>& state, int elapsed_steps = 0);
  virtual std::vector<double> state() const = 0;
  // The observation of the current state, as the agent takes it (float32), and as Gymnasium
  // returns it (float32 for the classic tasks, float64 for MuJoCo's).
  virtual void observe(float* observation) const = 0;
  virtual void observe_double(double* observation) const;
  // The terms of the last step's reward, named as Gymnasium's code and info dict name them
  // (MuJoCo tasks: reward_ctrl, x_velocity, ...); empty for the classic tasks.
  virtual std::vector<std::pair<std::string, double>> reward_terms() const { return {}; }

  int elapsed_steps() const { return elapsed_steps_; }
  Rng& rng() { return rng_; }

  // The generator behind reset() as text, for checkpoints: our Rng for the classic ports,
  // numpy's PCG64 for the MuJoCo ports (they seed as Gymnasium does).
  virtual std::string generator_state() const { return rng_.state(); }
  virtual void set_generator_state(const std::string& text) { rng_.set_state(text); }
  // What a checkpoint holds of the env beyond state() and the time-limit counter, so that it
  // continues exactly: MuJoCo's whole simulator data (the next reward can read quantities the
  // last step computed), nothing for the classic tasks.
  virtual std::string simulator_data() const { return {}; }
  virtual void set_simulator_data(const std::string& data) { (void)data; }

  // Conveniences that allocate.
  std::vector<float> reset(std::optional<std::uint64_t> seed = std::nullopt);
  struct Transition {
    std::vector<float> observation;
    double reward;
    bool terminated;
    bool truncated;
  };
  Transition step(const std::vector<double>& action);

 protected:
  // Reseeds the reset generator (reset(seed) calls it): rng() unless a port overrides it.
  virtual void seed_generator(std::uint64_t seed) { rng_.seed(seed); }
  // Draws the initial state from the reset generator.
  virtual void reset_state() = 0;
  // The task's dynamics: updates the state, writes the observation.
  virtual StepResult step_dynamics(const double* action, float* observation) = 0;
  virtual void assign_state(const std::vector<double>& state) = 0;

 private:
  Rng rng_;
  int elapsed_steps_ = 0;
};

}  // namespace ddpg
