#pragma once
// Summaries of returns over episodes or seeds.
#include <algorithm>
#include <cmath>
#include <vector>

namespace ddpg {

struct Summary {
  double mean = 0, std = 0, min = 0, max = 0;  // std: population (divides by n), as numpy's default
};

inline Summary summarize(const std::vector<double>& values) {
  Summary s;
  if (values.empty()) return s;
  for (double v : values) s.mean += v;
  s.mean /= static_cast<double>(values.size());
  double sq = 0;
  for (double v : values) sq += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(sq / static_cast<double>(values.size()));
  s.min = *std::min_element(values.begin(), values.end());
  s.max = *std::max_element(values.begin(), values.end());
  return s;
}

}  // namespace ddpg
