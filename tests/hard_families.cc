// The hard-family simulator; see hard_families.h for the three families.

#include "tests/hard_families.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <set>

#include "Eigen/Cholesky"
#include "Eigen/Core"

namespace fgs::testing {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDt = 1e-3;  // the simulation grid, s (times are integer ms)

// Wraps an angle to (-pi, pi].
double Wrap(double a) {
  const double w = std::remainder(a, 2 * kPi);  // in [-pi, pi]
  return w <= -kPi ? w + 2 * kPi : w;
}

// The shortest of %.15g, %.16g, %.17g that reads back as the same double.
std::string Fmt(double v) {
  char buf[32];
  for (int precision = 15; precision <= 17; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

std::string Seconds(int64_t ms) {
  return Fmt(static_cast<double>(ms) / 1000.0);
}

// "[a, b, c]" for a YAML flow sequence.
std::string List(const std::vector<double>& v) {
  std::string out = "[";
  for (size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + Fmt(v[i]);
  return out + "]";
}

// One stream of random numbers per (seed, stream); streams are independent.
class Rng {
 public:
  Rng(uint64_t seed, uint32_t stream) {
    std::seed_seq seq{static_cast<uint32_t>(seed),
                      static_cast<uint32_t>(seed >> 32), stream};
    engine_.seed(seq);
  }
  double Normal(double std) { return std * normal_(engine_); }
  double Uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(engine_);
  }
  int UniformInt(int lo, int hi) {
    return std::uniform_int_distribution<int>(lo, hi)(engine_);
  }

 private:
  std::mt19937_64 engine_;
  std::normal_distribution<double> normal_;
};

enum Stream : uint32_t {
  kFarStartStream = 1,
  kOutageStream = 2,
  kPlazaCalibrationStream = 3,
  kPlazaTrainStream = 4,
  kPlazaTestStream = 5,
};

// One log row; sensor indexes the case's sensor names, whose order is also the
// order of rows at equal times.
struct Row {
  int64_t ms;
  int sensor;
  std::vector<double> y;
};

std::string LogCsv(std::vector<Row> rows,
                   const std::vector<std::string>& names) {
  std::stable_sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) {
    return a.ms != b.ms ? a.ms < b.ms : a.sensor < b.sensor;
  });
  size_t width = 0;
  for (const Row& r : rows) width = std::max(width, r.y.size());
  std::string out = "t,sensor";
  for (size_t i = 1; i <= width; ++i) out += ",y" + std::to_string(i);
  out += "\n";
  for (const Row& r : rows) {
    out += Seconds(r.ms) + "," + names[r.sensor];
    for (double v : r.y) out += "," + Fmt(v);
    out += "\n";
  }
  return out;
}

// The truth at the prior's time and at every distinct row time; state_at(ms)
// gives the n state columns at a time on the grid.
std::string TruthCsv(
    int64_t prior_ms, const std::vector<Row>& rows, int n,
    const std::function<std::vector<double>(int64_t)>& state_at) {
  std::set<int64_t> times = {prior_ms};
  for (const Row& r : rows) times.insert(r.ms);
  std::string out = "t";
  for (int i = 1; i <= n; ++i) out += ",x" + std::to_string(i);
  out += "\n";
  for (int64_t ms : times) {
    out += Seconds(ms);
    for (double v : state_at(ms)) out += "," + Fmt(v);
    out += "\n";
  }
  return out;
}

bool WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  return !f.fail();
}

// ---------------------------------------------------------------- far_start

constexpr double kFarStartQ = 0.5;
constexpr int64_t kFarStartMs = 60000;
const Eigen::Vector2d kRadarPosition(50, -20);

struct FarStartCalibration {
  Eigen::Vector2d gnss_bias;
  Eigen::Vector2d radar_bias;  // range (m), bearing (rad)
  double wheel_bias;
  double wheel_scale;
};

FarStartCalibration DrawFarStartCalibration(Rng& rng) {
  FarStartCalibration c;
  // Offsets of the size the shared cases have, well inside their priors.
  c.gnss_bias = Eigen::Vector2d(rng.Normal(1.5), rng.Normal(1.5));
  c.radar_bias = Eigen::Vector2d(rng.Normal(1.0), rng.Normal(0.03));
  c.wheel_bias = rng.Normal(0.3);
  c.wheel_scale = std::clamp(rng.Normal(0.03), -0.1, 0.1);
  return c;
}

