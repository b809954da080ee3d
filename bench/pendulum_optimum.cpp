// The best mean return any policy can reach on Pendulum-v1 over its start
// distribution (theta ~ U(-pi, pi), thetadot ~ U(-1, 1), 200 steps, no
// discount), with the torque limited to |u| <= u_max: finite-horizon dynamic
// programming on a grid of (theta, thetadot), bilinear interpolation, a grid
// of torques. REPRODUCTION.md's optimal-control reference line.
//
//   build/pendulum_optimum [--grids 201,401,801] [--u-max 1,2] [--threads 2]
//
// Prints, for each u_max and grid, the value averaged over the start
// distribution (1e6 sampled starts, the same for every grid: convergence shows
// as the change between grids), then for the finest grid the greedy policy run
// on the env port itself (its real mean return), and the probability that 10
// random starts average at least -171.5 (the report's Pendulum OU result).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "ddpg/envs/pendulum.h"
#include "ddpg/envs/random.h"

namespace {

constexpr double kPi = M_PI, kDt = 0.05, kG = 10.0, kMaxSpeed = 8.0, kSteps = 200;
constexpr double kReportReturn = -171.5;

double wrap(double th) {
  double r = std::fmod(th + kPi, 2 * kPi);
  if (r < 0) r += 2 * kPi;
  return r - kPi;
}

// Gymnasium's Pendulum step on (theta, thetadot) with u already within bounds: the cost and the next state.
double step(double th, double thdot, double u, double& th2, double& thdot2) {
  const double a = wrap(th);
  const double cost = a * a + 0.1 * thdot * thdot + 0.001 * u * u;
  thdot2 = std::clamp(thdot + (3.0 * kG / 2.0 * std::sin(th) + 3.0 * u) * kDt, -kMaxSpeed, kMaxSpeed);
  th2 = th + thdot2 * kDt;
  return cost;
}

struct Grid {
  int n;                  // points per axis: theta periodic over [-pi, pi), thetadot over [-8, 8]
  std::vector<double> u;  // torques tried
  double h_th() const { return 2 * kPi / n; }
  double h_v() const { return 2 * kMaxSpeed / (n - 1); }
  // Bilinear interpolation of V (row-major [theta][thetadot]) at a state.
  float value(const std::vector<float>& V, double th, double thdot) const {
    const double x = (wrap(th) + kPi) / h_th(), y = (thdot + kMaxSpeed) / h_v();
    const int i = static_cast<int>(std::floor(x)), j = std::min(static_cast<int>(std::floor(y)), n - 2);
    const double fx = x - i, fy = y - j;
    const int i0 = ((i % n) + n) % n, i1 = (i0 + 1) % n;
    const float* a = &V[static_cast<std::size_t>(i0) * n];
    const float* b = &V[static_cast<std::size_t>(i1) * n];
    return static_cast<float>((1 - fx) * ((1 - fy) * a[j] + fy * a[j + 1]) + fx * ((1 - fy) * b[j] + fy * b[j + 1]));
  }
};

// V_t for t = 0..200 (V_200 = 0): V_t(s) = max_u [-cost(s, u) + V_{t+1}(f(s, u))].
std::vector<std::vector<float>> solve(const Grid& g, int threads) {
  const std::size_t cells = static_cast<std::size_t>(g.n) * g.n;
  std::vector<std::vector<float>> V(static_cast<std::size_t>(kSteps) + 1, std::vector<float>(cells, 0.0f));
  for (int t = static_cast<int>(kSteps) - 1; t >= 0; --t) {
    const auto& next = V[static_cast<std::size_t>(t) + 1];
    auto& now = V[static_cast<std::size_t>(t)];
    auto rows = [&](int from, int to) {
      for (int i = from; i < to; ++i) {
        const double th = -kPi + i * g.h_th();
        for (int j = 0; j < g.n; ++j) {
          const double thdot = -kMaxSpeed + j * g.h_v();
          double best = -1e300;
          for (double u : g.u) {
            double th2, thdot2;
            const double c = step(th, thdot, u, th2, thdot2);
            best = std::max(best, -c + g.value(next, th2, thdot2));
          }
          now[static_cast<std::size_t>(i) * g.n + j] = static_cast<float>(best);
        }
      }
    };
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k) pool.emplace_back(rows, g.n * k / threads, g.n * (k + 1) / threads);
    for (auto& p : pool) p.join();
  }
  return V;
}

