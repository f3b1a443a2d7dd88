// The window's estimates: the newest and departing states, and the biases
// and scales, filtered and at the end.

#include "solver/sliding_window_impl.h"

namespace fgs {

WindowEstimate SlidingWindow::Impl::EstimateOf(const Block& state,
                                               const Eigen::MatrixXd& P) const {
  WindowEstimate e;
  e.t = state.t;
  e.x = Eigen::Map<const Eigen::VectorXd>(state.x.data(), n);
  for (int i = 0; i < n; ++i) {
    if (state_angles[i]) e.x[i] = WrapAngle(e.x[i]);
  }
  e.P = P;
  return e;
}

std::vector<const Block*> SlidingWindow::Impl::ParameterBlocksAt(
    double t) const {
  std::vector<const Block*> blocks;
  for (const SensorState& ss : sensors) {
    if (ss.bias != nullptr && !ss.bias->fixed) blocks.push_back(ss.bias.get());
    for (const auto& w : ss.walk) {
      if (w->t == t) blocks.push_back(w.get());
    }
    if (ss.scale != nullptr && !ss.scale->fixed) {
      blocks.push_back(ss.scale.get());
    }
  }
  return blocks;
}

ParameterEstimate SlidingWindow::Impl::ParameterOf(
    const Block& b, double t, const double* x, const Eigen::MatrixXd& P) const {
  const SensorSpec& spec = setup.sensors[b.sensor];
  ParameterEstimate e;
  e.t = t;
  e.sensor = spec.name;
  e.value = Eigen::Map<const Eigen::VectorXd>(x, b.size());
  if (b.kind == Block::Kind::kScale) {
    e.sensor += ":scale";
  } else {
    // As the batch smoother reports a bias: angle components wrapped.
    const uint32_t angles = BiasAngleMask(spec);
    for (int i = 0; i < b.size(); ++i) {
      if (angles & (1u << i)) e.value[i] = WrapAngle(e.value[i]);
    }
  }
  e.cov = P;
  return e;
}

Status SlidingWindow::Impl::FilteredAt(
    Block* state, WindowEstimate* estimate,
    std::vector<ParameterEstimate>* parameters) {
  // The factors whose data are no later than the state's time, and every
  // block they touch (a marginal prior may reach a later block; it then
  // enters through the prior alone, which is its marginal). A constant bias
  // or scale is reported when one of them other than its own prior touches
  // it: a row at or before t (or a marginal prior made from such rows).
  const double t = state->t;
  Ordering sub;
  std::vector<const Block*> informed;
  for (const auto& f : factors) {
    if (f->t > t) continue;
    for (Block* b : f->blocks) {
      if (!b->fixed) sub.blocks.push_back(b);
      if (f->kind != Factor::Kind::kParameterPrior) informed.push_back(b);
    }
  }
  std::sort(sub.blocks.begin(), sub.blocks.end());
  sub.blocks.erase(std::unique(sub.blocks.begin(), sub.blocks.end()),
                   sub.blocks.end());
  std::stable_sort(sub.blocks.begin(), sub.blocks.end(),
                   [](const Block* a, const Block* b) {
                     const bool ca = a->t == kNoTime, cb = b->t == kNoTime;
                     if (ca != cb) return cb;  // constants last
                     return TimeOrder(a, b);
                   });
  // Number the subset; the main factorisation's numbers come back after.
  std::vector<int> saved;
  for (Block* b : main.blocks) saved.push_back(b->order);
  for (Block* b : main.blocks) b->order = -1;
  Number(&sub);
  Status status = Factorize(&sub_qr, sub, -1, 0, 0, t);
  if (status.ok()) {
    Eigen::VectorXd dx;
    sub_qr.Step(&dx);
    *estimate = EstimateOf(*state, sub_qr.MarginalCovariance(state->order));
    const int off = sub_qr.offset(state->order);
    for (int i = 0; i < n; ++i) {
      double v = state->x_ref[i] + dx[off + i];
      if (state_angles[i]) v = WrapAngle(v);
      estimate->x[i] = v;
    }
    if (parameters != nullptr) {
      std::vector<double> x;
      for (const Block* b : ParameterBlocksAt(t)) {
        if (b->order < 0) continue;  // not in the sub-problem
        if (b->kind != Block::Kind::kWalk &&
            std::find(informed.begin(), informed.end(), b) == informed.end()) {
          continue;
        }
        const int boff = sub_qr.offset(b->order);
        x.resize(b->size());
        for (int i = 0; i < b->size(); ++i) {
          x[i] = b->x_ref[i] + dx[boff + i];
        }
        parameters->push_back(
            ParameterOf(*b, t, x.data(), sub_qr.MarginalCovariance(b->order)));
      }
    }
  }
  for (Block* b : sub.blocks) b->order = -1;
  for (size_t i = 0; i < main.blocks.size(); ++i) {
    main.blocks[i]->order = saved[i];
  }
  return status;
}

Status SlidingWindow::Impl::WindowEstimates(
    std::vector<WindowEstimate>* estimates,
    std::vector<ParameterEstimate>* parameters) {
  estimates->clear();
  if (parameters != nullptr) parameters->clear();
  FGS_RETURN_IF_ERROR(options_status);
  Ordering all;
  for (auto& s : states) all.blocks.push_back(s.get());
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) all.blocks.push_back(w.get());
  }
  std::sort(all.blocks.begin(), all.blocks.end(), TimeOrder);
  for (SensorState& ss : sensors) {
    for (Block* c : {ss.bias.get(), ss.scale.get()}) {
      if (c != nullptr && !c->fixed) all.blocks.push_back(c);
    }
  }
  Number(&all);
  Status status = Status::Ok();
  for (auto& f : factors) {
    if (!f->lin.valid && status.ok()) status = LinearizeFactor(f.get());
  }
  if (status.ok()) {
    status = Factorize(&final_qr, all, -1, 0, 0,
                       std::numeric_limits<double>::infinity());
  }
  if (status.ok()) {
    Eigen::VectorXd dx;
    final_qr.Step(&dx);
    for (size_t i = first_main; i < states.size(); ++i) {
      const Block& s = *states[i];
      WindowEstimate e = EstimateOf(s, final_qr.MarginalCovariance(s.order));
      const int off = final_qr.offset(s.order);
      for (int c = 0; c < n; ++c) {
        double v = s.x_ref[c] + dx[off + c];
        if (state_angles[c]) v = WrapAngle(v);
        e.x[c] = v;
      }
      estimates->push_back(std::move(e));
    }
    if (parameters != nullptr) {
      // By sensor: its random-walk bias states, its constant bias, its
      // scale (constants at the prior's time, as fgs_smooth writes them).
      std::vector<double> x;
      for (SensorState& ss : sensors) {
        std::vector<const Block*> blocks;
        for (const auto& w : ss.walk) blocks.push_back(w.get());
        for (const Block* c : {ss.bias.get(), ss.scale.get()}) {
          if (c != nullptr && !c->fixed) blocks.push_back(c);
        }
        for (const Block* b : blocks) {
          const int off = final_qr.offset(b->order);
          x.resize(b->size());
          for (int i = 0; i < b->size(); ++i) x[i] = b->x_ref[i] + dx[off + i];
          const double t = b->kind == Block::Kind::kWalk ? b->t : setup.prior_t;
          parameters->push_back(ParameterOf(
              *b, t, x.data(), final_qr.MarginalCovariance(b->order)));
        }
      }
    }
  }
  for (Block* b : all.blocks) b->order = -1;
  return status;
}

}  // namespace fgs
