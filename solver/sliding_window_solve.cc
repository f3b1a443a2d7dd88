// The window's solve: each factor linearised in the window's coordinates,
// the incremental square-root factorisation (window_qr.h) and the steps on
// the true cost.

#include "solver/sliding_window_impl.h"

namespace fgs {

void SlidingWindow::Impl::Number(Ordering* o) {
  o->keys.clear();
  o->sizes.clear();
  for (size_t i = 0; i < o->blocks.size(); ++i) {
    Block* b = o->blocks[i];
    b->order = static_cast<int>(i);
    o->keys.push_back(b->id);
    o->sizes.push_back(b->size());
  }
}

// dx = x - x_ref (or x_ref - x with sign -1), angles wrapped.
void SlidingWindow::Impl::Offset(const Block& b, double sign,
                                 std::vector<double>* d) const {
  const int size = b.size();
  d->resize(size);
  double* out = d->data();
  const double* x = b.x.data();
  const double* ref = b.x_ref.data();
  for (int i = 0; i < size; ++i) out[i] = sign * (x[i] - ref[i]);
  if (b.kind == Block::Kind::kState) {
    for (int i : state_angle_indices) out[i] = WrapAngle(out[i]);
  }
}

Status SlidingWindow::Impl::LinearizeFactor(Factor* f) {
  Linearization& lin = f->lin;
  const int num_blocks = static_cast<int>(f->blocks.size());
  const int m = f->cost->num_residuals();
  lin.free.clear();
  params.resize(num_blocks);
  jac_ptrs.assign(num_blocks, nullptr);
  for (int k = 0; k < num_blocks; ++k) {
    params[k] = f->blocks[k]->x.data();
    if (!f->blocks[k]->fixed) lin.free.push_back(k);
  }
  lin.J.resize(lin.free.size());
  for (size_t i = 0; i < lin.free.size(); ++i) {
    const int k = lin.free[i];
    lin.J[i].resize(static_cast<size_t>(m) * f->blocks[k]->size());
    jac_ptrs[k] = lin.J[i].data();
  }
  residual.resize(m);
  auto fault = [&](const char* what) { return Fault(*f, what); };
  HoldNoise(f);
  if (!f->cost->Evaluate(params.data(), residual.data(), jac_ptrs.data())) {
    return fault("a cost could not be evaluated");
  }
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(residual[i])) return fault("a residual is not finite");
  }
  CacheResidual(f, residual.data());
  for (const auto& j : lin.J) {
    for (double v : j) {
      if (!std::isfinite(v)) return fault("a Jacobian is not finite");
    }
  }
  // rhs = r + sum_k J_k (x_ref_k - x_k).
  auto to_rhs = [&](const std::vector<std::vector<double>>& J,
                    std::vector<double>* rhs) {
    rhs->assign(residual.begin(), residual.end());
    for (size_t i = 0; i < lin.free.size(); ++i) {
      const Block& b = *f->blocks[lin.free[i]];
      Offset(b, -1.0, &dx_block);
      const int s = b.size();
      for (int row = 0; row < m; ++row) {
        double v = 0.0;
        for (int c = 0; c < s; ++c) v += J[i][row * s + c] * dx_block[c];
        (*rhs)[row] += v;
      }
    }
  };
  if (f->loss != nullptr) {
    lin.raw_J = lin.J;
    to_rhs(lin.raw_J, &lin.raw_rhs);
    double s = 0.0;
    for (int i = 0; i < m; ++i) s += residual[i] * residual[i];
    double rho[3];
    f->loss->Evaluate(s, rho);
    lin.sqrt_rho1 = std::sqrt(rho[1]);
    loss_jacobians.clear();
    loss_cols.clear();
    for (size_t i = 0; i < lin.free.size(); ++i) {
      loss_jacobians.push_back(lin.J[i].data());
      loss_cols.push_back(f->blocks[lin.free[i]]->size());
    }
    ApplyRobustLoss(*f->loss, m, residual.data(), loss_jacobians.data(),
                    loss_cols.data(), static_cast<int>(loss_jacobians.size()));
  }
  to_rhs(lin.J, &lin.rhs);
  lin.valid = true;
  for (Block* b : f->blocks) b->dirty = true;
  ++counters.relinearizations;
  return Status::Ok();
}

