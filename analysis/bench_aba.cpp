// Pinocchio aba in a C++ loop (issue 15 benchmark; built at run time by analysis/bench_dynamics.py
// into /tmp, never committed as a binary).  Usage: bench_aba MODEL.bin N_STATES REPEAT, where
// MODEL.bin is the Pinocchio model saved by Python (``model.saveToBinary``: the wheel ships no
// urdfdom headers, so the C++ side does not parse URDF).  Prints one JSON line.
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/serialization/model.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

int main(int argc, char **argv) {
  if (argc < 4) { std::fprintf(stderr, "usage: bench_aba MODEL.bin N REPEAT\n"); return 2; }
  pinocchio::Model model;
  model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  const int n_states = std::atoi(argv[2]), repeat = std::atoi(argv[3]);
  std::mt19937_64 rng(0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::VectorXd> qs, vs, ts;
  for (int k = 0; k < n_states; ++k) {
    Eigen::VectorXd v(model.nv), t(model.nv);
    for (int i = 0; i < model.nv; ++i) { v[i] = u(rng); t[i] = 5.0 * u(rng); }
    qs.push_back(pinocchio::randomConfiguration(model, -Eigen::VectorXd::Ones(model.nq),
                                                Eigen::VectorXd::Ones(model.nq)));
    vs.push_back(v); ts.push_back(t);
  }
  double best = 0.0, check = 0.0;
  for (int r = 0; r < repeat; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < n_states; ++k) {
      pinocchio::aba(model, data, qs[k], vs[k], ts[k]);
      check += data.ddq[0];
    }
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (n_states / s > best) best = n_states / s;
  }
  std::printf("{\"evals_per_s\": %.6g, \"nq\": %d, \"nv\": %d, \"checksum\": %.17g}\n", best,
              (int)model.nq, (int)model.nv, check);
  return 0;
}
