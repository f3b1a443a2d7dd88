// The setup YAML: ParseSetup gives the fields the format promises (R from
// std is diag(std^2), bias priors from prior_std, random-walk q as a scalar,
// a list or a matrix, ...), SetupToYaml writes it back so that ParseSetup
// reads exactly the same setup, and a few faults are reported as
// "path:line: message". (The full bad-input catalogue lives elsewhere.)

#include "problems/setup.h"

#include <string>

#include "Eigen/Core"
#include "factors/sensor_registry.h"
#include "gtest/gtest.h"

namespace fgs {
namespace {

// Every cv sensor type, with each bias model, scale, loss, gate and rate.
constexpr const char* kCvSetup = R"(state: cv
motion: {q: 0.35}
prior:
  t: 1.5
  mean: [0.1, -2, 3.25, 1e-3]
  std: [1, 0.3, 3, 0.1]
sensors:
  gnss:
    type: gnss_position
    R: [[0.25, 0.05], [0.05, 0.16]]
    bias: {model: constant, prior_std: [10, 0.7]}
    loss: {type: huber, scale: 3.0}
    gate: 0.99
    rate: 2.0
  radar:
    type: range_bearing
    position: [12.5, -3.0]
    std: [0.5, 0.01]
    bias: {model: random_walk, q: [1.0e-6, 2.0e-7], prior_std: [0.1, 0.01]}
  beacon:
    type: range
    position: [1, 2]
    R: [[0.04]]
    bias: {model: constant, value: [0.3]}
    scale: {model: constant, prior_std: [0.1]}
  compass:
    type: bearing
    std: 0.02
    bias: {model: random_walk, q: 1.0e-5}
    loss: {type: cauchy}
  wheel:
    type: speed
    std: [0.1]
    scale: {model: constant, value: [0.02], cov: [[1.0e-4]]}
    loss: {type: tukey, scale: 4.5}
  odometer:
    type: distance
    std: [0.05]
    bias: {model: constant, value: [0.01], cov: [[1.0e-6]]}
    scale: {model: none}
    rate: 5
)";

// ct, every ct-only type, a full prior covariance and a matrix q.
constexpr const char* kCtSetup = R"(state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior:
  mean: [0, 0, 8, 3.0, 0.05]
  cov: [[4, 0.1, 0, 0, 0], [0.1, 4, 0, 0, 0], [0, 0, 0.25, 0, 0], [0, 0, 0, 0.01, 0.0001], [0, 0, 0, 0.0001, 0.0004]]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    bias: {model: random_walk, q: 1.0e-6, prior_std: [0.02]}
    scale: {model: constant, prior_std: [0.01]}
    rate: 10.0
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    bias: {model: random_walk, q: [[1.0e-4, 2.0e-5], [2.0e-5, 3.0e-4]], cov: [[1, 0.2], [0.2, 2]]}
  heading:
    type: heading_change
    std: [0.001]
    bias: {model: constant, prior_std: [0.001]}
    scale: {model: constant, value: [-0.003]}
    loss: {type: soft_l1, scale: 2}
    gate: 0.999
  radar:
    type: range_bearing
    position: [-100, 250.5]
    R: [[1.0, 0.001], [0.001, 1.0e-4]]
    loss: {type: arctan}
  range:
    type: range
    std: [0.3]
    scale: {model: constant}
  bearing:
    type: bearing
    position: [5, 5]
    std: [0.01]
  speed:
    type: speed
    std: [0.1]
  distance:
    type: distance
    std: [0.02]
    scale: {model: constant, prior_std: [0.05]}
)";

