#include "tests/test_problems.h"

#include <cmath>
#include <random>
#include <sstream>

#include "Eigen/Cholesky"
#include "factors/angles.h"
#include "factors/cv_motion_factor.h"
#include "gtest/gtest.h"
#include "problems/output_file.h"
#include "tests/test_util.h"

namespace fgs::testing {

LinearProblem MakeLinearProblem(uint64_t seed, const std::vector<Bias>& biases,
                                int num_rows) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal;
  const double q = 0.2 + uniform(rng);
  std::ostringstream yaml;
  yaml << "state: cv\nmotion: {q: " << FormatDouble(q) << "}\n"
       << "prior:\n  t: 0.5\n  mean: [1, -2, 1, 0.5]\n  std: [2, 2, 1, 1]\n"
       << "sensors:\n";
  const int num_sensors = static_cast<int>(biases.size());
  std::vector<Eigen::Matrix2d> R(num_sensors);
  std::vector<Eigen::Vector2d> b(num_sensors, Eigen::Vector2d::Zero());
  for (int s = 0; s < num_sensors; ++s) {
    Eigen::Matrix2d a;
    a << 0.3 + uniform(rng), 0.5 * normal(rng), 0.0, 0.3 + uniform(rng);
    R[s] = a * a.transpose();
    yaml << "  g" << s << ":\n    type: gnss_position\n    R: [["
         << FormatDouble(R[s](0, 0)) << ", " << FormatDouble(R[s](0, 1))
         << "], [" << FormatDouble(R[s](1, 0)) << ", "
         << FormatDouble(R[s](1, 1)) << "]]\n";
    if (biases[s] == Bias::kConstant) {
      yaml << "    bias: {model: constant, prior_std: [1.5, 0.7]}\n";
      b[s] = Eigen::Vector2d(1.5 * normal(rng), 0.7 * normal(rng));
    } else if (biases[s] == Bias::kWalk) {
      yaml << "    bias: {model: random_walk, q: 0.08, prior_std: [0.8, "
              "1.2]}\n";
      b[s] = Eigen::Vector2d(0.8 * normal(rng), 1.2 * normal(rng));
    }
  }
  LinearProblem p;
  const Status status = ParseSetup(yaml.str(), "linear.yaml", &p.setup);
  EXPECT_TRUE(status.ok()) << status.message();
  Eigen::Vector4d x(1, -2, 1, 0.5);
  double t = p.setup.prior_t;
  for (int i = 0; i < num_rows; ++i) {
    if (i == 0 || uniform(rng) > 0.25) {
      const double dt = uniform(rng) < 0.1 ? 0.005 + 0.02 * uniform(rng)
                                           : 0.05 + 1.45 * uniform(rng);
      const Eigen::Matrix4d Q = CvMotionFactor::ProcessNoise(dt, q);
      Eigen::Vector4d w;
      for (int k = 0; k < 4; ++k) w[k] = normal(rng);
      x = CvMotionFactor::Transition(dt) * x +
          Eigen::Matrix4d(Q.llt().matrixL()) * w;
      for (int s = 0; s < num_sensors; ++s) {
        if (biases[s] == Bias::kWalk) {
          b[s] +=
              std::sqrt(0.08 * dt) * Eigen::Vector2d(normal(rng), normal(rng));
        }
      }
      t += dt;
    }
    Measurement m;
    m.t = t;
    m.sensor = static_cast<int>(uniform(rng) * num_sensors);
    m.dim = 2;
    const Eigen::Vector2d e = Eigen::Matrix2d(R[m.sensor].llt().matrixL()) *
                              Eigen::Vector2d(normal(rng), normal(rng));
    m.y[0] = x[0] + b[m.sensor][0] + e[0];
    m.y[1] = x[1] + b[m.sensor][1] + e[1];
    m.line = i + 2;
    p.rows.push_back(m);
  }
  return p;
}

LinearProblem MakeLinearProblem(uint64_t seed, int num_sensors, int num_rows) {
  return MakeLinearProblem(seed, std::vector<Bias>(num_sensors, Bias::kNone),
                           num_rows);
}

std::set<int> CorruptRows(const Setup& setup, uint64_t seed, double fraction,
                          double sigmas, std::vector<Measurement>* rows) {
  std::mt19937_64 rng(seed * 104729 + 3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::set<int> corrupted;
  for (size_t i = 0; i < rows->size(); ++i) {
    if (u(rng) >= fraction) continue;
    Measurement& m = (*rows)[i];
    const SensorSpec& spec = setup.sensors[m.sensor];
    for (int c = 0; c < m.dim; ++c) {
      const double sign = u(rng) < 0.5 ? -1.0 : 1.0;
      m.y[c] += sign * sigmas * std::sqrt(spec.R(c, c));
      if (spec.type->is_angle[c]) m.y[c] = WrapAngle(m.y[c]);
    }
    corrupted.insert(static_cast<int>(i));
  }
  return corrupted;
}

Status ReadHardCase(const HardCase& c, const std::string& dir, Setup* setup,
                    std::vector<Measurement>* rows, std::string* log_path) {
  Status s = ParseSetup(c.setup_yaml, c.name + "/setup.yaml", setup);
  if (!s.ok()) return Status::Error("setup: " + s.message());
  *log_path = dir + "/log.csv";
  WriteText(*log_path, c.log_csv);
  s = ReadLog(*log_path, *setup, rows);
  if (!s.ok()) return Status::Error("log: " + s.message());
  return Status::Ok();
}

}  // namespace fgs::testing
