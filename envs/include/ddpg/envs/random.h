#pragma once
// Deterministic random numbers, identical on every machine and compiler.
//
// std::mt19937_64's output sequence is fixed by the C++ standard, but the
// std::*_distribution classes are implementation-defined, so every mapping
// from raw 64-bit words to numbers is written out here:
//   uniform01()  = (word >> 11) * 2^-53            (53 random bits, [0, 1))
//   uniform(a,b) = a + (b - a) * uniform01()        (numpy's formula)
//   index(n)     = high 64 bits of word * n         (Lemire's multiply, [0, n))
//   normal()     = Box-Muller on two uniform01() draws, no cached second value
// Independent streams (env, noise, sampling, ...) come from one user seed via
// derive_seed(seed, stream) = splitmix64 of (seed, stream).
#include <cmath>
#include <cstdint>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>

namespace ddpg {

inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Seed of the independent stream number `stream` derived from a user seed.
inline std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t stream) {
  return splitmix64(splitmix64(seed) ^ splitmix64(stream + 0x5DEECE66DULL));
}

class Rng {
 public:
  explicit Rng(std::uint64_t seed = 0) : engine_(seed) {}

  void seed(std::uint64_t seed) { engine_.seed(seed); }
  std::uint64_t next_u64() { return engine_(); }

  double uniform01() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double low, double high) { return low + (high - low) * uniform01(); }
  std::uint64_t index(std::uint64_t n) {
    return static_cast<std::uint64_t>((static_cast<unsigned __int128>(engine_()) * n) >> 64);
  }
  double normal() {
    // 1 - u keeps the log argument in (0, 1].
    const double u1 = 1.0 - uniform01();
    const double u2 = uniform01();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

  // The full engine state as text (the standard's operator<< format), for checkpoints.
  std::string state() const {
    std::ostringstream out;
    out << engine_;
    return out.str();
  }
  void set_state(const std::string& text) {
    std::istringstream in(text);
    in >> engine_;
    if (in.fail()) throw std::invalid_argument("invalid random generator state");
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace ddpg
