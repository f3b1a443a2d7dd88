// The generic MeasurementFactor for every registered sensor type, every
// state type it is valid for and every block layout (no bias or scale, bias,
// scale where the type allows one, both):
//
//   residual = L wrap(y - (1 + k) h(x) - s w),   L^T L = R^-1, L upper,
//   w = 1, or dt for the integrated types.
//
// Checked: the autodiff Jacobian against central differences at random
// states and near the angle wrap; the residual against hand computations
// with a full, correlated R; the wrap of angle residuals; finite values at
// degenerate geometry (the state at the sensor).

#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "factors/angles.h"
#include "factors/measurement_models.h"
#include "factors/motion_registry.h"
#include "factors/sensor_registry.h"
#include "factors/state_types.h"
#include "factors/whitening.h"
#include "gtest/gtest.h"

namespace fgs {
namespace {

using Blocks = std::vector<std::vector<double>>;

// A state type: its motion model's registry entry (factors/motion_registry.h).
using Model = const MotionModelInfo*;
Model Cv() { return FindMotionModel("cv"); }
Model Ct() { return FindMotionModel("ct"); }

// Evaluates a cost function; jacobians row-major, one per block.
bool Evaluate(const ceres::CostFunction& cost, const Blocks& x,
              Eigen::VectorXd* r, std::vector<Eigen::MatrixXd>* jacobians) {
  const int m = cost.num_residuals();
  std::vector<const double*> params;
  for (const auto& b : x) params.push_back(b.data());
  r->resize(m);
  std::vector<std::vector<double>> storage;
  std::vector<double*> jac;
  if (jacobians != nullptr) {
    for (const auto& b : x) storage.emplace_back(m * b.size());
    for (auto& s : storage) jac.push_back(s.data());
  }
  const bool ok = cost.Evaluate(params.data(), r->data(),
                                jacobians != nullptr ? jac.data() : nullptr);
  if (jacobians != nullptr) {
    jacobians->clear();
    for (size_t i = 0; i < x.size(); ++i) {
      jacobians->push_back(
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                         Eigen::RowMajor>>(
              storage[i].data(), m, static_cast<int>(x[i].size())));
    }
  }
  return ok;
}

// The autodiff Jacobian against central differences, entry by entry, to
// tol relative to the largest entry of its row (and at least tol absolute).
void ExpectJacobiansMatchNumeric(const ceres::CostFunction& cost,
                                 const Blocks& x, double tol,
                                 const std::string& where) {
  SCOPED_TRACE(where);
  ASSERT_EQ(cost.parameter_block_sizes().size(), x.size());
  for (size_t b = 0; b < x.size(); ++b) {
    ASSERT_EQ(cost.parameter_block_sizes()[b], static_cast<int>(x[b].size()));
  }
  Eigen::VectorXd r;
  std::vector<Eigen::MatrixXd> jac;
  ASSERT_TRUE(Evaluate(cost, x, &r, &jac));
  ASSERT_TRUE(r.allFinite()) << r.transpose();
  for (size_t b = 0; b < x.size(); ++b) {
    ASSERT_TRUE(jac[b].allFinite()) << "block " << b << "\n" << jac[b];
    for (size_t c = 0; c < x[b].size(); ++c) {
      const double h = 1e-6 * std::max(1.0, std::abs(x[b][c]));
      Blocks plus = x, minus = x;
      plus[b][c] += h;
      minus[b][c] -= h;
      Eigen::VectorXd rp, rm;
      ASSERT_TRUE(Evaluate(cost, plus, &rp, nullptr));
      ASSERT_TRUE(Evaluate(cost, minus, &rm, nullptr));
      const Eigen::VectorXd numeric = (rp - rm) / (2.0 * h);
      for (int i = 0; i < r.size(); ++i) {
        const double scale = std::max(1.0, jac[b].row(i).cwiseAbs().maxCoeff());
        EXPECT_NEAR(jac[b](i, c), numeric[i], tol * scale)
            << "d r" << i << " / d block" << b << "[" << c << "]";
      }
    }
  }
}

// Upper-triangular L with L^T L = R^-1, by Eigen directly (independent of
// factors/whitening.cc, which has its own test).
Eigen::MatrixXd SqrtInfo(const Eigen::MatrixXd& r) {
  const Eigen::MatrixXd info =
      r.llt().solve(Eigen::MatrixXd::Identity(r.rows(), r.cols()));
  return info.llt().matrixU();
}

Eigen::MatrixXd RandomCovariance(std::mt19937& rng, int dim) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> sd(0.05, 2.0);
  Eigen::MatrixXd a(dim, dim);
  for (int i = 0; i < dim; ++i) {
    for (int j = 0; j < dim; ++j) a(i, j) = n(rng);
  }
  Eigen::MatrixXd c =
      a * a.transpose() + 0.5 * Eigen::MatrixXd::Identity(dim, dim);
  const Eigen::VectorXd d = c.diagonal().cwiseSqrt().cwiseInverse();
  c = d.asDiagonal() * c * d.asDiagonal();  // a correlation matrix
  Eigen::VectorXd s(dim);
  for (int i = 0; i < dim; ++i) s[i] = sd(rng);
  return s.asDiagonal() * c * s.asDiagonal();
}

std::vector<double> RandomState(std::mt19937& rng, Model type) {
  std::uniform_real_distribution<double> pos(-50.0, 50.0);
  if (type == Cv()) {
    std::uniform_real_distribution<double> vel(-10.0, 10.0);
    return {pos(rng), pos(rng), vel(rng), vel(rng)};
  }
  std::uniform_real_distribution<double> speed(-2.0, 15.0);
  std::uniform_real_distribution<double> heading(-kPi, kPi);
  std::uniform_real_distribution<double> rate(-1.0, 1.0);
  return {pos(rng), pos(rng), speed(rng), heading(rng), rate(rng)};
}

// One measurement row of a sensor type: the states it reads, the context,
// the bias and scale values, and the measurement.
struct Row {
  Blocks states;
  SensorContext context;
  std::vector<double> bias;
  double scale = 0.0;
  Eigen::VectorXd y;
};

// h(x) of the row's states, in doubles, through the registry.
Eigen::VectorXd Predict(const SensorTypeInfo& info, Model type,
                        const Row& row) {
  std::vector<const double*> x;
  for (const auto& s : row.states) x.push_back(s.data());
  Eigen::VectorXd h(info.dim);
  info.predict(type->index, x.data(), row.context, h.data());
  return h;
}

// y = (1 + k) h + s w, with the angles wrapped: what the factor expects
// with no noise.
Eigen::VectorXd NoiseFree(const SensorTypeInfo& info, Model type,
                          const Row& row, bool has_bias, bool has_scale) {
  const Eigen::VectorXd h = Predict(info, type, row);
  const double w = info.integrated ? row.context.dt : 1.0;
  Eigen::VectorXd y(info.dim);
  for (int i = 0; i < info.dim; ++i) {
    y[i] = (has_scale ? 1.0 + row.scale : 1.0) * h[i] +
           (has_bias ? row.bias[i] * w : 0.0);
    if (info.is_angle[i]) y[i] = WrapAngle(y[i]);
  }
  return y;
}

// The parameter blocks in the factor's order: states, bias, scale.
Blocks Parameters(const Row& row, bool has_bias, bool has_scale) {
  Blocks p = row.states;
  if (has_bias) p.push_back(row.bias);
  if (has_scale) p.push_back({row.scale});
  return p;
}

Row RandomRow(std::mt19937& rng, const SensorTypeInfo& info, Model type) {
  std::uniform_real_distribution<double> pos(-20.0, 20.0);
  std::uniform_real_distribution<double> dt(0.05, 2.0);
  std::uniform_real_distribution<double> bias(-0.5, 0.5);
  std::uniform_real_distribution<double> scale(-0.1, 0.1);
  std::uniform_real_distribution<double> turn(-1.0, 1.0);
  Row row;
  row.context.position[0] = pos(rng);
  row.context.position[1] = pos(rng);
  row.context.dt = dt(rng);
  for (int s = 0; s < info.num_states; ++s) {
    row.states.push_back(RandomState(rng, type));
  }
  // Two-state rows: the heading changes by less than a radian in between.
  if (info.num_states == 2 && type == Ct()) {
    row.states[1][3] = WrapAngle(row.states[0][3] + turn(rng));
  }
  for (int i = 0; i < info.dim; ++i) row.bias.push_back(bias(rng));
  row.scale = scale(rng);
  return row;
}

struct Layout {
  bool bias;
  bool scale;
  std::string Name() const {
    if (bias && scale) return "bias+scale";
    if (bias) return "bias";
    if (scale) return "scale";
    return "plain";
  }
};

std::vector<Layout> LayoutsFor(const SensorTypeInfo& info) {
  std::vector<Layout> layouts = {{false, false}, {true, false}};
  if (info.allows_scale) {
    layouts.push_back({false, true});
    layouts.push_back({true, true});
  }
  return layouts;
}

std::vector<Model> StatesFor(const SensorTypeInfo& info) {
  std::vector<Model> states;
  for (Model t : {Cv(), Ct()}) {
    if (info.ValidFor(*t)) states.push_back(t);
  }
  return states;
}

std::string Where(const SensorTypeInfo& info, Model type, const Layout& layout,
                  const std::string& what) {
  return std::string(info.name) + " on " + type->name + ", " + layout.Name() +
         ": " + what;
}

std::unique_ptr<ceres::CostFunction> MakeCost(const SensorTypeInfo& info,
                                              Model type, const Row& row,
                                              const Eigen::MatrixXd& sqrt_info,
                                              const Layout& layout) {
  return std::unique_ptr<ceres::CostFunction>(
      info.create(type->index, row.y.data(), sqrt_info, row.context,
                  layout.bias, layout.scale));
}

TEST(MeasurementFactor, RegistryHasEveryDesignType) {
  for (const char* name :
       {"gnss_position", "yaw_rate", "range_bearing", "range", "bearing",
        "speed", "distance", "heading_change"}) {
    const SensorTypeInfo* info = FindSensorType(name);
    ASSERT_NE(info, nullptr) << name;
  }
  EXPECT_EQ(SensorTypes().size(), 8u);
  EXPECT_FALSE(FindSensorType("yaw_rate")->ValidFor(*Cv()));
  EXPECT_FALSE(FindSensorType("heading_change")->ValidFor(*Cv()));
  EXPECT_TRUE(FindSensorType("distance")->integrated);
  EXPECT_TRUE(FindSensorType("heading_change")->integrated);
  EXPECT_EQ(FindSensorType("distance")->num_states, 2);
  EXPECT_TRUE(FindSensorType("range_bearing")->is_angle[1]);
  EXPECT_FALSE(FindSensorType("range_bearing")->is_angle[0]);
  EXPECT_FALSE(FindSensorType("gnss_position")->allows_scale);
  EXPECT_EQ(FindSensorType("no_such_type"), nullptr);
}

// Every type, state type and layout: the Jacobian at random rows, with a
// random full R, and the measurement near the prediction.
TEST(MeasurementFactor, JacobianMatchesNumericForEveryTypeAndLayout) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.05);
  int checked = 0;
  for (const SensorTypeInfo& info : SensorTypes()) {
    for (Model type : StatesFor(info)) {
      for (const Layout& layout : LayoutsFor(info)) {
        for (int trial = 0; trial < 4; ++trial) {
          Row row = RandomRow(rng, info, type);
          row.y = NoiseFree(info, type, row, layout.bias, layout.scale);
          for (int i = 0; i < info.dim; ++i) row.y[i] += noise(rng);
          const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
          auto cost = MakeCost(info, type, row, l, layout);
          ASSERT_EQ(cost->num_residuals(), info.dim);
          ExpectJacobiansMatchNumeric(
              *cost, Parameters(row, layout.bias, layout.scale), 1e-6,
              Where(info, type, layout, "trial " + std::to_string(trial)));
          ++checked;
        }
      }
    }
  }
  // 6 types on cv and 8 on ct, with 2 layouts (no scale) or 4 each.
  EXPECT_EQ(checked, 4 * ((2 + 2 + 4 + 2 + 4 + 4) +           // cv
                          (2 + 4 + 2 + 4 + 2 + 4 + 4 + 4)));  // ct
}

