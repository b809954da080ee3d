#include "batched_tests.h"

#include <algorithm>
#include <memory>
#include <numeric>

#include <torch/types.h>

namespace ddpg {

bool tests_act_batched(const Config& config, const std::string& device) {
  return config.test_actor == "batched" || (config.test_actor == "auto" && torch::Device(device).is_cuda());
}

void run_tests_together(const std::vector<Run*>& due, Agents& agents, const TrainObserver& observer, WorkerPool& pool) {
  std::vector<std::unique_ptr<Run::Test>> tests(due.size());  // by position in `due`
  std::vector<int> testing;
  int lanes = 1;
  for (std::size_t i = 0; i < due.size(); ++i) {
    tests[i] = std::make_unique<Run::Test>(*due[i], observer, due[i]->config().test_episodes_at_once);
    lanes = std::max(lanes, tests[i]->lanes());
    if (!tests[i]->done()) testing.push_back(static_cast<int>(i));
  }
  // One row per playing episode: its test (position in `due`), run, lane, observation and mu.
  std::vector<int> test, who, lane, rows;
  std::vector<const float*> s;
  std::vector<float*> mu;
  while (!testing.empty()) {
    test.clear(), who.clear(), lane.clear(), s.clear(), mu.clear();
    for (int i : testing) {
      Run::Test& t = *tests[static_cast<std::size_t>(i)];
      for (int l = 0; l < t.lanes(); ++l) {
        if (!t.playing(l)) continue;
        test.push_back(i);
        who.push_back(due[static_cast<std::size_t>(i)]->index());
        lane.push_back(l);
        s.push_back(t.observation(l));
        mu.push_back(t.mu(l));
      }
    }
    agents.act(who, lane, lanes, s, mu);
    rows.resize(test.size());
    std::iota(rows.begin(), rows.end(), 0);
    pool.for_each(rows, [&](int r) {
      const auto k = static_cast<std::size_t>(r);
      tests[static_cast<std::size_t>(test[k])]->step_with_mu(lane[k]);
    });
    std::vector<int> still;
    for (int i : testing) {
      tests[static_cast<std::size_t>(i)]->settle();
      if (!tests[static_cast<std::size_t>(i)]->done()) still.push_back(i);
    }
    testing.swap(still);
  }
}

}  // namespace ddpg