// A draw from the prior N([0 0 5 0], diag(100 100 20 20)^2), its velocity
// redrawn until the speed lies in [5, 18] m/s (as in the shared cases).
Eigen::Vector4d DrawFarStartStart(Rng& rng) {
  Eigen::Vector4d x(rng.Normal(100), rng.Normal(100), 0, 0);
  do {
    x[2] = 5 + rng.Normal(20);
    x[3] = rng.Normal(20);
  } while (x.tail<2>().norm() < 5 || x.tail<2>().norm() > 18);
  return x;
}

// White-noise acceleration of density q per axis on the 1 ms grid, with the
// exact discrete transition and process noise; element k is the state at k ms.
std::vector<Eigen::Vector4d> SimulateCv(const Eigen::Vector4d& x0, double q,
                                        int64_t steps, Rng& rng) {
  const Eigen::Matrix2d eye = Eigen::Matrix2d::Identity();
  Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
  f.topRightCorner<2, 2>() = kDt * eye;
  Eigen::Matrix4d cov;
  cov << kDt * kDt * kDt / 3 * eye, kDt * kDt / 2 * eye,  //
      kDt * kDt / 2 * eye, kDt * eye;
  const Eigen::Matrix4d l = (q * cov).llt().matrixL();
  std::vector<Eigen::Vector4d> traj = {x0};
  traj.reserve(steps + 1);
  for (int64_t k = 0; k < steps; ++k) {
    const Eigen::Vector4d z(rng.Normal(1), rng.Normal(1), rng.Normal(1),
                            rng.Normal(1));
    traj.push_back(f * traj.back() + l * z);
  }
  return traj;
}

// gnss at 1 Hz from 1 s, radar at 5 Hz from 0.2 s, wheel at 10 Hz from 0.1 s.
std::vector<Row> FarStartRows(const std::vector<Eigen::Vector4d>& traj,
                              const FarStartCalibration& c, Rng& rng) {
  std::vector<Row> rows;
  for (int64_t ms = 100; ms <= kFarStartMs; ms += 100) {
    const Eigen::Vector4d& x = traj[ms];
    if (ms % 1000 == 0) {
      const double e1 = x[0] + c.gnss_bias[0] + rng.Normal(1);
      const double e2 = x[1] + c.gnss_bias[1] + rng.Normal(1);
      rows.push_back({ms, 0, {e1, e2}});
    }
    if (ms % 200 == 0) {
      const Eigen::Vector2d d = x.head<2>() - kRadarPosition;
      const double range = d.norm() + c.radar_bias[0] + rng.Normal(0.5);
      const double bearing =
          Wrap(std::atan2(d[1], d[0]) + c.radar_bias[1] + rng.Normal(0.005));
      rows.push_back({ms, 1, {range, bearing}});
    }
    const double speed = (1 + c.wheel_scale) * x.tail<2>().norm() +
                         c.wheel_bias + rng.Normal(0.05);
    rows.push_back({ms, 2, {speed}});
  }
  return rows;
}

const char kFarStartSetup[] = R"(state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 5, 0]
  std: [100, 100, 20, 20]
sensors:
  gnss:
    type: gnss_position
    R: [[1.0, 0.0], [0.0, 1.0]]
    bias: {model: constant, prior_std: [10, 10]}
  radar:
    type: range_bearing
    position: [50, -20]
    R: [[0.25, 0.0], [0.0, 2.5e-05]]
    bias: {model: constant, prior_std: [5, 0.2]}
  wheel:
    type: speed
    R: [[0.0025]]
    bias: {model: constant, prior_std: [1]}
    scale: {model: constant, prior_std: [0.2]}
)";

// ------------------------------------------------------------------- outage

// A ct state; phi is not wrapped (it is the integral of omega).
struct CtState {
  double p1, p2, v, phi, omega;
};

constexpr double kOutageQSpeed = 0.5;
constexpr double kOutageQTurnRate = 0.01;
constexpr double kOutageMinSpeed = 3;  // v is reflected here
constexpr int64_t kOutageMs = 300000;

// A draw from the prior N([0 0 8 0 0], diag(5 5 5 1 0.1)^2), its speed
// redrawn into [6, 12] m/s.
CtState DrawOutageStart(Rng& rng) {
  CtState x{rng.Normal(5), rng.Normal(5), 0, rng.Normal(1), rng.Normal(0.1)};
  do {
    x.v = 8 + rng.Normal(5);
  } while (x.v < 6 || x.v > 12);
  return x;
}