// With y exactly (1 + k) h + s w the residual vanishes: the registry's h,
// the factor's h, and the placement of bias and scale agree.
TEST(MeasurementFactor, NoiseFreeMeasurementHasZeroResidual) {
  std::mt19937 rng(2);
  for (const SensorTypeInfo& info : SensorTypes()) {
    for (Model type : StatesFor(info)) {
      for (const Layout& layout : LayoutsFor(info)) {
        Row row = RandomRow(rng, info, type);
        row.y = NoiseFree(info, type, row, layout.bias, layout.scale);
        const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
        auto cost = MakeCost(info, type, row, l, layout);
        Eigen::VectorXd r;
        ASSERT_TRUE(Evaluate(*cost, Parameters(row, layout.bias, layout.scale),
                             &r, nullptr));
        EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-9)
            << Where(info, type, layout, "") << r.transpose();
      }
    }
  }
}

// The Jacobian of the residual with respect to the bias is -L w, and with
// respect to the scale -L h(x): their exact values.
TEST(MeasurementFactor, BiasAndScaleJacobianValues) {
  std::mt19937 rng(3);
  for (const SensorTypeInfo& info : SensorTypes()) {
    for (Model type : StatesFor(info)) {
      const Layout layout{true, info.allows_scale};
      Row row = RandomRow(rng, info, type);
      row.y = NoiseFree(info, type, row, layout.bias, layout.scale);
      const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
      auto cost = MakeCost(info, type, row, l, layout);
      Eigen::VectorXd r;
      std::vector<Eigen::MatrixXd> jac;
      ASSERT_TRUE(Evaluate(*cost, Parameters(row, layout.bias, layout.scale),
                           &r, &jac));
      const double w = info.integrated ? row.context.dt : 1.0;
      const Eigen::MatrixXd& j_bias = jac[info.num_states];
      EXPECT_LT((j_bias + w * l).cwiseAbs().maxCoeff(), 1e-12)
          << Where(info, type, layout, "bias") << "\n"
          << j_bias;
      if (layout.scale) {
        const Eigen::VectorXd h = Predict(info, type, row);
        const Eigen::MatrixXd& j_scale = jac[info.num_states + 1];
        EXPECT_LT((j_scale + l * h).cwiseAbs().maxCoeff(), 1e-10)
            << Where(info, type, layout, "scale") << "\n"
            << j_scale;
      }
    }
  }
}