Setup MustParse(const std::string& text, const std::string& path) {
  fgs::Setup s;
  const Status st = ParseSetup(text, path, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  return s;
}

const SensorSpec& Sensor(const fgs::Setup& s, const std::string& name) {
  const int i = s.FindSensor(name);
  EXPECT_GE(i, 0) << name;
  return s.sensors[i >= 0 ? i : 0];
}

Eigen::MatrixXd Diag(std::initializer_list<double> sd) {
  Eigen::VectorXd v(sd.size());
  int i = 0;
  for (double x : sd) v[i++] = x * x;
  return v.asDiagonal();
}

Eigen::MatrixXd M2(double a, double b, double c, double d) {
  Eigen::MatrixXd m(2, 2);
  m << a, b, c, d;
  return m;
}

TEST(ParseSetup, CvFields) {
  const fgs::Setup s = MustParse(kCvSetup, "cv.yaml");
  EXPECT_EQ(s.path, "cv.yaml");
  ASSERT_NE(s.motion, nullptr);
  EXPECT_EQ(s.motion, FindMotionModel("cv"));
  EXPECT_STREQ(s.motion->name, "cv");
  EXPECT_EQ(s.state_dim(), 4);
  EXPECT_EQ(s.motion_noise, std::vector<double>({0.35}));
  EXPECT_EQ(s.AlongTrackQ(), 0.35);
  EXPECT_EQ(s.time_resolution, kDefaultTimeResolution);
  EXPECT_EQ(s.prior_t, 1.5);
  EXPECT_EQ(s.prior_mean, Eigen::Vector4d(0.1, -2, 3.25, 1e-3));
  EXPECT_EQ(s.prior_cov, Diag({1, 0.3, 3, 0.1}));
  ASSERT_EQ(s.sensors.size(), 6u);
  // In the file's order.
  const char* order[] = {"gnss",    "radar", "beacon",
                         "compass", "wheel", "odometer"};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(s.sensors[i].name, order[i]);

  const SensorSpec& gnss = Sensor(s, "gnss");
  EXPECT_EQ(gnss.type, FindSensorType("gnss_position"));
  EXPECT_EQ(gnss.R, M2(0.25, 0.05, 0.05, 0.16));
  EXPECT_EQ(gnss.position, Eigen::Vector2d::Zero());
  EXPECT_EQ(gnss.bias.model, ParameterModel::kConstant);
  EXPECT_EQ(gnss.bias.dim, 2);
  EXPECT_FALSE(gnss.bias.has_value);
  EXPECT_EQ(gnss.bias.value, Eigen::Vector2d::Zero());
  EXPECT_TRUE(gnss.bias.has_prior);
  EXPECT_FALSE(gnss.bias.cov_given);
  EXPECT_EQ(gnss.bias.prior_cov, Diag({10, 0.7}));
  EXPECT_TRUE(gnss.bias.estimated());
  EXPECT_FALSE(gnss.scale.enabled());
  EXPECT_EQ(gnss.loss.type, "huber");
  EXPECT_EQ(gnss.loss.scale, 3.0);
  EXPECT_EQ(gnss.gate, 0.99);
  EXPECT_EQ(gnss.rate, 2.0);
  EXPECT_EQ(gnss.line, 9);

  const SensorSpec& radar = Sensor(s, "radar");
  EXPECT_EQ(radar.type, FindSensorType("range_bearing"));
  EXPECT_EQ(radar.position, Eigen::Vector2d(12.5, -3.0));
  EXPECT_EQ(radar.R, Diag({0.5, 0.01}));
  EXPECT_EQ(radar.bias.model, ParameterModel::kRandomWalk);
  EXPECT_EQ(radar.bias.q,
            Eigen::MatrixXd(Eigen::Vector2d(1e-6, 2e-7).asDiagonal()));
  EXPECT_EQ(radar.bias.prior_cov, Diag({0.1, 0.01}));
  EXPECT_TRUE(radar.bias.estimated());
  EXPECT_EQ(radar.loss.type, "none");
  EXPECT_EQ(radar.gate, 0.0);
  EXPECT_EQ(radar.rate, 1.0);

  const SensorSpec& beacon = Sensor(s, "beacon");
  EXPECT_EQ(beacon.type, FindSensorType("range"));
  EXPECT_EQ(beacon.position, Eigen::Vector2d(1, 2));
  EXPECT_EQ(beacon.R, Eigen::MatrixXd::Constant(1, 1, 0.04));
  // A constant bias with a value and no cov is held fixed.
  EXPECT_EQ(beacon.bias.model, ParameterModel::kConstant);
  EXPECT_TRUE(beacon.bias.has_value);
  EXPECT_EQ(beacon.bias.value, Eigen::VectorXd::Constant(1, 0.3));
  EXPECT_FALSE(beacon.bias.has_prior);
  EXPECT_FALSE(beacon.bias.estimated());
  EXPECT_EQ(beacon.scale.model, ParameterModel::kConstant);
  EXPECT_EQ(beacon.scale.dim, 1);
  EXPECT_EQ(beacon.scale.prior_cov, Diag({0.1}));
  EXPECT_TRUE(beacon.scale.estimated());

  const SensorSpec& compass = Sensor(s, "compass");
  EXPECT_EQ(compass.type, FindSensorType("bearing"));
  EXPECT_EQ(compass.R, Diag({0.02}));  // a scalar std for one value
  EXPECT_EQ(compass.bias.model, ParameterModel::kRandomWalk);
  EXPECT_EQ(compass.bias.q, Eigen::MatrixXd::Constant(1, 1, 1e-5));
  EXPECT_FALSE(compass.bias.has_prior);
  EXPECT_EQ(compass.loss.type, "cauchy");
  EXPECT_EQ(compass.loss.scale, 1.0);  // the default

  const SensorSpec& wheel = Sensor(s, "wheel");
  EXPECT_EQ(wheel.type, FindSensorType("speed"));
  EXPECT_EQ(wheel.scale.model, ParameterModel::kConstant);
  EXPECT_TRUE(wheel.scale.has_value);
  EXPECT_EQ(wheel.scale.value, Eigen::VectorXd::Constant(1, 0.02));
  EXPECT_TRUE(wheel.scale.cov_given);
  EXPECT_EQ(wheel.scale.prior_cov, Eigen::MatrixXd::Constant(1, 1, 1e-4));
  EXPECT_TRUE(wheel.scale.estimated());  // a calibrated value, carried
  EXPECT_EQ(wheel.loss.type, "tukey");
  EXPECT_EQ(wheel.loss.scale, 4.5);

  const SensorSpec& odo = Sensor(s, "odometer");
  EXPECT_EQ(odo.type, FindSensorType("distance"));
  EXPECT_EQ(odo.bias.value, Eigen::VectorXd::Constant(1, 0.01));
  EXPECT_TRUE(odo.bias.cov_given);
  EXPECT_EQ(odo.bias.prior_cov, Eigen::MatrixXd::Constant(1, 1, 1e-6));
  EXPECT_FALSE(odo.scale.enabled());
  EXPECT_EQ(odo.rate, 5.0);
}

TEST(ParseSetup, CtFields) {
  const fgs::Setup s = MustParse(kCtSetup, "ct.yaml");
  ASSERT_NE(s.motion, nullptr);
  EXPECT_EQ(s.motion, FindMotionModel("ct"));
  EXPECT_STREQ(s.motion->name, "ct");
  EXPECT_EQ(s.state_dim(), 5);
  // In the model's noise_names order: q_speed, q_turn_rate.
  EXPECT_EQ(s.motion->noise_names,
            std::vector<std::string>({"q_speed", "q_turn_rate"}));
  EXPECT_EQ(s.motion_noise, std::vector<double>({0.05, 0.002}));
  EXPECT_EQ(s.AlongTrackQ(), 0.05);
  EXPECT_EQ(s.prior_t, 0.0);  // the default
  Eigen::VectorXd mean(5);
  mean << 0, 0, 8, 3.0, 0.05;
  EXPECT_EQ(s.prior_mean, mean);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(5, 5);
  cov(0, 0) = cov(1, 1) = 4;
  cov(0, 1) = cov(1, 0) = 0.1;
  cov(2, 2) = 0.25;
  cov(3, 3) = 0.01;
  cov(3, 4) = cov(4, 3) = 0.0001;
  cov(4, 4) = 0.0004;
  EXPECT_EQ(s.prior_cov, cov);
  ASSERT_EQ(s.sensors.size(), 8u);
  // Every registered type appears.
  for (const SensorTypeInfo& t : SensorTypes()) {
    bool found = false;
    for (const SensorSpec& spec : s.sensors) found |= spec.type == &t;
    EXPECT_TRUE(found) << t.name;
  }

  const SensorSpec& gyro = Sensor(s, "gyro");
  EXPECT_EQ(gyro.type, FindSensorType("yaw_rate"));
  EXPECT_EQ(gyro.R, Diag({0.005}));
  EXPECT_EQ(gyro.bias.model, ParameterModel::kRandomWalk);
  EXPECT_EQ(gyro.bias.q, Eigen::MatrixXd::Constant(1, 1, 1e-6));
  EXPECT_EQ(gyro.bias.prior_cov, Diag({0.02}));
  EXPECT_EQ(gyro.scale.prior_cov, Diag({0.01}));
  EXPECT_EQ(gyro.rate, 10.0);

  const SensorSpec& gnss = Sensor(s, "gnss");
  EXPECT_EQ(gnss.R, Diag({2.0, 2.0}));
  EXPECT_EQ(gnss.bias.model, ParameterModel::kRandomWalk);
  EXPECT_EQ(gnss.bias.q, M2(1e-4, 2e-5, 2e-5, 3e-4));
  EXPECT_TRUE(gnss.bias.cov_given);
  EXPECT_EQ(gnss.bias.prior_cov, M2(1, 0.2, 0.2, 2));

  const SensorSpec& heading = Sensor(s, "heading");
  EXPECT_EQ(heading.type, FindSensorType("heading_change"));
  EXPECT_EQ(heading.bias.model, ParameterModel::kConstant);
  EXPECT_EQ(heading.bias.prior_cov, Diag({0.001}));
  EXPECT_TRUE(heading.scale.has_value);
  EXPECT_FALSE(heading.scale.estimated());
  EXPECT_EQ(heading.scale.value, Eigen::VectorXd::Constant(1, -0.003));
  EXPECT_EQ(heading.loss.type, "soft_l1");
  EXPECT_EQ(heading.loss.scale, 2.0);
  EXPECT_EQ(heading.gate, 0.999);

  const SensorSpec& radar = Sensor(s, "radar");
  EXPECT_EQ(radar.position, Eigen::Vector2d(-100, 250.5));
  EXPECT_EQ(radar.R, M2(1.0, 0.001, 0.001, 1e-4));
  EXPECT_EQ(radar.loss.type, "arctan");

  // A constant scale without value or prior is estimated freely.
  const SensorSpec& range = Sensor(s, "range");
  EXPECT_EQ(range.scale.model, ParameterModel::kConstant);
  EXPECT_FALSE(range.scale.has_value);
  EXPECT_FALSE(range.scale.has_prior);
  EXPECT_TRUE(range.scale.estimated());
  EXPECT_EQ(Sensor(s, "bearing").position, Eigen::Vector2d(5, 5));
}

void ExpectParameterEqual(const ParameterSpec& a, const ParameterSpec& b,
                          const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(a.model, b.model);
  if (!a.enabled()) return;
  EXPECT_EQ(a.dim, b.dim);
  EXPECT_EQ(a.has_value, b.has_value);
  EXPECT_EQ(a.value, b.value);
  EXPECT_EQ(a.has_prior, b.has_prior);
  EXPECT_EQ(a.cov_given, b.cov_given);
  EXPECT_EQ(a.prior_cov, b.prior_cov);
  EXPECT_EQ(a.q, b.q);
  EXPECT_EQ(a.estimated(), b.estimated());
}

// Every field, bit for bit (Eigen's == compares exactly).
void ExpectSetupsEqual(const fgs::Setup& a, const fgs::Setup& b) {
  EXPECT_EQ(a.motion, b.motion);
  EXPECT_EQ(a.motion_noise, b.motion_noise);
  EXPECT_EQ(a.time_resolution, b.time_resolution);
  EXPECT_EQ(a.prior_t, b.prior_t);
  EXPECT_EQ(a.prior_mean, b.prior_mean);
  EXPECT_EQ(a.prior_cov, b.prior_cov);
  ASSERT_EQ(a.sensors.size(), b.sensors.size());
  for (size_t i = 0; i < a.sensors.size(); ++i) {
    const SensorSpec& x = a.sensors[i];
    const SensorSpec& y = b.sensors[i];
    SCOPED_TRACE(x.name);
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.type, y.type);
    EXPECT_EQ(x.R, y.R);
    EXPECT_EQ(x.position, y.position);
    ExpectParameterEqual(x.bias, y.bias, "bias");
    ExpectParameterEqual(x.scale, y.scale, "scale");
    EXPECT_EQ(x.loss.type, y.loss.type);
    if (x.loss.type != "none") EXPECT_EQ(x.loss.scale, y.loss.scale);
    EXPECT_EQ(x.gate, y.gate);
    EXPECT_EQ(x.rate, y.rate);
  }
}

