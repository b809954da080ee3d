#pragma once
// numpy's default generator, bit for bit: np.random.Generator(np.random.PCG64(seed)), seeded through
// np.random.SeedSequence(seed), as Gymnasium seeds its envs (gymnasium/utils/seeding.py, np_random).
// The MuJoCo ports draw their reset noise from it, so that a seed starts the same episode here and in
// Gymnasium. Only what those resets draw is here:
//   uniform(low, high) = low + (high - low) * next_double()        (Generator.uniform)
//   next_double()      = (next_uint64() >> 11) * 2^-53             (PCG64's double)
//   standard_normal()  = numpy's 256-layer ziggurat, its own tables (Generator.standard_normal)
// tests/env_parity_test.py holds it to Debian's python3-numpy for many seeds.
#include <cstdint>
#include <string>

namespace ddpg {

class NumpyGenerator {
 public:
  // np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed))).
  explicit NumpyGenerator(std::uint64_t seed = 0) { this->seed(seed); }
  void seed(std::uint64_t seed);

  std::uint64_t next_uint64();
  double next_double() { return static_cast<double>(next_uint64() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double low, double high) { return low + (high - low) * next_double(); }
  double standard_normal();

  // The PCG64 state as text ("pcg64 <state> <inc>", 128-bit hex each), for checkpoints.
  std::string state() const;
  void set_state(const std::string& text);

 private:
  unsigned __int128 state_ = 0, inc_ = 0;
};

// SeedSequence(entropy).generate_state(n_words, np.uint64) for a non-negative integer entropy:
// the 64-bit words that seed numpy's bit generators (PCG64 takes 4).
void numpy_seed_sequence(std::uint64_t entropy, std::uint64_t* words, int n_words);

}  // namespace ddpg
