// What the commands that train print about resuming, in one place: `ddpg train`, a
// group of seeds and a Slurm array task print the same lines (README quotes them).
#include <iostream>

#include "ddpg/train/trainer.h"

namespace ddpg {

void print_resume_messages(TrainObserver& observer, bool warnings_only) {
  if (!warnings_only)
    observer.on_resume = [](int, const std::string& checkpoint) { std::cout << "from " << checkpoint << "\n"; };
  observer.on_warning = [](int, const std::string& message) { std::cerr << "ddpg: warning: " << message << "\n"; };
}

}  // namespace ddpg
