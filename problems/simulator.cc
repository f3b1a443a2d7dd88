#include "problems/simulator.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "Eigen/Cholesky"
#include "factors/angles.h"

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

// The truth (angles unwrapped) and its running integrals.
struct Truth {
  Eigen::VectorXd x;
  double distance = 0.0;  // integral of the speed
};

// One step of the process; with reversion > 0 (exp(-h / reversion_time))
// the driven components then move that share of their way back to the
// prior's mean.
void Step(const Setup& setup, double h, double reversion, Gaussian* g,
          Truth* s) {
  const MotionModelInfo& motion = *setup.motion;
  const double speed_a = motion.speed(s->x.data());
  motion.simulate_step(
      setup.motion_noise.data(), h, [g]() { return g->Next(); }, s->x.data());
  if (reversion > 0.0) {
    for (int i = 0; i < motion.dim; ++i) {
      if (!motion.is_driven[i]) continue;
      const double mean = setup.prior_mean[i];
      s->x[i] = mean + (s->x[i] - mean) * reversion;
    }
  }
  s->distance += 0.5 * h * (speed_a + motion.speed(s->x.data()));
}

// The truth as reported: angles wrapped.
Eigen::VectorXd Wrapped(const MotionModelInfo& motion, Eigen::VectorXd x) {
  for (int i = 0; i < motion.dim; ++i) {
    if (motion.IsAngle(i)) x[i] = WrapAngle(x[i]);
  }
  return x;
}

}  // namespace

Status Simulate(const Setup& setup, double duration, uint64_t seed,
                Simulation* sim) {
  return Simulate(setup, duration, seed, SimulationOptions(), sim);
}

Status Simulate(const Setup& setup, double duration, uint64_t seed,
                const SimulationOptions& options, Simulation* sim) {
  if (!(duration > 0.0) || !std::isfinite(duration)) {
    return Status::Error("the duration must be a positive number of seconds");
  }
  if (!(options.reversion_time >= 0.0) ||
      !std::isfinite(options.reversion_time)) {
    return Status::Error(
        "the reversion time must be 0 (none) or a positive number of seconds");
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

  // True biases and scales: true_value, a held value, a draw from the prior
  // (centred at value), or zero.
  auto true_value = [&g](const ParameterSpec& p) -> Eigen::VectorXd {
    if (p.has_true_value) return p.true_value;
    const int dim = p.has_prior ? static_cast<int>(p.prior_cov.rows()) : p.dim;
    const Eigen::VectorXd mean =
        p.has_value ? p.value : Eigen::VectorXd::Zero(dim);
    return p.has_prior ? Eigen::VectorXd(mean + g.Draw(p.prior_cov)) : mean;
  };
  std::vector<Eigen::VectorXd> bias(num_sensors);
  std::vector<double> scale(num_sensors, 0.0);
  for (int s = 0; s < num_sensors; ++s) {
    const SensorSpec& spec = setup.sensors[s];
    if (spec.bias.enabled()) bias[s] = true_value(spec.bias);
    if (spec.scale.enabled()) scale[s] = true_value(spec.scale)[0];
    if (spec.bias.model == ParameterModel::kConstant)
      sim->true_parameters.push_back({t0, spec.name, bias[s], {}});
    if (spec.scale.enabled()) {
      sim->true_parameters.push_back({t0,
                                      spec.name + ":scale",
                                      Eigen::VectorXd::Constant(1, scale[s]),
                                      {}});
    }
  }

  const MotionModelInfo& motion = *setup.motion;
  Truth truth;
  truth.x = setup.prior_mean + g.Draw(setup.prior_cov);
  sim->t.push_back(t0);
  sim->x.push_back(Wrapped(motion, truth.x));
  std::vector<Truth> last(num_sensors, truth);  // at each sensor's previous row
  std::vector<double> last_t(num_sensors, t0);
  double t = t0;
  constexpr double kMaxStep = 0.005;
  for (const auto& [te, s] : events) {
    if (te > t) {
      const int steps = static_cast<int>(std::ceil((te - t) / kMaxStep));
      const double h = (te - t) / steps;
      const double reversion = options.reversion_time > 0.0
                                   ? std::exp(-h / options.reversion_time)
                                   : 0.0;
      for (int i = 0; i < steps; ++i) Step(setup, h, reversion, &g, &truth);
      t = te;
      sim->t.push_back(t);
      sim->x.push_back(Wrapped(motion, truth.x));
    }
    const SensorSpec& spec = setup.sensors[s];
    const SensorTypeInfo& type = *spec.type;
    const double dt = t - last_t[s];
    if (spec.bias.model == ParameterModel::kRandomWalk && last_t[s] > t0) {
      bias[s] += g.Draw(spec.bias.q * dt);
    }
    if (spec.bias.model == ParameterModel::kRandomWalk)
      sim->true_parameters.push_back({t, spec.name, bias[s], {}});
    double h[2] = {0.0, 0.0};
    if (type.integral == Integral::kSpeed) {
      h[0] = truth.distance - last[s].distance;
    } else if (type.integral == Integral::kTurnRate) {
      h[0] = motion.heading(truth.x.data()) - motion.heading(last[s].x.data());
    } else {
      SensorContext context;
      context.position[0] = spec.position[0];
      context.position[1] = spec.position[1];
      const double* x[] = {truth.x.data()};
      type.predict(motion.index, x, context, h);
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