TEST(ParseSetup, TimeResolutionAndSensorNames) {
  const fgs::Setup d = MustParse(kCvSetup, "cv.yaml");
  EXPECT_EQ(d.time_resolution, kDefaultTimeResolution);
  const std::vector<std::string> names = d.SensorNames();
  ASSERT_EQ(names.size(), d.sensors.size());
  for (size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(names[i], d.sensors[i].name);
    EXPECT_EQ(d.FindSensor(names[i]), static_cast<int>(i));
  }
  const fgs::Setup s =
      MustParse(std::string("time_resolution: 0.002\n") + kCvSetup, "t.yaml");
  EXPECT_EQ(s.time_resolution, 0.002);
  // Written back only when it is not the default, and read back the same.
  const std::string yaml = SetupToYaml(s);
  EXPECT_NE(yaml.find("time_resolution"), std::string::npos) << yaml;
  EXPECT_EQ(MustParse(yaml, "b.yaml").time_resolution, 0.002);
  EXPECT_EQ(SetupToYaml(d).find("time_resolution"), std::string::npos);
}

TEST(SetupToYaml, RoundTripsEveryField) {
  for (const char* text : {kCvSetup, kCtSetup}) {
    const fgs::Setup a = MustParse(text, "a.yaml");
    const std::string yaml = SetupToYaml(a);
    const fgs::Setup b = MustParse(yaml, "b.yaml");
    SCOPED_TRACE(yaml);
    ExpectSetupsEqual(a, b);
    // Writing again gives the same text.
    EXPECT_EQ(SetupToYaml(b), yaml);
  }
}

