// The window's chi-square gate: a row is tested against the last step's
// factorisation before it enters the graph.

#include "solver/sliding_window_impl.h"

namespace fgs {

bool SlidingWindow::Impl::Solved(const Block* b) const {
  return b != nullptr && qr_for_gate && b->qr_step == counters.steps &&
         b->qr_index >= 0;
}

// Chi-square gating (setup key `gate`, solver/core/gate.h): the row against the
// prediction of the last step. z = [x_a, the row's free blocks but its
// state], x_a the newest solved state at or before the row's time (the
// prior's state, with the prior, before the first step); each block of z
// is
//   solved in the last step:  its estimate, and the joint covariance of all
//                             such blocks from that step's factorisation;
//   otherwise (a constant bias or scale no solved row has touched): its
//                             value and its prior (kFlatVariance without
//                             one), independent of the rest;
// a random-walk bias is its chain's newest solved block at or before the
// row's time (else its oldest solved one) plus the walk over the gap,
// q |t - t_w|. The rows pushed since the last step are not in the
// prediction. Returns true if the row passes (or is not tested: no gate,
// or an integrated sensor's interval start that the last step did not
// solve, which only a run that pushes several times per Process has).
bool SlidingWindow::Impl::PassesGate(const Measurement& m, Block* prev,
                                     double start_t, double state_t) {
  last_gate = WindowGateVerdict();
  const SensorSpec& spec = setup.sensors[m.sensor];
  if (!(spec.gate > 0.0)) return true;
  const SensorState& ss = sensors[m.sensor];
  // x_a.
  const Block* base = nullptr;
  if (counters.steps == 0) {
    base = states.front().get();  // the prior's state
  } else {
    for (auto it = states.rbegin(); it != states.rend(); ++it) {
      if ((*it)->t <= state_t && Solved(it->get())) {
        base = it->get();
        break;
      }
    }
  }
  if (base == nullptr || (counters.steps > 0 && !qr_for_gate)) return true;
  const bool from_prior = !Solved(base);
  if (prev != nullptr && prev != base && !Solved(prev)) return true;

  // The parts of z: a block (for identity), its covariance's source and the
  // value the row is evaluated at.
  struct Part {
    const Block* block = nullptr;  // nullptr: a parameter not created yet
    int qr_index = -1;             // >= 0: from the factorisation
    Eigen::MatrixXd cov;           // otherwise
    Eigen::MatrixXd extra;         // added (a random walk's gap)
    int offset = 0;
  };
  std::vector<Part> parts;
  auto add_state = [&](const Block* b) {
    Part p;
    p.block = b;
    if (from_prior && b == base) {
      p.cov = setup.prior_cov;
    } else {
      p.qr_index = b->qr_index;
    }
    parts.push_back(std::move(p));
  };
  add_state(base);
  // The row's blocks as its cost takes them: [prev,] state, bias, scale.
  std::vector<const double*> blocks;
  std::vector<bool> is_free;
  int predicted = 0;
  if (prev != nullptr) {
    blocks.push_back(prev->x.data());
    is_free.push_back(true);
    add_state(prev);
    predicted = 1;
  }
  blocks.push_back(base->x.data());  // ignored: x_t is predicted
  is_free.push_back(false);
  auto add_parameter = [&](const ParameterSpec& p, const Block* b,
                           const Eigen::MatrixXd* walk_gap) {
    const bool free = p.estimated();
    blocks.push_back(b != nullptr ? b->x.data() : p.value.data());
    is_free.push_back(free);
    if (!free) return;
    Part part;
    part.block = b;
    if (Solved(b)) {
      part.qr_index = b->qr_index;
    } else {
      part.cov = p.has_prior
                     ? p.prior_cov
                     : Eigen::MatrixXd(kFlatVariance *
                                       Eigen::MatrixXd::Identity(
                                           p.value.size(), p.value.size()));
    }
    if (walk_gap != nullptr) part.extra = *walk_gap;
    parts.push_back(std::move(part));
  };
  if (spec.bias.model == ParameterModel::kConstant) {
    add_parameter(spec.bias, ss.bias.get(), nullptr);
  } else if (spec.bias.model == ParameterModel::kRandomWalk) {
    const Block* w = nullptr;
    for (const auto& b : ss.walk) {
      if (!Solved(b.get())) continue;
      if (w == nullptr || b->t <= m.t) w = b.get();
      if (b->t > m.t) break;
    }
    Eigen::MatrixXd gap;
    if (w != nullptr) gap = spec.bias.q * std::abs(m.t - w->t);
    add_parameter(spec.bias, w, w != nullptr ? &gap : nullptr);
  }
  if (spec.scale.enabled()) add_parameter(spec.scale, ss.scale.get(), nullptr);

  // P: the solved parts' joint covariance, the others on the diagonal (a
  // part that repeats a block repeats its covariance).
  int dz = 0;
  std::vector<int> solved, solved_index;
  for (size_t i = 0; i < parts.size(); ++i) {
    parts[i].offset = dz;
    dz += parts[i].qr_index >= 0 ? qr.block_size(parts[i].qr_index)
                                 : static_cast<int>(parts[i].cov.rows());
    if (parts[i].qr_index >= 0) {
      solved.push_back(static_cast<int>(i));
      solved_index.push_back(parts[i].qr_index);
    }
  }
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(dz, dz);
  if (!solved.empty()) {
    const Eigen::MatrixXd joint = qr.JointMarginalCovariance(solved_index);
    std::vector<int> at(1, 0);
    for (int q : solved_index) at.push_back(at.back() + qr.block_size(q));
    for (size_t i = 0; i < solved.size(); ++i) {
      for (size_t j = 0; j < solved.size(); ++j) {
        const Part& a = parts[solved[i]];
        const Part& b = parts[solved[j]];
        P.block(a.offset, b.offset, at[i + 1] - at[i], at[j + 1] - at[j]) =
            joint.block(at[i], at[j], at[i + 1] - at[i], at[j + 1] - at[j]);
      }
    }
  }
  for (size_t i = 0; i < parts.size(); ++i) {
    const Part& a = parts[i];
    if (a.qr_index >= 0) continue;
    const int s = static_cast<int>(a.cov.rows());
    for (size_t j = 0; j < parts.size(); ++j) {
      const Part& b = parts[j];
      if (b.qr_index < 0 &&
          (i == j || (a.block != nullptr && a.block == b.block))) {
        P.block(a.offset, b.offset, s, s) = a.cov;
      }
    }
  }
  for (const Part& a : parts) {
    if (a.extra.size() == 0) continue;
    P.block(a.offset, a.offset, a.extra.rows(), a.extra.cols()) += a.extra;
  }

  const std::unique_ptr<ceres::CostFunction> row(
      RowCost(m, prev, start_t, state_t));
  std::unique_ptr<ceres::CostFunction> motion;
  const double dt = state_t - base->t;
  if (dt > 0.0) motion.reset(MakeMotionCost(setup, dt));
  double& threshold = gate_threshold[m.sensor];
  if (threshold < 0.0)
    threshold = GateThreshold(spec.gate, row->num_residuals());
  const GateTest test =
      TestGateAfterMotion(motion.get(), *setup.motion, dt, base->x.data(), *row,
                          blocks, predicted, is_free, P, threshold);
  last_gate.tested = true;
  last_gate.nis = test.nis;
  last_gate.threshold = test.threshold;
  last_gate.passed = test.passed;
  return test.passed;
}

}  // namespace fgs
