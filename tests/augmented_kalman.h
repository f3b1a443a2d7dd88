// A test oracle shared by the window tests: the textbook Kalman filter on a
// cv state augmented with the 2-D biases of gnss-like sensors.

#ifndef FGS_TESTS_AUGMENTED_KALMAN_H_
#define FGS_TESTS_AUGMENTED_KALMAN_H_

#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "factors/cv_motion_factor.h"
#include "problems/log.h"
#include "problems/setup.h"

namespace fgs::testing {

// The oracle: the textbook Kalman filter on z = [x, b_s for each biased
// sensor], independent of the factor code (F, Q and H written out):
//   predict:   z_x <- F z_x,  P <- F_z P F_z^T + Q_z  (biases constant);
//   a random-walk bias steps from its sensor's previous row time t_w to the
//   row's time: P_bb += q (t - t_w) (none before its first row: the chain
//   starts there, with the prior, as in the batch graph);
//   a row:     H = [I 0 0 0 | I at its bias],  e = y - H z,
//              S = H P H^T + R,  NIS = e^T S^-1 e,
//   update:    Joseph form.
class AugmentedKalman {
 public:
  explicit AugmentedKalman(const Setup& setup) : setup_(setup) {
    offset_.assign(setup.sensors.size(), -1);
    int d = 4;
    for (size_t s = 0; s < setup.sensors.size(); ++s) {
      if (setup.sensors[s].bias.enabled()) {
        offset_[s] = d;
        d += 2;
      }
    }
    z_ = Eigen::VectorXd::Zero(d);
    P_ = Eigen::MatrixXd::Zero(d, d);
    z_.head(4) = setup.prior_mean;
    P_.topLeftCorner(4, 4) = setup.prior_cov;
    for (size_t s = 0; s < setup.sensors.size(); ++s) {
      if (offset_[s] < 0) continue;
      z_.segment(offset_[s], 2) = setup.sensors[s].bias.value;
      P_.block(offset_[s], offset_[s], 2, 2) = setup.sensors[s].bias.prior_cov;
    }
    t_ = setup.prior_t;
    walk_t_.assign(setup.sensors.size(), -1.0);
  }

  void Predict(double t) {
    const double dt = t - t_;
    if (dt > 0.0) {
      const int d = static_cast<int>(z_.size());
      Eigen::MatrixXd F = Eigen::MatrixXd::Identity(d, d);
      F.topLeftCorner(4, 4) = CvMotionFactor::Transition(dt);
      z_ = F * z_;
      P_ = F * P_ * F.transpose();
      P_.topLeftCorner(4, 4) +=
          CvMotionFactor::ProcessNoise(dt, setup_.motion_noise[0]);
      t_ = t;
    }
  }
  void WalkTo(int sensor, double t) {
    const ParameterSpec& bias = setup_.sensors[sensor].bias;
    if (bias.model != ParameterModel::kRandomWalk) return;
    if (walk_t_[sensor] >= 0.0 && t > walk_t_[sensor]) {
      const int o = offset_[sensor];
      P_.block(o, o, 2, 2) += bias.q * (t - walk_t_[sensor]);
    }
    walk_t_[sensor] = t;
  }
  double Nis(const Measurement& m) const {
    Eigen::Vector2d e;
    Eigen::Matrix2d S;
    Innovation(m, &e, &S);
    return e.dot(S.llt().solve(e));
  }
  void Update(const Measurement& m) {
    Eigen::Vector2d e;
    Eigen::Matrix2d S;
    const Eigen::MatrixXd H = Innovation(m, &e, &S);
    const Eigen::MatrixXd K = P_ * H.transpose() * S.inverse();
    z_ += K * e;
    const Eigen::MatrixXd I =
        Eigen::MatrixXd::Identity(z_.size(), z_.size()) - K * H;
    P_ =
        I * P_ * I.transpose() + K * setup_.sensors[m.sensor].R * K.transpose();
  }
  // Predict, WalkTo and Update for one row.
  void Add(const Measurement& m) {
    Predict(m.t);
    WalkTo(m.sensor, m.t);
    Update(m);
  }
  Eigen::Vector4d x() const { return z_.head<4>(); }
  Eigen::Matrix4d Px() const { return P_.topLeftCorner<4, 4>(); }
  // The bias of sensor s (one with a bias) and its covariance.
  Eigen::VectorXd bias(int s) const { return z_.segment(offset_[s], 2); }
  Eigen::MatrixXd bias_cov(int s) const {
    return P_.block(offset_[s], offset_[s], 2, 2);
  }

 private:
  Eigen::MatrixXd Innovation(const Measurement& m, Eigen::Vector2d* e,
                             Eigen::Matrix2d* S) const {
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, z_.size());
    H.leftCols(2).setIdentity();
    if (offset_[m.sensor] >= 0)
      H.middleCols(offset_[m.sensor], 2).setIdentity();
    *e = Eigen::Vector2d(m.y[0], m.y[1]) - H * z_;
    *S = H * P_ * H.transpose() + setup_.sensors[m.sensor].R;
    return H;
  }

  Setup setup_;
  std::vector<int> offset_;
  Eigen::VectorXd z_;
  Eigen::MatrixXd P_;
  double t_ = 0.0;
  std::vector<double> walk_t_;
};

}  // namespace fgs::testing

#endif  // FGS_TESTS_AUGMENTED_KALMAN_H_