std::vector<int> parse_ints(const char* text) {
  std::vector<int> out;
  for (std::string s = text; !s.empty();) {
    const auto c = s.find(',');
    out.push_back(std::atoi(s.substr(0, c).c_str()));
    s = c == std::string::npos ? "" : s.substr(c + 1);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> grids = {201, 401, 801}, u_maxes = {1, 2};
  int threads = 2;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--grids") grids = parse_ints(argv[i + 1]);
    else if (a == "--u-max") u_maxes = parse_ints(argv[i + 1]);
    else if (a == "--threads") threads = std::max(1, std::atoi(argv[i + 1]));
    else {
      std::fprintf(stderr, "pendulum_optimum: unknown option %s\n", argv[i]);
      return 2;
    }
  }
  // The same sampled starts for every grid: Gymnasium's reset distribution.
  ddpg::Rng rng(2015);
  std::vector<std::pair<double, double>> starts(1000000);
  for (auto& s : starts) s = {rng.uniform(-kPi, kPi), rng.uniform(-1.0, 1.0)};

  for (int u_max : u_maxes) {
    std::printf("|u| <= %d\n| grid (theta x thetadot) | torques | mean optimal return over the starts |\n| --- | --- | --- |\n",
                u_max);
    std::vector<std::vector<float>> V;
    Grid g{};
    for (int n : grids) {
      g.n = n;
      const int actions = (n - 1) / 10 + 1;  // 21, 41, 81: finer torques with finer grids
      g.u.clear();
      for (int a = 0; a < actions; ++a) g.u.push_back(-u_max + 2.0 * u_max * a / (actions - 1));
      V = solve(g, threads);
      double sum = 0;
      for (const auto& [th, thdot] : starts) sum += g.value(V[0], th, thdot);
      std::printf("| %d x %d | %d | %.2f |\n", n, n, actions, sum / static_cast<double>(starts.size()));
      std::fflush(stdout);
    }
    // The finest grid's greedy policy on the env port: what it really earns.
    const int runs = 4000;
    std::vector<double> returns;
    ddpg::Pendulum env;
    for (int r = 0; r < runs; ++r) {
      const auto [th0, thdot0] = starts[static_cast<std::size_t>(r)];
      env.set_state({th0, thdot0});
      double total = 0, th = th0, thdot = thdot0;
      for (int t = 0; t < static_cast<int>(kSteps); ++t) {
        double best = -1e300, best_u = 0;
        for (double u : g.u) {
          double th2, thdot2;
          const double cost = step(th, thdot, u, th2, thdot2);  // before reading th2, thdot2
          const double q = -cost + g.value(V[static_cast<std::size_t>(t) + 1], th2, thdot2);
          if (q > best) best = q, best_u = u;
        }
        float obs[3];
        const ddpg::StepResult s = env.step(&best_u, obs);
        total += s.reward;
        const auto state = env.state();
        th = state[0], thdot = state[1];
      }
      returns.push_back(total);
    }
    double mean = 0, sq = 0;
    for (double x : returns) mean += x / runs;
    for (double x : returns) sq += (x - mean) * (x - mean);
    std::printf("greedy policy of the %d x %d grid on the env port, %d starts: mean return %.2f (std %.1f, standard error %.2f)\n",
                g.n, g.n, runs, mean, std::sqrt(sq / runs), std::sqrt(sq / runs / runs));
    // P(mean of 10 random starts >= -171.5) under this policy: sets of 10 of its real returns.
    ddpg::Rng pick(7);
    const int sets = 1000000;
    int hits = 0;
    for (int s = 0; s < sets; ++s) {
      double m = 0;
      for (int k = 0; k < 10; ++k) m += returns[pick.index(returns.size())] / 10;
      hits += m >= kReportReturn;
    }
    std::printf("P(10 random starts average >= %.1f) = %.4f (%d sets of 10 of the %d returns)\n\n", kReportReturn,
                static_cast<double>(hits) / sets, sets, runs);
  }
  return 0;
}