// Targets just above and just below the negative x-axis of the sensor,
// where atan2 jumps from +pi to -pi; the measurement from the other side.
TEST(MeasurementFactor, BearingJacobianNearTheWrap) {
  std::mt19937 rng(4);
  for (const char* name : {"bearing", "range_bearing"}) {
    const SensorTypeInfo& info = *FindSensorType(name);
    for (Model type : StatesFor(info)) {
      for (const Layout& layout : LayoutsFor(info)) {
        for (double side : {1.0, -1.0}) {
          for (double offset : {1e-3, 0.05}) {
            Row row = RandomRow(rng, info, type);
            row.context.position[0] = 3.0;
            row.context.position[1] = -2.0;
            row.states[0][0] = 3.0 - 10.0;
            row.states[0][1] = -2.0 + side * offset;
            // y as if the target were mirrored across the axis.
            Row mirrored = row;
            mirrored.states[0][1] = -2.0 - side * offset;
            row.y = NoiseFree(info, type, mirrored, layout.bias, layout.scale);
            const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
            auto cost = MakeCost(info, type, row, l, layout);
            const Blocks p = Parameters(row, layout.bias, layout.scale);
            ExpectJacobiansMatchNumeric(
                *cost, p, 1e-6,
                Where(info, type, layout,
                      "side " + std::to_string(side) + " offset " +
                          std::to_string(offset)));
            // The angle error is 2 atan(offset / 10) (towards the
            // measurement, across the cut), not 2 pi less that.
            Eigen::VectorXd r;
            ASSERT_TRUE(Evaluate(*cost, p, &r, nullptr));
            const int a = info.dim - 1;  // the bearing component
            Eigen::VectorXd e = Eigen::VectorXd::Zero(info.dim);
            e[a] = side * 2.0 * std::atan2(offset, 10.0);
            const Eigen::VectorXd expected = l * e;
            EXPECT_LT((r - expected).cwiseAbs().maxCoeff(),
                      1e-9 * (1.0 + expected.cwiseAbs().maxCoeff()))
                << r.transpose() << " vs " << expected.transpose();
          }
        }
      }
    }
  }
}

