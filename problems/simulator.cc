#include "problems/simulator.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "Eigen/Cholesky"
#include "factors/angles.h"
#include "factors/cv_motion_factor.h"

namespace fgs {
namespace {

class Gaussian {
 public:
  explicit Gaussian(uint64_t seed) : rng_(seed) {}
  double Next() { return normal_(rng_); }
  // A draw from N(0, cov).
  Eigen::VectorXd Draw(const Eigen::MatrixXd& cov) {
    Eigen::VectorXd n(cov.rows());
    for (int i = 0; i < n.size(); ++i) n[i] = Next();
    return cov.llt().matrixL() * n;
  }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_;
};

// The truth and its running integrals.
struct Truth {
  Eigen::VectorXd x;
  double distance = 0.0;  // integral of the speed
  double heading = 0.0;   // ct: the unwrapped heading
};

void Step(const Setup& setup, double h, Gaussian* g, Truth* s) {
  Eigen::VectorXd& x = s->x;
  if (setup.state == StateType::kCv) {
    const double speed_a = std::hypot(x[2], x[3]);
    x = CvMotionFactor::Transition(h) * x +
        g->Draw(CvMotionFactor::ProcessNoise(h, setup.q));
    s->distance += 0.5 * h * (speed_a + std::hypot(x[2], x[3]));
    return;
  }
  const double v_a = x[2];
  const double phi_a = s->heading;
  x[2] += std::sqrt(setup.q_speed * h) * g->Next();
  Eigen::Matrix2d c;
  c << h * h * h / 3.0, h * h / 2.0, h * h / 2.0, h;
  const Eigen::Vector2d w = g->Draw(setup.q_turn_rate * c);
  s->heading += x[4] * h + w[0];
  x[4] += w[1];
  x[0] += 0.5 * h * (v_a * std::cos(phi_a) + x[2] * std::cos(s->heading));
  x[1] += 0.5 * h * (v_a * std::sin(phi_a) + x[2] * std::sin(s->heading));
  x[3] = WrapAngle(s->heading);
  s->distance += 0.5 * h * (v_a + x[2]);
}

}  // namespace

Status Simulate(const Setup& setup, double duration, uint64_t seed,
                Simulation* sim) {
  if (!(duration > 0.0) || !std::isfinite(duration)) {
    return Status::Error("the duration must be a positive number of seconds");
  }
  *sim = Simulation();
  Gaussian g(seed);
  const double t0 = setup.prior_t;
  const int num_sensors = static_cast<int>(setup.sensors.size());

  // Row times: (t, sensor), sorted by time, then sensor.
  std::vector<std::pair<double, int>> events;
  for (int s = 0; s < num_sensors; ++s) {
    const double rate = setup.sensors[s].rate;
    const double count = std::floor(duration * rate + 1e-9);
    if (count > 5e7)
      return Status::Error("too many rows: lower the rate or duration");
    for (int i = 1; i <= static_cast<int>(count); ++i)
      events.push_back({t0 + i / rate, s});
  }
  std::sort(events.begin(), events.end());

  // True biases and scales.
  std::vector<Eigen::VectorXd> bias(num_sensors);
  std::vector<double> scale(num_sensors, 0.0);
  for (int s = 0; s < num_sensors; ++s) {
    const SensorSpec& spec = setup.sensors[s];
    if (spec.bias.enabled()) {
      bias[s] = spec.bias.has_value   ? spec.bias.value
                : spec.bias.has_prior ? g.Draw(spec.bias.prior_cov)
                                      : Eigen::VectorXd::Zero(spec.type->dim);
    }
    if (spec.scale.enabled()) {
      scale[s] = spec.scale.has_value   ? spec.scale.value[0]
                 : spec.scale.has_prior ? g.Draw(spec.scale.prior_cov)[0]
                                        : 0.0;
    }
  }

  Truth truth;
  truth.x = setup.prior_mean + g.Draw(setup.prior_cov);
  if (setup.state == StateType::kCt) {
    truth.heading = truth.x[3];
    truth.x[3] = WrapAngle(truth.x[3]);
  }
  sim->t.push_back(t0);
  sim->x.push_back(truth.x);
  std::vector<Truth> last(num_sensors, truth);  // at each sensor's previous row
  std::vector<double> last_t(num_sensors, t0);
  double t = t0;
  constexpr double kMaxStep = 0.005;
  for (const auto& [te, s] : events) {
    if (te > t) {
      const int steps = static_cast<int>(std::ceil((te - t) / kMaxStep));
      const double h = (te - t) / steps;
      for (int i = 0; i < steps; ++i) Step(setup, h, &g, &truth);
      t = te;
      sim->t.push_back(t);
      sim->x.push_back(truth.x);
    }
    const SensorSpec& spec = setup.sensors[s];
    const SensorTypeInfo& type = *spec.type;
    const double dt = t - last_t[s];
    if (spec.bias.model == ParameterModel::kRandomWalk && last_t[s] > t0) {
      bias[s] += g.Draw(spec.bias.q * dt);
    }
    double h[2] = {0.0, 0.0};
    if (std::string(type.name) == "distance") {
      h[0] = truth.distance - last[s].distance;
    } else if (std::string(type.name) == "heading_change") {
      h[0] = truth.heading - last[s].heading;
    } else {
      SensorContext context;
      context.position[0] = spec.position[0];
      context.position[1] = spec.position[1];
      const double* x[] = {truth.x.data()};
      type.predict(setup.state, x, context, h);
    }
    Measurement m;
    m.t = t;
    m.sensor = s;
    m.dim = type.dim;
    const Eigen::VectorXd noise = g.Draw(spec.R);
    for (int i = 0; i < type.dim; ++i) {
      double y = (1.0 + scale[s]) * h[i] + noise[i];
      if (spec.bias.enabled()) y += (type.integrated ? dt : 1.0) * bias[s][i];
      m.y[i] = type.is_angle[i] ? WrapAngle(y) : y;
    }
    sim->rows.push_back(m);
    last[s] = truth;
    last_t[s] = t;
  }
  for (int s = 0; s < num_sensors; ++s) {
    if (setup.sensors[s].bias.enabled())
      sim->biases[setup.sensors[s].name] = bias[s];
    if (setup.sensors[s].scale.enabled())
      sim->scales[setup.sensors[s].name] = scale[s];
  }
  return Status::Ok();
}

}  // namespace fgs
