#include "tests/kalman_rts.h"

#include "Eigen/Cholesky"

namespace fgs {

Status RunKalmanRts(const Setup& setup, const std::vector<Measurement>& rows,
                    KalmanResult* result) {
  if (std::string(setup.motion->name) != "cv") {
    return Status::Error("the Kalman reference needs a cv state");
  }
  for (const SensorSpec& s : setup.sensors) {
    if (std::string(s.type->name) != "gnss_position" || s.bias.enabled() ||
        s.scale.enabled()) {
      return Status::Error(
          "the Kalman reference takes only unbiased "
          "gnss_position sensors, not '" +
          s.name + "'");
    }
  }
  *result = KalmanResult();
  const double q = setup.motion_noise[0];
  Eigen::Vector4d x = setup.prior_mean;
  Eigen::Matrix4d P = setup.prior_cov;
  Eigen::Matrix<double, 2, 4> H = Eigen::Matrix<double, 2, 4>::Zero();
  H(0, 0) = H(1, 1) = 1.0;
  std::vector<Eigen::Matrix4d> F_next, P_pred;  // for state k+1
  std::vector<Eigen::Vector4d> x_pred;
  result->t.push_back(setup.prior_t);
  result->filtered_x.push_back(x);
  result->filtered_P.push_back(P);
  for (const Measurement& m : rows) {
    if (m.t > result->t.back()) {
      const double dt = m.t - result->t.back();
      Eigen::Matrix4d F = Eigen::Matrix4d::Identity();
      F(0, 2) = F(1, 3) = dt;
      Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
      for (int i = 0; i < 2; ++i) {
        Q(i, i) = q * dt * dt * dt / 3.0;
        Q(i, i + 2) = Q(i + 2, i) = q * dt * dt / 2.0;
        Q(i + 2, i + 2) = q * dt;
      }
      x = F * x;
      P = F * P * F.transpose() + Q;
      F_next.push_back(F);
      P_pred.push_back(P);
      x_pred.push_back(x);
      result->t.push_back(m.t);
      result->filtered_x.push_back(x);
      result->filtered_P.push_back(P);
    }
    const Eigen::Matrix2d& R = setup.sensors[m.sensor].R;
    const Eigen::Vector2d y(m.y[0], m.y[1]);
    const Eigen::Matrix2d S = H * P * H.transpose() + R;
    const Eigen::Matrix<double, 4, 2> K =
        P * H.transpose() * S.llt().solve(Eigen::Matrix2d::Identity());
    x = x + K * (y - H * x);
    const Eigen::Matrix4d IKH = Eigen::Matrix4d::Identity() - K * H;
    P = IKH * P * IKH.transpose() + K * R * K.transpose();
    result->filtered_x.back() = x;
    result->filtered_P.back() = P;
  }
  const size_t n = result->t.size();
  result->smoothed_x = result->filtered_x;
  result->smoothed_P = result->filtered_P;
  for (size_t k = n - 1; k-- > 0;) {
    const Eigen::Matrix4d G =
        result->filtered_P[k] * F_next[k].transpose() *
        P_pred[k].llt().solve(Eigen::Matrix4d::Identity());
    result->smoothed_x[k] =
        result->filtered_x[k] + G * (result->smoothed_x[k + 1] - x_pred[k]);
    result->smoothed_P[k] =
        result->filtered_P[k] +
        G * (result->smoothed_P[k + 1] - P_pred[k]) * G.transpose();
  }
  return Status::Ok();
}

}  // namespace fgs