// heading_change across the wrap: phi_a = pi - 0.01, phi_b = -pi + 0.01.
TEST(MeasurementFactor, HeadingChangeJacobianNearTheWrap) {
  std::mt19937 rng(5);
  const SensorTypeInfo& info = *FindSensorType("heading_change");
  for (const Layout& layout : LayoutsFor(info)) {
    for (double sign : {1.0, -1.0}) {
      Row row = RandomRow(rng, info, Ct());
      row.states[0][3] = sign * (kPi - 0.01);
      row.states[1][3] = -sign * (kPi - 0.01);
      const Eigen::VectorXd h = Predict(info, Ct(), row);
      EXPECT_NEAR(h[0], sign * 0.02, 1e-12);
      row.y = NoiseFree(info, Ct(), row, layout.bias, layout.scale);
      row.y[0] += 0.003;
      const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, 1));
      auto cost = MakeCost(info, Ct(), row, l, layout);
      ExpectJacobiansMatchNumeric(
          *cost, Parameters(row, layout.bias, layout.scale), 1e-6,
          Where(info, Ct(), layout, "sign " + std::to_string(sign)));
    }
  }
}

// The heading-reading types (yaw_rate, and the two-state ones) with the
// heading itself near +-pi.
TEST(MeasurementFactor, JacobianWithHeadingNearTheWrap) {
  std::mt19937 rng(6);
  for (const SensorTypeInfo& info : SensorTypes()) {
    for (const Layout& layout : LayoutsFor(info)) {
      for (double phi : {kPi - 1e-3, -kPi + 1e-3}) {
        Row row = RandomRow(rng, info, Ct());
        for (auto& s : row.states) s[3] = phi;
        row.y = NoiseFree(info, Ct(), row, layout.bias, layout.scale);
        const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
        auto cost = MakeCost(info, Ct(), row, l, layout);
        ExpectJacobiansMatchNumeric(
            *cost, Parameters(row, layout.bias, layout.scale), 1e-6,
            Where(info, Ct(), layout, "phi " + std::to_string(phi)));
      }
    }
  }
}