// Values that decimal text represents only approximately, with the
// extremes of magnitude: 17 significant digits carry each double exactly;
// a std is written back as sqrt(std^2), which must square to the same
// variance.
TEST(SetupToYaml, RoundTripsAwkwardValuesExactly) {
  fgs::Setup a = MustParse(kCvSetup, "a.yaml");
  a.motion_noise[0] = 1.0 / 3.0;  // q
  a.prior_t = -12345.678901234567;
  a.prior_mean << 0.1, 1e-300, -7.0 / 11.0, 6.02214076e23;
  a.prior_cov(0, 1) = a.prior_cov(1, 0) = 0.1 / 3.0;
  SensorSpec& gnss = a.sensors[0];
  gnss.R << 0.1 * 0.1, 1.0 / 7.0 * 0.01, 1.0 / 7.0 * 0.01, 2.0 / 3.0;
  gnss.position << 1.0 / 3.0, -2.0 / 3.0;
  gnss.bias.prior_cov = Diag({0.3, 1.1});  // std written as sqrt(0.09...)
  gnss.loss.scale = 2.0 / 3.0;
  gnss.gate = 0.9973002039367398;
  gnss.rate = 1.0 / 3.0;
  SensorSpec& radar = a.sensors[1];
  radar.bias.q = M2(1.0 / 3.0 * 1e-6, 1e-8 / 7.0, 1e-8 / 7.0, 2.0 / 3.0 * 1e-6);
  radar.bias.prior_cov = Diag({0.7, 1.0 / 3.0});
  a.sensors[2].bias.value = Eigen::VectorXd::Constant(1, -0.1 / 3.0);
  const std::string yaml = SetupToYaml(a);
  const fgs::Setup b = MustParse(yaml, "b.yaml");
  SCOPED_TRACE(yaml);
  ExpectSetupsEqual(a, b);
}