Status SlidingWindow::Impl::IsStale(Factor* f, bool* stale) {
  *stale = !f->lin.valid;
  if (*stale || f->linear() || f->lin.free.empty()) return Status::Ok();
  const Linearization& lin = f->lin;
  const int m = f->cost->num_residuals();
  // A noise that depends on the state moves with it: the linearisation is
  // stale too when the noise at the current point changes the residual.
  if (HoldNoise(f)) any_held_noise = true;
  const double* r = Residual(f);  // f's cache, valid until f is evaluated
  if (r == nullptr) return Fault(*f, "a cost could not be evaluated");
  // What the linearisation predicts here: rhs + sum_k J_k dx_k.
  const bool robust = f->loss != nullptr;
  const auto& J = robust ? lin.raw_J : lin.J;
  predicted.assign(robust ? lin.raw_rhs.begin() : lin.rhs.begin(),
                   robust ? lin.raw_rhs.end() : lin.rhs.end());
  for (size_t i = 0; i < lin.free.size(); ++i) {
    const Block& b = *f->blocks[lin.free[i]];
    Offset(b, 1.0, &dx_block);
    const int s = b.size();
    for (int row = 0; row < m; ++row) {
      for (int c = 0; c < s; ++c)
        predicted[row] += J[i][row * s + c] * dx_block[c];
    }
  }
  double err = 0.0, sq = 0.0;
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(r[i])) return Fault(*f, "a residual is not finite");
    err += (r[i] - predicted[i]) * (r[i] - predicted[i]);
    sq += r[i] * r[i];
  }
  const double tol = options.linearization_tolerance;
  *stale = err > tol * tol;
  if (robust && !*stale) {
    // The loss's weight has moved: the corrected rows scale differently.
    double rho[3];
    f->loss->Evaluate(sq, rho);
    *stale = std::abs(std::sqrt(rho[1]) - lin.sqrt_rho1) * std::sqrt(sq) > tol;
  }
  return Status::Ok();
}

void SlidingWindow::Impl::AddRowsOf(const Factor& f, WindowQr* out) {
  const Linearization& lin = f.lin;
  jac_blocks.clear();
  jac_const.clear();
  for (size_t i = 0; i < lin.free.size(); ++i) {
    jac_blocks.push_back(f.blocks[lin.free[i]]->order);
    jac_const.push_back(lin.J[i].data());
  }
  out->AddRows(static_cast<int>(jac_blocks.size()), jac_blocks.data(),
               jac_const.data(), lin.rhs.data(), f.cost->num_residuals());
}

Status SlidingWindow::Impl::Factorize(WindowQr* out, const Ordering& o,
                                      int dropped, int first_dirty,
                                      int num_marginalized, double t_limit) {
  const int keep =
      out->Begin(o.keys, o.sizes, dropped, first_dirty, num_marginalized);
  if (out == &qr) {
    counters.eliminations += static_cast<int64_t>(o.blocks.size()) - keep;
  }
  for (const auto& f : factors) {
    if (f->t > t_limit || f->lin.free.empty()) continue;
    int first = std::numeric_limits<int>::max();
    for (int k : f->lin.free) first = std::min(first, f->blocks[k]->order);
    if (first >= keep) AddRowsOf(*f, out);
  }
  int bad = 0, component = 0;
  if (!out->Factorize(&bad, &component)) {
    return Status::Error(Label(*o.blocks[bad]) +
                         " is not determined by the data and priors "
                         "(component " +
                         std::to_string(component + 1) + ")");
  }
  return Status::Ok();
}

void SlidingWindow::Impl::SetFromStep(const WindowQr& from, const Ordering& o,
                                      const Eigen::VectorXd& dx) {
  for (Block* b : o.blocks) {
    const int off = from.offset(b->order);
    const int size = b->size();
    for (int i = 0; i < size; ++i) b->x[i] = b->x_ref[i] + dx[off + i];
    if (b->kind == Block::Kind::kState) {
      for (int i : state_angle_indices) b->x[i] = WrapAngle(b->x[i]);
    }
  }
}