// Hand computations. R = [[4, 1.2], [1.2, 1]]: det 2.56,
// R^-1 = [[1, -1.2], [-1.2, 4]] / 2.56 = [[0.390625, -0.46875],
// [-0.46875, 1.5625]], whose upper Cholesky factor is L = [[0.625, -0.75],
// [0, 1]] (0.625^2 = 0.390625, 0.625 * -0.75 = -0.46875, 0.75^2 + 1 =
// 1.5625).
Eigen::Matrix2d HandR() {
  Eigen::Matrix2d r;
  r << 4.0, 1.2, 1.2, 1.0;
  return r;
}
Eigen::Matrix2d HandL() {
  Eigen::Matrix2d l;
  l << 0.625, -0.75, 0.0, 1.0;
  return l;
}

TEST(MeasurementFactor, HandSqrtInformationOfCorrelatedR) {
  Eigen::MatrixXd l;
  ASSERT_TRUE(SqrtInformation(HandR(), &l));
  EXPECT_LT((l - HandL()).cwiseAbs().maxCoeff(), 1e-14) << l;
}

// gnss_position, bias s = (0.5, -0.3), x = (10, 20), y = (11, 19):
// e = y - x - s = (0.5, -0.7),  L e = (0.3125 + 0.525, -0.7).
TEST(MeasurementFactor, GnssResidualByHandWithCorrelatedR) {
  const SensorTypeInfo& info = *FindSensorType("gnss_position");
  const double y[2] = {11.0, 19.0};
  for (Model type : {Cv(), Ct()}) {
    std::unique_ptr<ceres::CostFunction> cost(
        info.create(type->index, y, HandL(), SensorContext(), true, false));
    std::vector<double> x = {10.0, 20.0, 1.0, 2.0};
    if (type == Ct()) x.push_back(0.1);
    Eigen::VectorXd r;
    std::vector<Eigen::MatrixXd> jac;
    ASSERT_TRUE(Evaluate(*cost, {x, {0.5, -0.3}}, &r, &jac));
    EXPECT_NEAR(r[0], 0.8375, 1e-12);
    EXPECT_NEAR(r[1], -0.7, 1e-12);
    // d r / d x = -L [I 0].
    Eigen::MatrixXd expected = Eigen::MatrixXd::Zero(2, x.size());
    expected.leftCols(2) = -HandL();
    EXPECT_LT((jac[0] - expected).cwiseAbs().maxCoeff(), 1e-14);
  }
}

