#include "ddpg/envs/registry.h"

#include <functional>
#include <map>
#include <stdexcept>

#include "ddpg/envs/mountain_car_continuous.h"
#include "ddpg/envs/pendulum.h"
#ifdef DDPG_HAVE_MUJOCO
#include "ddpg/envs/half_cheetah.h"
#include "ddpg/envs/hopper.h"
#include "ddpg/envs/inverted_pendulum.h"
#include "ddpg/envs/reacher.h"
#include "ddpg/envs/walker2d.h"
#endif

namespace ddpg {
namespace {

const std::map<std::string, std::function<std::unique_ptr<Env>()>>& registry() {
  static const std::map<std::string, std::function<std::unique_ptr<Env>()>> table = {
      {"Pendulum-v1", [] { return std::make_unique<Pendulum>(); }},
      {"MountainCarContinuous-v0", [] { return std::make_unique<MountainCarContinuous>(); }},
#ifdef DDPG_HAVE_MUJOCO  // a build with MuJoCo (Debian's libmujoco-dev): Gymnasium's v4 tasks
      {"HalfCheetah-v4", [] { return std::make_unique<HalfCheetah>(); }},
      {"Hopper-v4", [] { return std::make_unique<Hopper>(); }},
      {"Walker2d-v4", [] { return std::make_unique<Walker2d>(); }},
      {"InvertedPendulum-v4", [] { return std::make_unique<InvertedPendulum>(); }},
      {"Reacher-v4", [] { return std::make_unique<Reacher>(); }},
#endif
  };
  return table;
}

}  // namespace

std::vector<std::string> registered_env_ids() {
  std::vector<std::string> ids;
  for (const auto& [id, factory] : registry()) ids.push_back(id);
  return ids;
}

bool is_registered_env(const std::string& id) { return registry().count(id) > 0; }

std::unique_ptr<Env> make_env(const std::string& id) {
  const auto it = registry().find(id);
  if (it == registry().end()) {
    std::string known;
    for (const auto& k : registered_env_ids()) known += (known.empty() ? "" : ", ") + k;
    throw std::invalid_argument("unknown environment id '" + id + "' (known: " + known + ")");
  }
  return it->second();
}

}  // namespace ddpg
