// Pinocchio aba in a C++ loop (issue 15 benchmark; built at run time by analysis/bench_dynamics.py
// into /tmp, never committed as a binary).  Usage: bench_aba MODEL.txt N_STATES REPEAT.
// MODEL.txt (written by bench_dynamics.py from the Python Pinocchio model of the URDF): one line
// per joint "parent type R00 R01 R02 R10 R11 R12 R20 R21 R22 px py pz mass cx cy cz Ixx Ixy Ixz
// Iyy Iyz Izz" with type RX/RY/RZ (the wheel ships no urdfdom headers, so C++ does not parse the
// URDF; serialization headers would need boost::serialization).  Prints one JSON line.
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <vector>

int main(int argc, char **argv) {
  if (argc < 4) { std::fprintf(stderr, "usage: bench_aba MODEL.txt N REPEAT\n"); return 2; }
  pinocchio::Model model;
  std::ifstream in(argv[1]);
  int parent; std::string type;
  while (in >> parent >> type) {
    double v[22];
    for (double &x : v) in >> x;
    Eigen::Matrix3d R; R << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    pinocchio::SE3 place(R, Eigen::Vector3d(v[9], v[10], v[11]));
    pinocchio::JointIndex j;
    std::string name = "j" + std::to_string(model.njoints);
    if (type == "RX") j = model.addJoint(parent, pinocchio::JointModelRX(), place, name);
    else if (type == "RY") j = model.addJoint(parent, pinocchio::JointModelRY(), place, name);
    else if (type == "RZ") j = model.addJoint(parent, pinocchio::JointModelRZ(), place, name);
    else { std::fprintf(stderr, "unsupported joint %s\n", type.c_str()); return 2; }
    Eigen::Matrix3d I; I << v[16], v[17], v[18], v[17], v[19], v[20], v[18], v[20], v[21];
    model.appendBodyToJoint(j, pinocchio::Inertia(v[12], Eigen::Vector3d(v[13], v[14], v[15]), I),
                            pinocchio::SE3::Identity());
  }
  pinocchio::Data data(model);
  const int n_states = std::atoi(argv[2]), repeat = std::atoi(argv[3]);
  std::mt19937_64 rng(0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::VectorXd> qs, vs, ts;
  for (int k = 0; k < n_states; ++k) {
    Eigen::VectorXd q(model.nq), v(model.nv), t(model.nv);
    for (int i = 0; i < model.nv; ++i) { q[i] = 3.0 * u(rng); v[i] = u(rng); t[i] = 5.0 * u(rng); }
    qs.push_back(q); vs.push_back(v); ts.push_back(t);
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
  // the first state's ddq, for the accuracy check against Python's aba on the same model
  pinocchio::aba(model, data, qs[0], vs[0], ts[0]);
  std::printf("{\"evals_per_s\": %.6g, \"nq\": %d, \"ddq0\": [", best, (int)model.nq);
  for (int i = 0; i < model.nv; ++i) std::printf("%s%.17g", i ? ", " : "", data.ddq[i]);
  std::printf("], \"q0\": [");
  for (int i = 0; i < model.nq; ++i) std::printf("%s%.17g", i ? ", " : "", qs[0][i]);
  std::printf("], \"v0\": [");
  for (int i = 0; i < model.nv; ++i) std::printf("%s%.17g", i ? ", " : "", vs[0][i]);
  std::printf("], \"t0\": [");
  for (int i = 0; i < model.nv; ++i) std::printf("%s%.17g", i ? ", " : "", ts[0][i]);
  std::printf("], \"checksum\": %.17g}\n", check);
  return 0;
}
