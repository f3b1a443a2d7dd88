#include "solver/noise_estimate.h"

#include "Eigen/Eigenvalues"
#include "factors/whitening.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Per sensor over its rows: the residuals' scatter and leverage.
struct Sums {
  Eigen::MatrixXd scatter;           // sum e e^T, sensor units
  Eigen::MatrixXd whitened_scatter;  // sum r r^T
  Eigen::MatrixXd leverage;          // sum J Sigma J^T, whitened
  double bridge = 0.0;               // sum B_i (1 - h_i), d = 1
};

// J Sigma J^T of residual i over the ordered blocks it touches (every
// pair of them shares this row, so lies in the factor's pattern).
Eigen::MatrixXd Leverage(const LeastSquares& problem, const Ordering& ordering,
                         const BlockQr& qr, int i, Eigen::VectorXd* r) {
  const int m = problem.residual(i).cost->num_residuals();
  const int nb = problem.num_blocks(i);
  const int* blocks = problem.blocks(i);
  std::vector<RowMajor> jac(nb);
  std::vector<double*> ptr(nb, nullptr);
  for (int k = 0; k < nb; ++k) {
    if (ordering.position(blocks[k]) < 0) continue;
    jac[k].resize(m, problem.parameter(blocks[k]).size);
    ptr[k] = jac[k].data();
  }
  r->resize(m);
  Eigen::MatrixXd jsj = Eigen::MatrixXd::Zero(m, m);
  if (!problem.Evaluate(i, r->data(), ptr.data())) {
    r->resize(0);
    return jsj;
  }
  std::vector<Eigen::MatrixXd> free(nb);
  for (int k = 0; k < nb; ++k) {
    if (ptr[k] == nullptr) continue;
    const ParameterBlock& b = problem.parameter(blocks[k]);
    free[k].resize(m, b.TangentSize());
    for (int c = 0, f = 0; c < b.size; ++c) {
      if (!b.IsFixed(c)) free[k].col(f++) = jac[k].col(c);
    }
  }
  for (int a = 0; a < nb; ++a) {
    for (int b = 0; b < nb; ++b) {
      if (ptr[a] == nullptr || ptr[b] == nullptr) continue;
      const int pa = ordering.position(blocks[a]);
      const int pb = ordering.position(blocks[b]);
      const int lo = std::min(pa, pb), hi = std::max(pa, pb);
      const double* s = qr.CovarianceBlock(lo, hi);
      if (s == nullptr) continue;
      const Eigen::Map<const Eigen::MatrixXd> sigma(s, ordering.sizes()[lo],
                                                    ordering.sizes()[hi]);
      if (pa <= pb) {
        jsj.noalias() += free[a] * sigma * free[b].transpose();
      } else {
        jsj.noalias() += free[a] * sigma.transpose() * free[b].transpose();
      }
    }
  }
  return jsj;
}

}  // namespace