// One exact 1 ms step of the Wiener speed and the integrated Wiener
// (phi, omega); the position by the trapezoid of the step.
CtState OutageStep(const CtState& x, Rng& rng) {
  CtState n = x;
  n.v = x.v + rng.Normal(std::sqrt(kOutageQSpeed * kDt));
  if (n.v < kOutageMinSpeed) n.v = 2 * kOutageMinSpeed - n.v;
  const double d_omega = rng.Normal(std::sqrt(kOutageQTurnRate * kDt));
  const double d_phi =
      kDt / 2 * d_omega +
      rng.Normal(std::sqrt(kOutageQTurnRate * kDt * kDt * kDt / 12));
  n.omega = x.omega + d_omega;
  n.phi = x.phi + x.omega * kDt + d_phi;
  n.p1 = x.p1 + kDt / 2 * (x.v * std::cos(x.phi) + n.v * std::cos(n.phi));
  n.p2 = x.p2 + kDt / 2 * (x.v * std::sin(x.phi) + n.v * std::sin(n.phi));
  return n;
}

// gnss at 1 Hz from 1 s except [silent_ms, silent_ms + 60 s); gyro (with its
// random-walk bias) and wheel at 10 Hz from 0.1 s.
std::vector<Row> OutageRows(const std::vector<CtState>& traj, int64_t silent_ms,
                            Rng& rng) {
  std::vector<Row> rows;
  double gyro_bias = rng.Normal(0.05);  // at t 0
  for (int64_t ms = 100; ms <= kOutageMs; ms += 100) {
    const CtState& x = traj[ms];
    const bool silent = ms >= silent_ms && ms < silent_ms + 60000;
    if (ms % 1000 == 0 && !silent) {
      rows.push_back({ms, 0, {x.p1 + rng.Normal(2), x.p2 + rng.Normal(2)}});
    }
    gyro_bias += rng.Normal(std::sqrt(1e-6 * 0.1));
    rows.push_back({ms, 1, {x.omega + gyro_bias + rng.Normal(0.005)}});
    rows.push_back({ms, 2, {x.v + rng.Normal(0.05)}});
  }
  return rows;
}

const char kOutageSetup[] = R"(state: ct
motion: {q_speed: 0.5, q_turn_rate: 0.01}
prior:
  t: 0.0
  mean: [0.0, 0.0, 8.0, 0.0, 0.0]
  std: [5.0, 5.0, 5.0, 1.0, 0.1]
sensors:
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
  gyro:
    type: yaw_rate
    std: [0.005]
    bias: {model: random_walk, q: 1e-06, prior_std: [0.05]}
  wheel:
    type: speed
    std: [0.05]
)";

// --------------------------------------------------------------- plaza_like

constexpr int64_t kPlazaMs = 300000;
constexpr double kBeacons[4][2] = {{-30, 10}, {15, -25}, {40, 30}, {-5, 45}};
// The region the car keeps to, its centre, and how far from the edge it turns.
constexpr double kMinX = -40, kMaxX = 50, kMinY = -30, kMaxY = 50;
constexpr double kCentreX = 5, kCentreY = 10;
constexpr double kEdgeMargin = 12;
// The car's lags and perturbations (per sqrt(s), scaled down at low speed).
constexpr double kSpeedLag = 1.0, kTurnLag = 0.5;
constexpr double kSpeedDiffusion = 0.03, kTurnDiffusion = 0.005;
constexpr double kTurnSpeed = 1.5;  // the car slows to this in a turn

struct PlazaCalibration {
  double wheel_scale, heading_scale, heading_bias, beacon_scale, beacon_bias;
};

PlazaCalibration DrawPlazaCalibration(uint64_t seed) {
  Rng rng(seed, kPlazaCalibrationStream);
  PlazaCalibration c;
  c.wheel_scale = rng.Uniform(-0.03, 0.03);
  c.heading_scale = rng.Uniform(-0.01, 0.01);
  c.heading_bias = rng.Uniform(-0.005, 0.005);
  c.beacon_scale = rng.Uniform(0.03, 0.08);
  c.beacon_bias = rng.Uniform(-0.3, 0.3);
  return c;
}

// The car's state; dist is the path length since the start.
struct DriveState {
  double p1 = 0, p2 = 0, v = 0, phi = 0, omega = 0, dist = 0;
};