// range_bearing from p_s = (1, 2) to p = (4, 6): d = (3, 4), h = (5,
// atan2(4, 3)); y = (5.5, atan2(4, 3) + 0.1), bias (0.2, 0.05):
// e = (0.3, 0.05), L e = (0.1875 - 0.0375, 0.05).
TEST(MeasurementFactor, RangeBearingResidualByHandWithCorrelatedR) {
  const SensorTypeInfo& info = *FindSensorType("range_bearing");
  const double y[2] = {5.5, std::atan2(4.0, 3.0) + 0.1};
  SensorContext c;
  c.position[0] = 1.0;
  c.position[1] = 2.0;
  std::unique_ptr<ceres::CostFunction> cost(
      info.create(Cv()->index, y, HandL(), c, true, false));
  Eigen::VectorXd r;
  ASSERT_TRUE(
      Evaluate(*cost, {{4.0, 6.0, 0.0, 0.0}, {0.2, 0.05}}, &r, nullptr));
  EXPECT_NEAR(r[0], 0.15, 1e-12);
  EXPECT_NEAR(r[1], 0.05, 1e-12);
}

// range from p_s = (1, 2) to (4, 6): h = 5; k = 0.1, s = 0.2, y = 5.3:
// e = 5.3 - 1.1 * 5 - 0.2 = -0.4; R = 0.04, L = 5: r = -2.
TEST(MeasurementFactor, RangeResidualByHandWithScaleAndBias) {
  const SensorTypeInfo& info = *FindSensorType("range");
  const double y[1] = {5.3};
  SensorContext c;
  c.position[0] = 1.0;
  c.position[1] = 2.0;
  Eigen::MatrixXd l(1, 1);
  l << 5.0;
  std::unique_ptr<ceres::CostFunction> cost(
      info.create(Ct()->index, y, l, c, true, true));
  Eigen::VectorXd r;
  ASSERT_TRUE(
      Evaluate(*cost, {{4.0, 6.0, 3.0, 0.2, 0.1}, {0.2}, {0.1}}, &r, nullptr));
  EXPECT_NEAR(r[0], -2.0, 1e-12);
}

// Bearing from the origin to a target at bearing -pi + 0.01, measured as
// pi - 0.01: y - h = 2 pi - 0.02, wrapped to -0.02; std 0.1: r = -0.2.
TEST(MeasurementFactor, BearingResidualIsWrapped) {
  const SensorTypeInfo& info = *FindSensorType("bearing");
  const double y[1] = {kPi - 0.01};
  Eigen::MatrixXd l(1, 1);
  l << 10.0;
  std::unique_ptr<ceres::CostFunction> cost(
      info.create(Cv()->index, y, l, SensorContext(), false, false));
  const double b = -kPi + 0.01;
  Eigen::VectorXd r;
  ASSERT_TRUE(Evaluate(*cost, {{10 * std::cos(b), 10 * std::sin(b), 1.0, 1.0}},
                       &r, nullptr));
  EXPECT_NEAR(r[0], -0.2, 1e-12);
  // And the other way round: measured -pi + 0.01, true pi - 0.01.
  const double y2[1] = {-kPi + 0.01};
  std::unique_ptr<ceres::CostFunction> cost2(
      info.create(Cv()->index, y2, l, SensorContext(), false, false));
  ASSERT_TRUE(Evaluate(
      *cost2, {{10 * std::cos(-b), 10 * std::sin(-b), 1.0, 1.0}}, &r, nullptr));
  EXPECT_NEAR(r[0], 0.2, 1e-12);
  // range_bearing wraps only its bearing component.
  const SensorTypeInfo& rb = *FindSensorType("range_bearing");
  const double y3[2] = {10.5, kPi - 0.01};
  Eigen::MatrixXd l2 = Eigen::MatrixXd::Identity(2, 2);
  l2(1, 1) = 10.0;
  std::unique_ptr<ceres::CostFunction> cost3(
      rb.create(Cv()->index, y3, l2, SensorContext(), false, false));
  ASSERT_TRUE(Evaluate(*cost3, {{10 * std::cos(b), 10 * std::sin(b), 1.0, 1.0}},
                       &r, nullptr));
  EXPECT_NEAR(r[0], 0.5, 1e-12);
  EXPECT_NEAR(r[1], -0.2, 1e-12);
}