// Gauss-Newton on the window's square-root form with the step controlled
// on the true cost: a step that raises the cost (or makes it non-finite) by
// more than the linearisation tolerance allows is halved until it does not,
// at most kMaxHalvings times; a step that still does not descend is not
// taken, and the window's step ends there, counted unconverged.
Status SlidingWindow::Impl::Solve() {
  constexpr int kMaxHalvings = 10;
  for (auto& f : factors) {
    if (!f->lin.valid) FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
  }
  int dropped = qr_dropped;
  qr_dropped = -1;
  Eigen::VectorXd dx;
  double cost = TotalCost();
  std::vector<std::vector<double>>& before = before_step;
  if (before.size() < main.blocks.size()) before.resize(main.blocks.size());
  for (int it = 0;; ++it) {
    int first_dirty = static_cast<int>(main.blocks.size());
    for (int i = static_cast<int>(main.blocks.size()) - 1; i >= 0; --i) {
      if (main.blocks[i]->dirty) first_dirty = i;
      main.blocks[i]->dirty = false;
    }
    ++counters.iterations;
    FGS_RETURN_IF_ERROR(Factorize(&qr, main, dropped, first_dirty, num_leaving,
                                  std::numeric_limits<double>::infinity()));
    dropped = 0;
    qr.Step(&dx);
    if (!dx.allFinite()) return Status::Error("the step is not finite");
    for (size_t i = 0; i < main.blocks.size(); ++i) {
      before[i] = main.blocks[i]->x;
    }
    SetFromStep(qr, main, dx);
    double next = TotalCost();
    // Factors are linearised where they were last stale, each within
    // linearization_tolerance (in residual sigmas) of its true residual, so
    // near the optimum the step may raise the true cost by about
    // tolerance * |r|: a rise within that is the model's error, not a
    // failed step.
    const double slack = options.linearization_tolerance *
                         (1.0 + std::sqrt(2.0 * std::abs(cost)));
    for (int h = 0; h < kMaxHalvings && !(next <= cost + slack); ++h) {
      for (size_t i = 0; i < main.blocks.size(); ++i) {
        Block& b = *main.blocks[i];
        for (int c = 0; c < b.size(); ++c) {
          double d = b.x[c] - before[i][c];
          if (b.kind == Block::Kind::kState && state_angles[c]) {
            d = WrapAngle(d);
          }
          b.x[c] = before[i][c] + 0.5 * d;
        }
      }
      next = TotalCost();
    }
    if (!(next <= cost + slack)) {
      for (size_t i = 0; i < main.blocks.size(); ++i) {
        main.blocks[i]->x = before[i];
      }
      ++counters.unconverged_steps;
      ++counters.rejected_steps;
      break;
    }
    cost = next;
    // Relinearise what the step has made inaccurate, and solve again.
    int stale_count = 0;
    for (auto& f : factors) {
      bool stale = false;
      FGS_RETURN_IF_ERROR(IsStale(f.get(), &stale));
      if (stale) {
        FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
        ++stale_count;
      }
    }
    if (stale_count == 0) break;
    // The cost to beat, with the noise where the stale tests moved it.
    if (any_held_noise) cost = TotalCost();
    if (it + 1 >= options.max_iterations) {
      ++counters.unconverged_steps;
      break;
    }
  }
  return Status::Ok();
}

Status SlidingWindow::Impl::SolveCeres() {
  qr_dropped = -1;
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<double*> blocks;
  for (const auto& f : factors) {
    blocks.clear();
    for (Block* b : f->blocks) blocks.push_back(b->x.data());
    HoldNoise(f.get());
    problem.AddResidualBlock(f->cost.get(),
                             const_cast<ceres::LossFunction*>(f->loss), blocks);
    for (Block* b : f->blocks) {
      if (b->fixed) problem.SetParameterBlockConstant(b->x.data());
    }
  }
  CeresSolveOptions co;
  co.max_iterations = options.max_iterations * 4;
  const ceres::Solver::Options so = CeresOptions(co);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  counters.iterations += static_cast<int64_t>(summary.iterations.size());
  if (summary.termination_type == ceres::FAILURE ||
      !std::isfinite(summary.final_cost)) {
    return Status::Error("the solver failed: " + summary.message);
  }
  if (summary.termination_type != ceres::CONVERGENCE) {
    ++counters.unconverged_steps;
  }
  for (Block* b : main.blocks) {
    if (b->kind != Block::Kind::kState) continue;
    for (int i = 0; i < n; ++i) {
      if (state_angles[i]) b->x[i] = WrapAngle(b->x[i]);
    }
  }
  // Every factor at the solution, for covariances and marginalisation.
  for (auto& f : factors) FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
  for (Block* b : main.blocks) b->dirty = false;
  FGS_RETURN_IF_ERROR(Factorize(&qr, main, -1, 0, num_leaving,
                                std::numeric_limits<double>::infinity()));
  Eigen::VectorXd dx;
  qr.Step(&dx);
  SetFromStep(qr, main, dx);
  return Status::Ok();
}

}  // namespace fgs