// Straight legs at 1.5-3 m/s joined by right-angle turns, a stop of 5-20 s
// at the end of the first leg after each 50-90 s, and a turn back toward the
// centre near the edge of the region.  Times in s since the start.
class Planner {
 public:
  explicit Planner(Rng* rng) : rng_(rng) {
    StartRest(0, rng_->Uniform(4, 6));
    next_stop_ = rng_->Uniform(50, 90);
  }

  // The commanded speed and turn rate at time t.
  void Command(double t, const DriveState& x, double* speed, double* rate) {
    if (t >= mode_end_ || (mode_ == Mode::kStraight && Leaving(x))) Next(t, x);
    *speed = mode_ == Mode::kRest       ? 0
             : mode_ == Mode::kStraight ? leg_speed_
                                        : std::min(leg_speed_, kTurnSpeed);
    *rate = mode_ == Mode::kTurn ? turn_rate_ : 0;
  }

 private:
  enum class Mode { kRest, kStraight, kTurn };

  void Next(double t, const DriveState& x) {
    if (mode_ != Mode::kStraight) {
      StartLeg(t);
    } else if (t >= next_stop_ && !Leaving(x)) {
      StartRest(t, rng_->Uniform(5, 20));
      next_stop_ = mode_end_ + rng_->Uniform(50, 90);
    } else {
      StartTurn(t, TurnSign(x));
    }
  }
  void StartRest(double t, double duration) {
    mode_ = Mode::kRest;
    mode_end_ = t + duration;
  }
  void StartLeg(double t) {
    mode_ = Mode::kStraight;
    leg_speed_ = rng_->Uniform(1.5, 3);
    mode_end_ = t + rng_->Uniform(8, 20);
  }
  void StartTurn(double t, double sign) {
    mode_ = Mode::kTurn;
    const double rate = rng_->Uniform(0.3, 0.4);
    turn_rate_ = sign * rate;
    mode_end_ = t + kPi / 2 / rate;  // the lag keeps the integral: pi/2
  }
  static bool NearEdge(const DriveState& x) {
    return x.p1 > kMaxX - kEdgeMargin || x.p1 < kMinX + kEdgeMargin ||
           x.p2 > kMaxY - kEdgeMargin || x.p2 < kMinY + kEdgeMargin;
  }
  // Near an edge, moving, and heading out of the region.
  static bool Leaving(const DriveState& x) {
    const double c = std::cos(x.phi), s = std::sin(x.phi);
    return x.v > 0.5 && ((x.p1 > kMaxX - kEdgeMargin && c > 0.2) ||
                         (x.p1 < kMinX + kEdgeMargin && c < -0.2) ||
                         (x.p2 > kMaxY - kEdgeMargin && s > 0.2) ||
                         (x.p2 < kMinY + kEdgeMargin && s < -0.2));
  }
  // +1 (left) or -1 (right): toward the centre near the edge, else at random.
  double TurnSign(const DriveState& x) {
    if (!NearEdge(x)) return rng_->Uniform(0, 1) < 0.5 ? 1 : -1;
    const double left = -std::sin(x.phi) * (kCentreX - x.p1) +
                        std::cos(x.phi) * (kCentreY - x.p2);
    return left >= 0 ? 1 : -1;
  }

  Rng* rng_;
  Mode mode_ = Mode::kRest;
  double mode_end_ = 0;
  double leg_speed_ = 0;
  double turn_rate_ = 0;
  double next_stop_ = 0;
};

// One 1 ms step of the car: speed and turn rate follow the commands through
// first-order lags plus perturbations that vanish at rest; heading, position
// and path length by the trapezoid of the step.
DriveState DriveStep(const DriveState& x, double speed_cmd, double rate_cmd,
                     Rng& rng) {
  const double moving = std::min(1.0, x.v / 0.5);
  const double sqrt_dt = std::sqrt(kDt);
  DriveState n = x;
  n.v = x.v + (speed_cmd - x.v) * -std::expm1(-kDt / kSpeedLag) +
        rng.Normal(kSpeedDiffusion * moving * sqrt_dt);
  n.v = std::max(n.v, 0.0);
  n.omega = x.omega + (rate_cmd - x.omega) * -std::expm1(-kDt / kTurnLag) +
            rng.Normal(kTurnDiffusion * moving * sqrt_dt);
  n.phi = x.phi + kDt / 2 * (x.omega + n.omega);
  n.p1 = x.p1 + kDt / 2 * (x.v * std::cos(x.phi) + n.v * std::cos(n.phi));
  n.p2 = x.p2 + kDt / 2 * (x.v * std::sin(x.phi) + n.v * std::sin(n.phi));
  n.dist = x.dist + kDt / 2 * (x.v + n.v);
  return n;
}

