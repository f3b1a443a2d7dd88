// The sensor setup: state type, motion noise, prior, and the sensors with
// their noise, bias, scale, robust loss and gating. Read from and written to
// YAML (the format of ../shared/DESIGN.md, docs/setup.md).

#ifndef FGS_PROBLEMS_SETUP_H_
#define FGS_PROBLEMS_SETUP_H_

#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "factors/motion_registry.h"
#include "factors/sensor_registry.h"
#include "problems/status.h"

namespace fgs {

enum class ParameterModel { kNone, kConstant, kRandomWalk };

// A bias s (dimension of the measurement) or a scale k (dimension 1).
//   constant, value and cov:   a prior N(value, cov): applied as calibrated,
//                              its uncertainty carried;
//   constant, value, no cov:   held fixed at value;
//   constant, no value:        estimated, from N(0, diag(prior_std^2)) if
//                              prior_std is given, else with no prior;
//   random_walk:               a state per row of the sensor, s_k = s_{k-1} +
//                              q_k, q_k ~ N(0, Q dt), the first from the
//                              prior (value or 0, cov or prior_std).
struct ParameterSpec {
  ParameterModel model = ParameterModel::kNone;
  int dim = 0;
  bool has_value = false;
  Eigen::VectorXd value;  // prior mean: value, or zeros
  bool has_prior = false;
  Eigen::MatrixXd prior_cov;  // from cov or prior_std
  bool cov_given = false;     // prior_cov came from `cov` (a calibration)
  Eigen::MatrixXd q;          // random-walk density Q, per second
  // `true_value`: the value fgs_simulate uses as the truth (a random walk's
  // first state). The estimators ignore it, so that one setup serves both.
  bool has_true_value = false;
  Eigen::VectorXd true_value;
  int line = 0;  // where it was declared

  bool enabled() const { return model != ParameterModel::kNone; }
  // True if the parameter is estimated (not held fixed).
  bool estimated() const {
    return model == ParameterModel::kRandomWalk ||
           (model == ParameterModel::kConstant && (!has_value || has_prior));
  }
};

struct LossSpec {
  std::string type = "none";  // none, huber, cauchy, soft_l1, arctan, tukey
  double scale = 1.0;
};

struct SensorSpec {
  std::string name;
  const SensorTypeInfo* type = nullptr;
  Eigen::MatrixXd R;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  ParameterSpec bias;
  ParameterSpec scale;
  LossSpec loss;
  double gate = 0.0;  // chi-square gate probability, 0 = off
  double rate = 1.0;  // Hz; used only by the simulator
  int line = 0;
};

// Rows closer than this (seconds) to a state's time share that state
// (problems/factor_graph.h); setup key `time_resolution`.
constexpr double kDefaultTimeResolution = 1e-4;

struct Setup {
  std::string path;
  // The state type and its motion model (`state:`), and the densities of
  // its noise (`motion:`, in motion->noise_names order).
  const MotionModelInfo* motion = nullptr;
  std::vector<double> motion_noise;
  double time_resolution = kDefaultTimeResolution;
  double prior_t = 0.0;
  Eigen::VectorXd prior_mean;
  Eigen::MatrixXd prior_cov;
  std::vector<SensorSpec> sensors;

  int state_dim() const { return motion->dim; }
  // Index of the sensor of that name, or -1.
  int FindSensor(const std::string& name) const;
  std::vector<std::string> SensorNames() const;
  // Spectral density of the along-track acceleration (q for cv, q_speed
  // for ct): what a distance measurement's bridge variance needs.
  double AlongTrackQ() const {
    return motion->along_track_q(motion_noise.data());
  }
};

Status LoadSetup(const std::string& path, Setup* setup);
Status ParseSetup(const std::string& yaml_text, const std::string& path,
                  Setup* setup);

// The setup as YAML, in the format LoadSetup reads.
std::string SetupToYaml(const Setup& setup);

}  // namespace fgs

#endif  // FGS_PROBLEMS_SETUP_H_
