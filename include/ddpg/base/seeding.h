#pragma once
// A run's independent random streams, all derived from its seed
// (derive_seed, envs/random.h), so that each draws the same numbers on every
// machine whatever the others do.
#include <cstdint>

#include "ddpg/envs/random.h"

namespace ddpg {

enum Stream : std::uint64_t {
  kTorchInit = 1,  // LibTorch's generator while the networks are built (their initial weights)
  kTrainEnv,       // the training env's starts
  kWarmup,         // the warm-up's uniform random actions
  kNoise,          // exploration noise
  kSampling,       // minibatch indices
  kTestEnv,        // the noise-free test episodes' starts (test_episode_seed)
};

// The seed of noise-free test episode i of a run with this seed. Every
// evaluation uses the same starts, so the test curve compares like with like.
inline std::uint64_t test_episode_seed(std::uint64_t run_seed, int i) {
  return derive_seed(derive_seed(run_seed, kTestEnv), static_cast<std::uint64_t>(i));
}

}  // namespace ddpg