// The drive from rest at the origin; element k is the state k ms after the
// start.
std::vector<DriveState> SimulateDrive(double heading, int64_t steps, Rng& rng) {
  Planner planner(&rng);
  std::vector<DriveState> traj(1);
  traj[0].phi = heading;
  traj.reserve(steps + 1);
  for (int64_t k = 0; k < steps; ++k) {
    double speed = 0, rate = 0;
    planner.Command(k * kDt, traj.back(), &speed, &rate);
    traj.push_back(DriveStep(traj.back(), speed, rate, rng));
  }
  return traj;
}

// wheel and heading at 10 Hz over the intervals since their previous rows (the
// prior's time for the first); beacon i every 0.92 s +- 1 ms from
// 0.23 (i + 1) s.  Times are ms since the prior.
std::vector<Row> PlazaRows(const std::vector<DriveState>& traj,
                           const PlazaCalibration& c, Rng& rng) {
  std::vector<Row> rows;
  for (int64_t ms = 100; ms <= kPlazaMs; ms += 100) {
    const DriveState &a = traj[ms - 100], &b = traj[ms];
    const double distance =
        (1 + c.wheel_scale) * (b.dist - a.dist) + rng.Normal(0.005);
    const double turn = Wrap((1 + c.heading_scale) * (b.phi - a.phi) +
                             c.heading_bias * 0.1 + rng.Normal(0.002));
    rows.push_back({ms, 0, {distance}});
    rows.push_back({ms, 1, {turn}});
  }
  for (int i = 0; i < 4; ++i) {
    for (int64_t j = 0;; ++j) {
      const int64_t ms = 230 * (i + 1) + 920 * j + rng.UniformInt(-1, 1);
      if (ms > kPlazaMs) break;
      const DriveState& x = traj[ms];
      const double range =
          std::hypot(x.p1 - kBeacons[i][0], x.p2 - kBeacons[i][1]);
      const double y =
          (1 + c.beacon_scale) * range + c.beacon_bias + rng.Normal(0.5);
      rows.push_back({ms, 2 + i, {y}});
    }
  }
  return rows;
}

std::vector<std::string> PlazaSensorNames() {
  return {"wheel", "heading", "beacon_0", "beacon_1", "beacon_2", "beacon_3"};
}

std::string PlazaSetup(double prior_t, const std::vector<double>& mean) {
  std::string out = "state: ct\nmotion: {q_speed: 0.5, q_turn_rate: 0.5}\n";
  out += "prior:\n  t: " + Fmt(prior_t) + "\n  mean: " + List(mean) +
         "\n  std: [1.0, 1.0, 3.0, 0.2, 0.5]\nsensors:\n";
  out += R"(  wheel:
    type: distance
    std: [0.005]
    scale: {model: constant, prior_std: [0.1]}
  heading:
    type: heading_change
    std: [0.002]
    bias: {model: constant, prior_std: [0.05]}
    scale: {model: constant, prior_std: [0.1]}
)";
  for (int i = 0; i < 4; ++i) {
    out += "  beacon_" + std::to_string(i) + ":\n    type: range\n" +
           "    position: " + List({kBeacons[i][0], kBeacons[i][1]}) + "\n" +
           "    std: [0.5]\n" +
           "    bias: {model: constant, prior_std: [3.0]}\n" +
           "    scale: {model: constant, prior_std: [0.2]}\n";
  }
  return out;
}

std::vector<std::pair<std::string, std::vector<double>>> PlazaTrueValues(
    const PlazaCalibration& c) {
  std::vector<std::pair<std::string, std::vector<double>>> v = {
      {"wheel.scale", {c.wheel_scale}},
      {"heading.scale", {c.heading_scale}},
      {"heading.bias", {c.heading_bias}}};
  for (int i = 0; i < 4; ++i) {
    v.push_back({"beacon_" + std::to_string(i) + ".scale", {c.beacon_scale}});
  }
  for (int i = 0; i < 4; ++i) {
    v.push_back({"beacon_" + std::to_string(i) + ".bias", {c.beacon_bias}});
  }
  return v;
}

