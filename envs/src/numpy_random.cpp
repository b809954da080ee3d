// numpy's PCG64 and SeedSequence (numpy/random/src/pcg64/pcg64.h, numpy/random/bit_generator.pyx)
// and Generator.standard_normal (numpy/random/src/distributions/distributions.c), restated.
#include "ddpg/envs/numpy_random.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "numpy_ziggurat.h"

namespace ddpg {
namespace {

using u128 = unsigned __int128;
constexpr u128 kMultiplier = (static_cast<u128>(2549297995355413924ULL) << 64) | 4865540595714422341ULL;

// SeedSequence's hash and mix (bit_generator.pyx): 32-bit words, the pool of 4.
constexpr std::uint32_t kInitA = 0x43b0d7e5, kMultA = 0x931e8875, kInitB = 0x8b51f9dd, kMultB = 0x58f38ded;
constexpr std::uint32_t kMixMultL = 0xca01f9dd, kMixMultR = 0x4973f715;
constexpr int kXShift = 16, kPoolSize = 4;

std::uint32_t hashmix(std::uint32_t value, std::uint32_t& hash_const) {
  value ^= hash_const;
  hash_const *= kMultA;
  value *= hash_const;
  value ^= value >> kXShift;
  return value;
}

std::uint32_t mix(std::uint32_t x, std::uint32_t y) {
  std::uint32_t result = kMixMultL * x - kMixMultR * y;
  result ^= result >> kXShift;
  return result;
}

std::string hex128(u128 v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(v >> 64),
                static_cast<unsigned long long>(v));
  return buf;
}

u128 parse_hex128(const std::string& s) {
  if (s.size() != 32 || s.find_first_not_of("0123456789abcdef") != std::string::npos)
    throw std::invalid_argument("invalid PCG64 state '" + s + "'");
  return (static_cast<u128>(std::stoull(s.substr(0, 16), nullptr, 16)) << 64) | std::stoull(s.substr(16), nullptr, 16);
}

}  // namespace

void numpy_seed_sequence(std::uint64_t entropy, std::uint64_t* words, int n_words) {
  // The entropy as 32-bit words, least significant first; 0 is one word.
  std::vector<std::uint32_t> run;
  do {
    run.push_back(static_cast<std::uint32_t>(entropy));
    entropy >>= 32;
  } while (entropy > 0);
  std::uint32_t pool[kPoolSize];
  std::uint32_t hash_const = kInitA;
  for (int i = 0; i < kPoolSize; ++i)
    pool[i] = hashmix(i < static_cast<int>(run.size()) ? run[static_cast<std::size_t>(i)] : 0, hash_const);
  for (int src = 0; src < kPoolSize; ++src)
    for (int dst = 0; dst < kPoolSize; ++dst)
      if (src != dst) pool[dst] = mix(pool[dst], hashmix(pool[src], hash_const));
  for (std::size_t src = kPoolSize; src < run.size(); ++src)
    for (int dst = 0; dst < kPoolSize; ++dst) pool[dst] = mix(pool[dst], hashmix(run[src], hash_const));
  // generate_state: 32-bit words cycling through the pool, paired little-endian into 64-bit words.
  std::uint32_t out_hash = kInitB;
  for (int i = 0; i < 2 * n_words; ++i) {
    std::uint32_t v = pool[i % kPoolSize];
    v ^= out_hash;
    out_hash *= kMultB;
    v *= out_hash;
    v ^= v >> kXShift;
    if (i % 2 == 0) words[i / 2] = v;
    else words[i / 2] |= static_cast<std::uint64_t>(v) << 32;
  }
}

void NumpyGenerator::seed(std::uint64_t seed) {
  std::uint64_t w[4];
  numpy_seed_sequence(seed, w, 4);
  // pcg64_set_seed: state from words 0-1, increment from words 2-3 (high word first), then
  // pcg_setseq_128_srandom_r.
  const u128 initstate = (static_cast<u128>(w[0]) << 64) | w[1];
  const u128 initseq = (static_cast<u128>(w[2]) << 64) | w[3];
  state_ = 0;
  inc_ = (initseq << 1) | 1;
  state_ = state_ * kMultiplier + inc_;
  state_ += initstate;
  state_ = state_ * kMultiplier + inc_;
}

std::uint64_t NumpyGenerator::next_uint64() {
  // One LCG step, then the XSL-RR output of the new state.
  state_ = state_ * kMultiplier + inc_;
  const auto high = static_cast<std::uint64_t>(state_ >> 64), low = static_cast<std::uint64_t>(state_);
  const unsigned rot = static_cast<unsigned>(high >> 58);
  const std::uint64_t x = high ^ low;
  return (x >> rot) | (x << ((64 - rot) & 63));
}

double NumpyGenerator::standard_normal() {
  using namespace numpy_ziggurat;
  for (;;) {
    std::uint64_t r = next_uint64();
    const int idx = static_cast<int>(r & 0xff);
    r >>= 8;
    const bool negative = r & 0x1;
    const std::uint64_t rabs = (r >> 1) & 0x000fffffffffffffULL;
    double x = static_cast<double>(rabs) * wi_double[idx];
    if (negative) x = -x;
    if (rabs < ki_double[idx]) return x;  // 99.3% of draws
    if (idx == 0) {
      for (;;) {  // the tail beyond nor_r; 1 - U keeps log away from 0
        const double xx = -nor_inv_r * std::log1p(-next_double());
        const double yy = -std::log1p(-next_double());
        if (yy + yy > xx * xx) return ((rabs >> 8) & 0x1) ? -(nor_r + xx) : nor_r + xx;
      }
    }
    if ((fi_double[idx - 1] - fi_double[idx]) * next_double() + fi_double[idx] < std::exp(-0.5 * x * x)) return x;
  }
}

std::string NumpyGenerator::state() const { return "pcg64 " + hex128(state_) + " " + hex128(inc_); }

void NumpyGenerator::set_state(const std::string& text) {
  std::istringstream in(text);
  std::string kind, s, i;
  if (!(in >> kind >> s >> i) || kind != "pcg64") throw std::invalid_argument("invalid PCG64 state '" + text + "'");
  state_ = parse_hex128(s);
  inc_ = parse_hex128(i);
}

}  // namespace ddpg