Status EstimateNoise(const Setup& setup,
                     const std::vector<const FactorGraph*>& graphs,
                     const Ordering& ordering, const BlockQr& qr,
                     std::vector<NoiseEstimate>* noise) {
  const size_t num_sensors = setup.sensors.size();
  noise->assign(num_sensors, NoiseEstimate());
  std::vector<Sums> sums(num_sensors);
  std::vector<int> dims(num_sensors);
  for (size_t s = 0; s < num_sensors; ++s) {
    const int d = setup.sensors[s].type->dim;
    dims[s] = d;
    sums[s].scatter = sums[s].whitened_scatter = sums[s].leverage =
        Eigen::MatrixXd::Zero(d, d);
    (*noise)[s].sensor = setup.sensors[s].name;
    (*noise)[s].old_R = setup.sensors[s].R;
  }
  // Per log, then summed over the logs in order (every rank's): per sensor
  // its rows, effective parameters, bridge and the three d x d sums.
  auto width = [&](size_t s) { return 3 + 3 * dims[s] * dims[s]; };
  std::vector<size_t> at(num_sensors, 0);  // each sensor's first value
  for (size_t s = 1; s < num_sensors; ++s) at[s] = at[s - 1] + width(s - 1);
  const size_t per_log =
      num_sensors > 0 ? at.back() + width(num_sensors - 1) : 0;
  std::vector<std::vector<double>> mine;
  Status status;
  for (const FactorGraph* g : graphs) {
    if (!status.ok()) break;
    const LeastSquares& problem = *g->problem;
    std::vector<double> log(per_log, 0.0);
    for (const MeasurementEntry& e : g->measurements) {
      if (!problem.residual(e.residual).active) continue;
      const SensorSpec& spec = setup.sensors[e.sensor];
      const int m = spec.type->dim;
      const Eigen::MatrixXd cov = MeasurementCovariance(setup, spec, e.dt);
      Eigen::MatrixXd sqrt_info;
      if (!SqrtInformation(cov, &sqrt_info)) {
        status = Status::Error("calibration: the noise of sensor '" +
                               spec.name + "' is not positive definite");
        break;
      }
      Eigen::VectorXd r;
      const Eigen::MatrixXd jsj =
          Leverage(problem, ordering, qr, e.residual, &r);
      if (r.size() != m) {
        status = problem.Fault(e.residual,
                               "calibration: the residual is not finite at the "
                               "solution");
        break;
      }
      // Back to the sensor's units: e = L^-1 r.
      const Eigen::MatrixXd l_inv =
          sqrt_info.triangularView<Eigen::Upper>().solve(
              Eigen::MatrixXd::Identity(m, m));
      const Eigen::VectorXd u = l_inv * r;
      double* out = &log[at[e.sensor]];
      out[0] += 1.0;
      out[1] += jsj.trace();
      if (m == 1) {
        const double b = cov(0, 0) - spec.R(0, 0);  // the motion model's share
        out[2] += b * (1.0 - jsj(0, 0));
      }
      Eigen::Map<Eigen::MatrixXd>(out + 3, m, m) += u * u.transpose();
      Eigen::Map<Eigen::MatrixXd>(out + 3 + m * m, m, m) += r * r.transpose();
      Eigen::Map<Eigen::MatrixXd>(out + 3 + 2 * m * m, m, m) += jsj;
    }
    mine.push_back(std::move(log));
  }
  FGS_RETURN_IF_ERROR(AgreeOnStatus(ordering.exchange(), status));
  std::vector<std::vector<double>> all;
  GatherSegments(ordering.exchange(), mine, &all);
  for (const std::vector<double>& log : all) {
    for (size_t s = 0; s < num_sensors; ++s) {
      const int d = dims[s];
      const double* in = &log[at[s]];
      NoiseEstimate& n = (*noise)[s];
      n.rows += static_cast<int>(in[0]);
      n.effective_parameters += in[1];
      sums[s].bridge += in[2];
      sums[s].scatter += Eigen::Map<const Eigen::MatrixXd>(in + 3, d, d);
      sums[s].whitened_scatter +=
          Eigen::Map<const Eigen::MatrixXd>(in + 3 + d * d, d, d);
      sums[s].leverage +=
          Eigen::Map<const Eigen::MatrixXd>(in + 3 + 2 * d * d, d, d);
    }
  }
  for (size_t s = 0; s < num_sensors; ++s) {
    NoiseEstimate& n = (*noise)[s];
    if (n.rows == 0) {
      n.note = "no rows";
      continue;
    }
    const Sums& sum = sums[s];
    n.residual_part = sum.scatter / n.rows;
    const int d = setup.sensors[s].type->dim;
    const double dof = n.rows * d - n.effective_parameters;
    n.new_R = n.old_R;
    if (!(dof > 0.5)) {
      n.note = "kept the setup's R: its rows are all spent on the estimate";
      continue;
    }
    Eigen::MatrixXd R;
    if (d == 1) {
      R = Eigen::MatrixXd::Constant(1, 1,
                                    (sum.scatter(0, 0) - sum.bridge) / dof);
    } else {
      // Whitened by the current R (no motion share for these types):
      // E[W] = I - H, so R_w = (I - H)^-1/2 W (I - H)^-1/2, back through L.
      const Eigen::MatrixXd W = sum.whitened_scatter / n.rows;
      const Eigen::MatrixXd H = sum.leverage / n.rows;
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(
          Eigen::MatrixXd::Identity(d, d) - H);
      if (eig.eigenvalues().minCoeff() <= 0.0) {
        n.note = "kept the setup's R: its rows are all spent on the estimate";
        continue;
      }
      const Eigen::MatrixXd root = eig.operatorInverseSqrt();
      const Eigen::MatrixXd Rw = root * W * root;
      Eigen::MatrixXd sqrt_info;
      if (!SqrtInformation(n.old_R, &sqrt_info)) continue;
      const Eigen::MatrixXd l_inv =
          sqrt_info.triangularView<Eigen::Upper>().solve(
              Eigen::MatrixXd::Identity(d, d));
      R = l_inv * Rw * l_inv.transpose();
    }
    R = 0.5 * (R + R.transpose());
    n.dof = dof;
    if (!IsSymmetricPositiveDefinite(R)) {
      n.new_R = n.old_R;
      n.note =
          "kept the setup's R: the residuals are no larger than the motion "
          "model's share of this integrated sensor's variance explains";
      continue;
    }
    n.new_R = R;
    n.updated = true;
  }
  return Status::Ok();
}

}  // namespace fgs