// One drive with its prior at prior_ms; the rows' times are shifted there.
HardCase MakePlazaDrive(const std::string& name, int64_t prior_ms,
                        const PlazaCalibration& c, Rng& rng) {
  const double heading = rng.Uniform(-kPi, kPi);
  const std::vector<DriveState> traj = SimulateDrive(heading, kPlazaMs, rng);
  std::vector<Row> rows = PlazaRows(traj, c, rng);
  for (Row& r : rows) r.ms += prior_ms;
  // The car starts at rest; the prior knows that, and the pose to its std.
  const std::vector<double> mean = {rng.Normal(1), rng.Normal(1), 0.0,
                                    Wrap(heading + rng.Normal(0.2)), 0.0};
  HardCase out;
  out.name = name;
  out.setup_yaml = PlazaSetup(prior_ms / 1000.0, mean);
  out.truth_csv = TruthCsv(prior_ms, rows, 5, [&](int64_t ms) {
    const DriveState& x = traj[ms - prior_ms];
    return std::vector<double>{x.p1, x.p2, x.v, Wrap(x.phi), x.omega};
  });
  out.log_csv = LogCsv(std::move(rows), PlazaSensorNames());
  out.true_values = PlazaTrueValues(c);
  return out;
}

}  // namespace

HardCase MakeFarStartCase(uint64_t seed) {
  Rng rng(seed, kFarStartStream);
  const FarStartCalibration c = DrawFarStartCalibration(rng);
  const std::vector<Eigen::Vector4d> traj =
      SimulateCv(DrawFarStartStart(rng), kFarStartQ, kFarStartMs, rng);
  const std::vector<Row> rows = FarStartRows(traj, c, rng);
  HardCase out;
  out.name = "far_start_" + std::to_string(seed);
  out.setup_yaml = kFarStartSetup;
  out.log_csv = LogCsv(rows, {"gnss", "radar", "wheel"});
  out.truth_csv = TruthCsv(0, rows, 4, [&](int64_t ms) {
    const Eigen::Vector4d& x = traj[ms];
    return std::vector<double>(x.data(), x.data() + 4);
  });
  out.true_values = {{"gnss.bias", {c.gnss_bias[0], c.gnss_bias[1]}},
                     {"radar.bias", {c.radar_bias[0], c.radar_bias[1]}},
                     {"wheel.bias", {c.wheel_bias}},
                     {"wheel.scale", {c.wheel_scale}}};
  return out;
}

HardCase MakeOutageCase(uint64_t seed) {
  Rng rng(seed, kOutageStream);
  std::vector<CtState> traj = {DrawOutageStart(rng)};
  traj.reserve(kOutageMs + 1);
  for (int64_t k = 0; k < kOutageMs; ++k) {
    traj.push_back(OutageStep(traj.back(), rng));
  }
  const auto silent_ms = static_cast<int64_t>(rng.Uniform(100000, 180000));
  const std::vector<Row> rows = OutageRows(traj, silent_ms, rng);
  HardCase out;
  out.name = "outage_" + std::to_string(seed);
  out.setup_yaml = kOutageSetup;
  out.log_csv = LogCsv(rows, {"gnss", "gyro", "wheel"});
  out.truth_csv = TruthCsv(0, rows, 5, [&](int64_t ms) {
    const CtState& x = traj[ms];
    return std::vector<double>{x.p1, x.p2, x.v, Wrap(x.phi), x.omega};
  });
  return out;
}

std::pair<HardCase, HardCase> MakePlazaLikeCases(uint64_t seed) {
  const PlazaCalibration c = DrawPlazaCalibration(seed);
  const std::string name = "plaza_like_" + std::to_string(seed);
  Rng train_rng(seed, kPlazaTrainStream);
  Rng test_rng(seed, kPlazaTestStream);
  return {MakePlazaDrive(name + "/train", 100000, c, train_rng),
          MakePlazaDrive(name + "/test", 5000000, c, test_rng)};
}

bool WriteHardCase(const HardCase& c, const std::string& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return false;
  const std::string base = dir + "/";
  bool ok = WriteText(base + "setup.yaml", c.setup_yaml) &&
            WriteText(base + "log.csv", c.log_csv) &&
            WriteText(base + "truth.csv", c.truth_csv);
  if (ok && !c.true_values.empty()) {
    std::string text;
    for (const auto& [name, values] : c.true_values) {
      text += name;
      for (double v : values) text += " " + Fmt(v);
      text += "\n";
    }
    ok = WriteText(base + "true.txt", text);
  }
  return ok;
}

}  // namespace fgs::testing