// distance on cv over dt = 0.4 from speed 3 to speed 5: h = 1.6; k = 0.05,
// s = 0.5 (a rate, weighted by dt): y = 2.0, e = 2.0 - 1.68 - 0.2 = 0.12;
// R = 0.01: r = 1.2.
TEST(MeasurementFactor, DistanceResidualByHandUsesBiasRateTimesDt) {
  const SensorTypeInfo& info = *FindSensorType("distance");
  const double y[1] = {2.0};
  SensorContext c;
  c.dt = 0.4;
  Eigen::MatrixXd l(1, 1);
  l << 10.0;
  std::unique_ptr<ceres::CostFunction> cost(
      info.create(Cv()->index, y, l, c, true, true));
  Eigen::VectorXd r;
  ASSERT_TRUE(Evaluate(
      *cost, {{0.0, 0.0, 1.8, 2.4}, {1.0, 1.0, 3.0, 4.0}, {0.5}, {0.05}}, &r,
      nullptr));
  EXPECT_NEAR(r[0], 1.2, 1e-12);
  // On ct the speed is v itself.
  std::unique_ptr<ceres::CostFunction> ct_cost(
      info.create(Ct()->index, y, l, c, true, true));
  ASSERT_TRUE(Evaluate(
      *ct_cost,
      {{0.0, 0.0, 3.0, 1.0, 0.0}, {1.0, 1.0, 5.0, -2.0, 0.3}, {0.5}, {0.05}},
      &r, nullptr));
  EXPECT_NEAR(r[0], 1.2, 1e-12);
}

// heading_change from phi_a = pi - 0.01 to phi_b = -pi + 0.01 over dt = 0.5:
// h = 0.02; k = 0.1, s = 0.02 rad/s: predicted 0.022 + 0.01 = 0.032;
// y = 0.03: e = -0.002; R = 1e-4: r = -0.2. y less a full turn is the same.
TEST(MeasurementFactor, HeadingChangeResidualByHandAcrossTheWrap) {
  const SensorTypeInfo& info = *FindSensorType("heading_change");
  SensorContext c;
  c.dt = 0.5;
  Eigen::MatrixXd l(1, 1);
  l << 100.0;
  for (double y0 : {0.03, 0.03 - kTwoPi, 0.03 + kTwoPi}) {
    const double y[1] = {y0};
    std::unique_ptr<ceres::CostFunction> cost(
        info.create(Ct()->index, y, l, c, true, true));
    Eigen::VectorXd r;
    ASSERT_TRUE(Evaluate(*cost,
                         {{0.0, 0.0, 3.0, kPi - 0.01, 0.0},
                          {1.0, 0.0, 3.0, -kPi + 0.01, 0.0},
                          {0.02},
                          {0.1}},
                         &r, nullptr));
    EXPECT_NEAR(r[0], -0.2, 1e-9) << "y = " << y0;
  }
}

// yaw_rate: omega = 0.3, random-walk bias state 0.01, k = 0.02, y = 0.32:
// e = 0.32 - 1.02 * 0.3 - 0.01 = 0.004; R = 1e-4: r = 0.4.
// speed on cv: |(3, 4)| = 5, y = 5.2, std 0.1: r = 2.
TEST(MeasurementFactor, YawRateAndSpeedResidualsByHand) {
  Eigen::MatrixXd l(1, 1);
  l << 100.0;
  const double y[1] = {0.32};
  std::unique_ptr<ceres::CostFunction> yaw(
      FindSensorType("yaw_rate")
          ->create(Ct()->index, y, l, SensorContext(), true, true));
  Eigen::VectorXd r;
  ASSERT_TRUE(
      Evaluate(*yaw, {{0.0, 0.0, 3.0, 1.0, 0.3}, {0.01}, {0.02}}, &r, nullptr));
  EXPECT_NEAR(r[0], 0.4, 1e-12);

  l << 10.0;
  const double ys[1] = {5.2};
  std::unique_ptr<ceres::CostFunction> speed(FindSensorType("speed")->create(
      Cv()->index, ys, l, SensorContext(), false, false));
  ASSERT_TRUE(Evaluate(*speed, {{7.0, 8.0, 3.0, 4.0}}, &r, nullptr));
  EXPECT_NEAR(r[0], 2.0, 1e-12);
}

