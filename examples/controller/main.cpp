// Closes the loop with a trained policy: read the observation, ask the
// policy, apply the action. Here the plant is our Pendulum port; in a real
// controller it would be a sensor read and an actuator write.
//   controller actor.pt [steps]
#include <cstdlib>
#include <iostream>

#include <ddpg/envs/registry.h>
#include <ddpg/base/errors.h>
#include <ddpg/policy/policy.h>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: controller actor.pt [steps]\n";
    return 2;
  }
  try {
    ddpg::Policy policy = ddpg::Policy::load(argv[1]);
    const int steps = argc > 2 ? std::atoi(argv[2]) : 200;
    auto plant = ddpg::make_env(policy.metadata().env_id);
    std::vector<float> observation = plant->reset(std::uint64_t{0});
    double total = 0;
    for (int t = 0; t < steps; ++t) {
      const std::vector<double> action = policy.act(observation);
      const auto step = plant->step(action);
      total += step.reward;
      observation = step.observation;
      if (step.terminated || step.truncated) break;
    }
    std::cout << policy.metadata().env_id << ": return " << total << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "controller: " << e.what() << "\n";
    return 1;
  }
}
