// fgs_evaluate: RMSE and NEES of estimates against a truth.

#include <cstdio>

#include "apps/app_util.h"
#include "gflags/gflags.h"
#include "problems/metrics.h"
#include "problems/trajectory.h"

DEFINE_string(estimates, "",
              "estimates with covariances (CSV, as fgs_smooth writes)");
DEFINE_string(truth, "", "truth (CSV t,x1..xn, or a subset of the columns)");

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Compares estimates with a truth at the truth's times: position and "
      "velocity RMSE (and heading RMSE for ct), and the average NEES over "
      "the truth's components with its 95 % chi-square interval (angle errors "
      "wrapped).\n"
      "usage: fgs_evaluate --estimates=estimates.csv --truth=truth.csv",
      &argc, &argv);
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok())
    s = fgs::RequireFlags(
        {{"estimates", FLAGS_estimates}, {"truth", FLAGS_truth}});
  if (!s.ok()) return Fail(s);
  fgs::StateTable estimates, truth;
  if (s = fgs::ReadStateTable(FLAGS_estimates, -1, &estimates); !s.ok())
    return Fail(s);
  if (s = fgs::ReadStateTable(FLAGS_truth, estimates.dim, &truth); !s.ok())
    return Fail(s);
  fgs::Evaluation ev;
  if (s = fgs::EvaluateEstimates(estimates, truth, &ev); !s.ok())
    return Fail(s);
  std::printf("rows %d\n", ev.rows);
  std::printf("position_rmse %.6g\n", ev.position_rmse);
  if (ev.has_velocity) std::printf("velocity_rmse %.6g\n", ev.velocity_rmse);
  if (ev.has_heading) std::printf("heading_rmse %.6g\n", ev.heading_rmse);
  if (estimates.has_cov) {
    std::printf(
        "nees %.6g (%d dof per row; 95%% interval of the mean [%.6g, %.6g]: "
        "%s)\n",
        ev.nees_mean, ev.nees_dof, ev.nees_low, ev.nees_high,
        ev.nees_mean >= ev.nees_low && ev.nees_mean <= ev.nees_high
            ? "inside"
            : "outside");
  }
  return 0;
}