// A handful of faults, each "path:line: what" (the full catalogue of bad
// input is tested elsewhere).
struct Fault {
  std::string yaml;
  std::string prefix;  // path:line:
  std::string words;   // part of the message
};

TEST(ParseSetup, FaultsNameFileLineAndWhat) {
  const std::string head =
      "state: cv\n"
      "motion: {q: 1}\n"
      "prior: {mean: [0, 0, 0, 0], std: [1, 1, 1, 1]}\n"
      "sensors:\n";
  const Fault faults[] = {
      {head + "  g:\n    type: gnss_positon\n    std: [1, 1]\n",
       "bad.yaml:6: ", "unknown sensor type 'gnss_positon'"},
      {head + "  g:\n    type: gnss_position\n    R: [[1, 2], [2, 1]]\n",
       "bad.yaml:7: ", "not symmetric positive definite"},
      {head + "  g:\n    type: yaw_rate\n    std: [0.1]\n",
       "bad.yaml:6: ", "which a cv state does not have"},
      {head + "  g:\n    type: gnss_position\n    std: [1, 1, 1]\n",
       "bad.yaml:7: ", "must have 2 values"},
      {head + "  g:\n    type: gnss_position\n    std: [1, 1]\n"
              "    scale: {model: constant}\n",
       "bad.yaml:8: ", "has no scale error"},
      {head + "  g:\n    type: range\n    std: [0.1]\n"
              "    bias: {model: random_walk, prior_std: [1]}\n",
       "bad.yaml:8: ", "random_walk needs q"},
      {"state: ca\n" + head.substr(head.find('\n') + 1),
       "bad.yaml:1: ", "state must be one of cv, ct"},
      {"time_resolution: 2\n" + head +
           "  g: {type: gnss_position, std: [1, 1]}\n",
       "bad.yaml:1: ", "time_resolution must be at most 1 s"},
      {"state: cv\nmotion: {q: one}\n", "bad.yaml:2: ", "not a number"},
      {"state: cv\nmotion: {q: 1\n", "bad.yaml:", "invalid YAML"},
  };
  for (const Fault& f : faults) {
    fgs::Setup s;
    const Status st = ParseSetup(f.yaml, "bad.yaml", &s);
    ASSERT_FALSE(st.ok()) << f.yaml;
    EXPECT_EQ(st.message().rfind(f.prefix, 0), 0u) << st.message();
    EXPECT_NE(st.message().find(f.words), std::string::npos) << st.message();
    EXPECT_EQ(st.message().find('\n'), std::string::npos) << "one line";
  }
}

}  // namespace
}  // namespace fgs
