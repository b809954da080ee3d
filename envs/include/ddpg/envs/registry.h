#pragma once
// make("Pendulum-v1") and friends, like gymnasium.make.
#include <memory>
#include <string>
#include <vector>

#include "ddpg/envs/env.h"

namespace ddpg {

// Throws std::invalid_argument listing the known ids when `id` is unknown.
std::unique_ptr<Env> make_env(const std::string& id);
std::vector<std::string> registered_env_ids();
bool is_registered_env(const std::string& id);
// Its time limit (Gymnasium's max_episode_steps), without building the env; throws as make_env().
int registered_time_limit(const std::string& id);

}  // namespace ddpg
