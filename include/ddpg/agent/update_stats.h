#pragma once
// What a run records of its updates: means over the updates since the last
// take_update_stats() (update.h), one row of episodes.csv each episode.
#include <cstdint>

namespace ddpg {

struct UpdateStats {
  std::int64_t updates = 0;  // critic steps
  double critic_loss = 0.0;  // MSE(Q(s,a), y)
  double actor_loss = 0.0;   // -mean Q(s, mu(s)), over the updates that stepped the actor
  double mean_q = 0.0;       // mean Q(s, a) of the sampled batches
};

}  // namespace ddpg
