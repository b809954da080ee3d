#include <set>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "ddpg/train/replay_buffer.h"

namespace ddpg {
namespace {

void add_numbered(ReplayBuffer& r, int k) {
  const float s[2] = {static_cast<float>(k), -static_cast<float>(k)};
  const float a[1] = {static_cast<float>(k) / 10};
  const float s2[2] = {static_cast<float>(k + 1), 0};
  r.add(s, a, k * 2.0, s2, k % 3 == 0);
}

TEST(ReplayBuffer, StoresRowsAndWrapsAroundOverwritingTheOldest) {
  ReplayBuffer r(5, 2, 1);
  for (int k = 0; k < 3; ++k) add_numbered(r, k);
  EXPECT_EQ(r.size(), 3);
  EXPECT_EQ(r.position(), 3);
  EXPECT_EQ(r.states[2][0].item<float>(), 2.0f);
  EXPECT_EQ(r.rewards[2][0].item<float>(), 4.0f);
  EXPECT_EQ(r.terminals[0][0].item<float>(), 1.0f);
  EXPECT_EQ(r.terminals[1][0].item<float>(), 0.0f);
  for (int k = 3; k < 7; ++k) add_numbered(r, k);
  EXPECT_EQ(r.size(), 5);  // capped
  EXPECT_EQ(r.position(), 2);
  // Slots 0 and 1 now hold transitions 5 and 6; slot 2 still 2.
  EXPECT_EQ(r.states[0][0].item<float>(), 5.0f);
  EXPECT_EQ(r.states[1][0].item<float>(), 6.0f);
  EXPECT_EQ(r.states[1][1].item<float>(), -6.0f);
  EXPECT_EQ(r.next_states[1][0].item<float>(), 7.0f);
  EXPECT_FLOAT_EQ(r.actions[1][0].item<float>(), 0.6f);
  EXPECT_EQ(r.states[2][0].item<float>(), 2.0f);
}

TEST(ReplayBuffer, SamplesDistinctRowsWithMatchingFields) {
  ReplayBuffer r(100, 2, 1);
  for (int k = 0; k < 40; ++k) add_numbered(r, k);
  Rng rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    const Batch& b = r.sample(40, rng);  // the whole buffer: must be a permutation
    std::set<int> seen;
    for (int i = 0; i < 40; ++i) {
      const int k = static_cast<int>(b.states[i][0].item<float>());
      seen.insert(k);
      ASSERT_EQ(b.next_states[i][0].item<float>(), k + 1.0f);
      ASSERT_EQ(b.rewards[i][0].item<float>(), 2.0f * k);
      ASSERT_EQ(b.terminals[i][0].item<float>(), k % 3 == 0 ? 1.0f : 0.0f);
      ASSERT_EQ(r.last_indices()[i], k);
    }
    ASSERT_EQ(seen.size(), 40u);
  }
}

TEST(ReplayBuffer, SamplingIsUniformAndDeterministic) {
  ReplayBuffer r(50, 2, 1);
  for (int k = 0; k < 50; ++k) add_numbered(r, k);
  Rng rng(7);
  std::vector<int> counts(50, 0);
  const int draws = 4000, batch = 10;
  for (int t = 0; t < draws; ++t) {
    r.sample(batch, rng);
    for (auto i : r.last_indices()) ++counts[i];
  }
  // Each index appears with p = 10/50: mean 800, sd ~ 25.
  for (int c : counts) EXPECT_NEAR(c, draws * batch / 50.0, 150);
  Rng a(11), b(11);
  r.sample(10, a);
  const auto first = r.last_indices();
  r.sample(10, b);
  EXPECT_EQ(first, r.last_indices());
}

TEST(ReplayBuffer, RejectsTooLargeBatch) {
  ReplayBuffer r(10, 2, 1);
  add_numbered(r, 0);
  Rng rng(1);
  EXPECT_THROW(r.sample(2, rng), std::invalid_argument);
}

}  // namespace
}  // namespace ddpg
