#pragma once
// Exploration for a deterministic policy: a_t = mu(s_t) + eps_k * N_t
// (Algorithm 1 with the report's decaying weight eps_k, section 3.3).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/serialize/archive.h>

#include "ddpg/envs/random.h"

namespace ddpg {

struct Config;

class ExplorationNoise {
 public:
  virtual ~ExplorationNoise() = default;
  // Called at the start of every training episode.
  virtual void on_episode_start() {}
  // Writes the next noise sample for each action dimension.
  virtual void sample(Rng& rng, double* out) = 0;
  // Internal state: empty for memoryless noise.
  virtual std::vector<double> state() const { return {}; }
  virtual void set_state(const std::vector<double>&) {}
  // The state as a checkpoint part.
  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);
};

// Ornstein-Uhlenbeck process, Euler-Maruyama with step dt:
//   x <- x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1)
// dt = 1 is the report's (and model.py's) x += theta(mu - x) + sigma N(0,1).
// Starts at mu. reset_every_episode = false is the report's: never reset.
class OrnsteinUhlenbeckNoise final : public ExplorationNoise {
 public:
  OrnsteinUhlenbeckNoise(std::size_t size, double theta, double sigma, double mu, double dt,
                         bool reset_every_episode);
  void reset();
  void on_episode_start() override;
  void sample(Rng& rng, double* out) override;
  std::vector<double> state() const override { return x_; }
  void set_state(const std::vector<double>& x) override;

  // Variance of the stationary distribution of this discretization:
  // sigma^2 dt / (1 - (1 - theta dt)^2).
  double stationary_variance() const;

 private:
  double theta_, sigma_, mu_, dt_;
  bool reset_every_episode_;
  std::vector<double> x_;
};

// Independent N(0, sigma^2) per step and dimension.
class GaussianNoise final : public ExplorationNoise {
 public:
  GaussianNoise(std::size_t size, double sigma);
  void sample(Rng& rng, double* out) override;

 private:
  std::size_t size_;
  double sigma_;
};

// The noise named by config.noise ("ou" or "gauss").
std::unique_ptr<ExplorationNoise> make_noise(const Config& config, std::size_t action_size);

}  // namespace ddpg