// The state exactly at the sensor: range and bearing are not
// differentiable there, but the residual and the Jacobian must be finite
// (no NaN reaches the solver). Likewise a cv speed at zero velocity.
TEST(MeasurementFactor, DegenerateGeometryIsFinite) {
  std::mt19937 rng(7);
  for (const char* name :
       {"range", "bearing", "range_bearing", "speed", "distance"}) {
    const SensorTypeInfo& info = *FindSensorType(name);
    for (Model type : StatesFor(info)) {
      for (const Layout& layout : LayoutsFor(info)) {
        Row row = RandomRow(rng, info, type);
        for (auto& s : row.states) {
          s[0] = row.context.position[0];
          s[1] = row.context.position[1];
          if (type == Cv()) {
            s[2] = 0.0;
            s[3] = 0.0;
          } else {
            s[2] = 0.0;
          }
        }
        row.y = Eigen::VectorXd::Constant(info.dim, 0.3);
        const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
        auto cost = MakeCost(info, type, row, l, layout);
        Eigen::VectorXd r;
        std::vector<Eigen::MatrixXd> jac;
        ASSERT_TRUE(Evaluate(*cost, Parameters(row, layout.bias, layout.scale),
                             &r, &jac));
        EXPECT_TRUE(r.allFinite()) << Where(info, type, layout, "residual");
        for (const Eigen::MatrixXd& j : jac) {
          EXPECT_TRUE(j.allFinite())
              << Where(info, type, layout, "jacobian") << "\n"
              << j;
        }
      }
    }
  }
}

// A row tied to a state a little apart (SensorContext::offset): its cost at
// x is the cost of the same row without an offset at the state moved by
// the motion model's mean over the offset, f(x, offset), for every type,
// state type and layout; and its Jacobian still matches the numeric one.
TEST(MeasurementFactor, OffsetRowIsPredictedFromTheMovedState) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> offset(-2e-3, 2e-3);
  for (const SensorTypeInfo& info : SensorTypes()) {
    for (Model type : StatesFor(info)) {
      for (const Layout& layout : LayoutsFor(info)) {
        Row row = RandomRow(rng, info, type);
        const Eigen::MatrixXd l = SqrtInfo(RandomCovariance(rng, info.dim));
        row.y = NoiseFree(info, type, row, layout.bias, layout.scale);
        Row shifted = row;
        for (int s = 0; s < info.num_states; ++s) {
          shifted.context.offset[s] = offset(rng);
        }
        // The moved states, and the same row at them without an offset.
        Row moved = row;
        for (int s = 0; s < info.num_states; ++s) {
          type->propagate(row.states[s].data(), shifted.context.offset[s],
                          moved.states[s].data());
        }
        auto with_offset = MakeCost(info, type, shifted, l, layout);
        auto at_moved = MakeCost(info, type, moved, l, layout);
        Eigen::VectorXd r1, r2;
        ASSERT_TRUE(Evaluate(*with_offset,
                             Parameters(row, layout.bias, layout.scale), &r1,
                             nullptr));
        ASSERT_TRUE(Evaluate(*at_moved,
                             Parameters(moved, layout.bias, layout.scale), &r2,
                             nullptr));
        for (int i = 0; i < info.dim; ++i) {
          EXPECT_NEAR(r1[i], r2[i], 1e-9 * std::max(1.0, std::abs(r2[i])))
              << Where(info, type, layout, "component " + std::to_string(i));
        }
        ExpectJacobiansMatchNumeric(*with_offset,
                                    Parameters(row, layout.bias, layout.scale),
                                    1e-5, Where(info, type, layout, "offset"));
      }
    }
  }
}

}  // namespace
}  // namespace fgs
