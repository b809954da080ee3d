#include "ddpg/train/exploration.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <torch/torch.h>

#include "ddpg/base/config.h"

namespace ddpg {

void ExplorationNoise::save(torch::serialize::OutputArchive& archive) const {
  archive.write("state", torch::tensor(state(), torch::kFloat64), /*is_buffer=*/true);
}

void ExplorationNoise::load(torch::serialize::InputArchive& archive) {
  torch::Tensor t;
  archive.read("state", t, /*is_buffer=*/true);
  const auto s = t.to(torch::kCPU, torch::kFloat64).contiguous();
  set_state(std::vector<double>(s.data_ptr<double>(), s.data_ptr<double>() + s.numel()));
}

OrnsteinUhlenbeckNoise::OrnsteinUhlenbeckNoise(std::size_t size, double theta, double sigma, double mu,
                                               double dt, bool reset_every_episode)
    : theta_(theta), sigma_(sigma), mu_(mu), dt_(dt), reset_every_episode_(reset_every_episode), x_(size, mu) {}

void OrnsteinUhlenbeckNoise::reset() { std::fill(x_.begin(), x_.end(), mu_); }

void OrnsteinUhlenbeckNoise::on_episode_start() {
  if (reset_every_episode_) reset();
}

void OrnsteinUhlenbeckNoise::sample(Rng& rng, double* out) {
  const double diffusion = sigma_ * std::sqrt(dt_);
  for (std::size_t i = 0; i < x_.size(); ++i) {
    x_[i] = x_[i] + theta_ * (mu_ - x_[i]) * dt_ + diffusion * rng.normal();
    out[i] = x_[i];
  }
}

void OrnsteinUhlenbeckNoise::set_state(const std::vector<double>& x) {
  if (x.size() != x_.size()) throw std::invalid_argument("OU noise state has the wrong size");
  x_ = x;
}

double OrnsteinUhlenbeckNoise::stationary_variance() const {
  const double a = 1.0 - theta_ * dt_;
  return sigma_ * sigma_ * dt_ / (1.0 - a * a);
}

GaussianNoise::GaussianNoise(std::size_t size, double sigma) : size_(size), sigma_(sigma) {}

void GaussianNoise::sample(Rng& rng, double* out) {
  for (std::size_t i = 0; i < size_; ++i) out[i] = sigma_ * rng.normal();
}


std::unique_ptr<ExplorationNoise> make_noise(const Config& c, std::size_t action_size) {
  if (c.noise == "ou")
    return std::make_unique<OrnsteinUhlenbeckNoise>(action_size, c.ou_theta, c.ou_sigma, c.ou_mu, c.ou_dt,
                                                    c.ou_reset == "episode");
  if (c.noise == "gauss") return std::make_unique<GaussianNoise>(action_size, c.gauss_sigma);
  throw std::invalid_argument("unknown noise '" + c.noise + "' (known: ou, gauss)");
}

}  // namespace ddpg
