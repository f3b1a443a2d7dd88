#include "solver/sliding_window.h"

#include "solver/sliding_window_impl.h"

namespace fgs {

Status ValidateWindowOptions(const WindowOptions& options) {
  const bool by_count = options.states > 0;
  const bool by_lag = options.lag >= 0.0;
  if (by_count == by_lag) {
    return Status::Error(
        "give the window as a number of states (>= 1) or as a lag in seconds "
        "(>= 0), exactly one of the two");
  }
  if (by_lag && !std::isfinite(options.lag)) {
    return Status::Error("the lag must be a finite number of seconds");
  }
  if (options.max_iterations < 1 || options.max_iterations > 1000) {
    return Status::Error("max_iterations must be in 1..1000");
  }
  if (!(options.linearization_tolerance > 0.0)) {
    return Status::Error("linearization_tolerance must be positive");
  }
  return Status::Ok();
}

SlidingWindow::Impl::Impl(const Setup& s, const WindowOptions& o)
    : setup(s), options(o), options_status(ValidateWindowOptions(o)) {
  if (!options_status.ok()) options.states = 1;  // every call reports it
  n = setup.state_dim();
  state_angles = setup.motion->AngleMask();
  for (int i = 0; i < n; ++i) {
    if (state_angles[i]) state_angle_indices.push_back(i);
  }
  auto first =
      NewBlock(Block::Kind::kState, setup.prior_t, setup.prior_mean.data(), n);
  Block* x0 = first.get();
  states.push_back(std::move(first));
  AddFactor(Factor::Kind::kPrior,
            MakeGaussianPrior(setup.prior_mean, setup.prior_cov, state_angles),
            {x0}, setup.prior_t);
  sensors.resize(setup.sensors.size());
  gated = GatedRows(static_cast<int>(setup.sensors.size()), kKeptGatedRows);
  gate_threshold.assign(setup.sensors.size(), -1.0);
  for (size_t i = 0; i < setup.sensors.size(); ++i) {
    sensors[i].loss.reset(MakeLoss(setup.sensors[i].loss));
    // The time resolution, not the batch graph's larger ct tolerances:
    // which state a row would share under those depends on the rows still
    // to come, and the window's graph must not depend on arrival order.
    sensors[i].tolerance = setup.time_resolution;
  }
  dirty = true;  // the prior's state has not been reported
}

void SlidingWindow::Impl::Marginalize(const std::vector<Block*>& leaving) {
  // The prior the leaving blocks leave on the rest, in the window's
  // coordinates dx = x - x_ref: r + J (x - x_ref).
  std::vector<int> carried;
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
  bool exact_copy = false;
  if (qr.CarriedRows(&carried, &J, &r, &exact_copy)) {
    std::vector<LinearFactor::Block> lblocks;
    auto f = std::make_unique<Factor>();
    f->kind = Factor::Kind::kMarginal;
    f->t = kNoTime;
    int col = 0;
    const int m = static_cast<int>(r.size());
    for (size_t c = 0; c < carried.size(); ++c) {
      Block* b = main.blocks[carried[c]];
      const int s = b->size();
      LinearFactor::Block lb;
      lb.jacobian = J.middleCols(col, s);
      lb.x0 = Eigen::Map<const Eigen::VectorXd>(b->x_ref.data(), s);
      if (b->kind == Block::Kind::kState) lb.is_angle = state_angles;
      // Its rows are exactly the carried ones.
      f->lin.free.push_back(static_cast<int>(c));
      std::vector<double> rows(static_cast<size_t>(m) * s);
      for (int i = 0; i < m; ++i) {
        for (int k = 0; k < s; ++k) rows[i * s + k] = lb.jacobian(i, k);
      }
      f->lin.J.push_back(std::move(rows));
      lblocks.push_back(std::move(lb));
      f->blocks.push_back(b);
      // The eliminations that read the carried rows are kept for the next
      // step only if these rows are those very rows.
      if (!exact_copy) b->dirty = true;
      col += s;
    }
    f->lin.rhs.assign(r.data(), r.data() + m);
    f->lin.valid = true;
    f->cost = std::make_unique<LinearFactor>(std::move(lblocks), r);
    factors.push_back(std::move(f));
  }
  auto is_leaving = [&](const Block* b) {
    return std::find(leaving.begin(), leaving.end(), b) != leaving.end();
  };
  // The leaving blocks are freed below: nothing may point at them after.
  main.blocks.erase(
      std::remove_if(main.blocks.begin(), main.blocks.end(), is_leaving),
      main.blocks.end());
  factors.erase(std::remove_if(factors.begin(), factors.end(),
                               [&](const std::unique_ptr<Factor>& f) {
                                 for (const Block* b : f->blocks) {
                                   if (is_leaving(b)) return true;
                                 }
                                 return false;
                               }),
                factors.end());
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) {
      if (w->state != nullptr && is_leaving(w->state)) w->state = nullptr;
    }
    const size_t before = ss.walk.size();
    ss.walk.erase(std::remove_if(ss.walk.begin(), ss.walk.end(),
                                 [&](const std::unique_ptr<Block>& w) {
                                   return is_leaving(w.get());
                                 }),
                  ss.walk.end());
    if (ss.walk.size() != before) ss.walk_marginalized = true;
  }
  const size_t before = states.size();
  states.erase(std::remove_if(states.begin(), states.end(),
                              [&](const std::unique_ptr<Block>& s) {
                                return is_leaving(s.get());
                              }),
               states.end());
  counters.states_marginalized += static_cast<int64_t>(before - states.size());
}

Status SlidingWindow::Impl::Process() {
  filtered.clear();
  departed.clear();
  filtered_parameters.clear();
  departed_parameters.clear();
  FGS_RETURN_IF_ERROR(options_status);
  if (!dirty) return Status::Ok();
  const double cpu_start = options.cpu_latency ? ThreadCpuSeconds() : 0.0;
  const Status status = ProcessStep();
  if (status.ok() && options.cpu_latency) {
    cpu_latency.Add(push_cpu_seconds + ThreadCpuSeconds() - cpu_start);
  }
  push_cpu_seconds = 0.0;
  return status;
}

Status SlidingWindow::Impl::ProcessStep() {
  const Clock::time_point start = Clock::now();
  qr_for_gate = false;
  const int num = static_cast<int>(states.size());
  const double newest_t = states.back()->t;
  // The window after this step: states [new_first, num).
  int new_first = first_main;
  if (options.lag >= 0.0) {
    while (new_first < num - 1 &&
           states[new_first]->t < newest_t - options.lag) {
      ++new_first;
    }
  } else {
    new_first = std::max(first_main, num - options.states);
  }
  const double window_start = states[new_first]->t;
  // What is marginalised: the states before the window that no pending
  // interval starts at, and the random-walk blocks whose state has gone,
  // except each chain's newest.
  std::vector<Block*> leaving;
  for (int i = 0; i < new_first; ++i) {
    if (!IsAnchor(states[i].get())) leaving.push_back(states[i].get());
  }
  for (SensorState& ss : sensors) {
    for (size_t k = 0; k + 1 < ss.walk.size(); ++k) {
      Block* w = ss.walk[k].get();
      if (w->state == nullptr || w->state->t < window_start) {
        leaving.push_back(w);
      }
    }
  }
  std::sort(leaving.begin(), leaving.end(), TimeOrder);
  // The elimination order: the leaving blocks; the window's states, each
  // followed by the random-walk bias states at its time; the blocks that
  // outlive the window (pending interval starts, each chain's newest bias
  // state) and the constant biases and scales, as a border. With the border
  // last, the order of the blocks that stay does not change from one step to
  // the next, so the previous step's eliminations can be kept.
  main.blocks = leaving;
  std::vector<Block*> in_window, border;
  auto is_leaving = [&](const Block* b) {
    return std::find(leaving.begin(), leaving.end(), b) != leaving.end();
  };
  for (auto& s : states) {
    if (is_leaving(s.get())) continue;
    (s->t >= window_start ? in_window : border).push_back(s.get());
  }
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) {
      if (is_leaving(w.get())) continue;
      const bool inside = w->state != nullptr && w->state->t >= window_start;
      (inside ? in_window : border).push_back(w.get());
    }
  }
  std::sort(in_window.begin(), in_window.end(), TimeOrder);
  std::sort(border.begin(), border.end(), TimeOrder);
  main.blocks.insert(main.blocks.end(), in_window.begin(), in_window.end());
  main.blocks.insert(main.blocks.end(), border.begin(), border.end());
  for (SensorState& ss : sensors) {
    for (Block* c : {ss.bias.get(), ss.scale.get()}) {
      if (c != nullptr && !c->fixed) main.blocks.push_back(c);
    }
  }
  Number(&main);
  num_leaving = static_cast<int>(leaving.size());

  if (options.solver == WindowOptions::Solver::kCeres) {
    FGS_RETURN_IF_ERROR(SolveCeres());
  } else {
    FGS_RETURN_IF_ERROR(Solve());
  }

  // The newest state's filtered estimate, and those of states completed
  // since the last report (inserted by out-of-order rows).
  // (newest is refreshed even when its time was reported before: a second
  // Process() at the same time has used more rows.)
  Block* last = states.back().get();
  newest = EstimateOf(*last, qr.MarginalCovariance(last->order));
  has_newest = true;
  std::vector<ParameterEstimate>* parameters =
      options.parameter_estimates ? &filtered_parameters : nullptr;
  for (auto& s : states) {
    if (s->t <= reported_t) continue;
    WindowEstimate e;
    if (s.get() == last) {
      e = newest;
      // Every bias and scale block of the window is in this step's
      // factorisation, and every constant one a row has informed.
      if (parameters != nullptr) {
        for (const Block* b : ParameterBlocksAt(last->t)) {
          parameters->push_back(ParameterOf(*b, last->t, b->x.data(),
                                            qr.MarginalCovariance(b->order)));
        }
      }
    } else {
      FGS_RETURN_IF_ERROR(FilteredAt(s.get(), &e, parameters));
    }
    filtered.push_back(std::move(e));
  }
  reported_t = last->t;
  // The states leaving the window: the fixed-lag smoothed estimates.
  for (int i = first_main; i < new_first; ++i) {
    departed.push_back(
        EstimateOf(*states[i], qr.MarginalCovariance(states[i]->order)));
  }
  if (options.parameter_estimates) {
    for (const Block* b : leaving) {
      if (b->kind != Block::Kind::kWalk) continue;
      departed_parameters.push_back(
          ParameterOf(*b, b->t, b->x.data(), qr.MarginalCovariance(b->order)));
    }
  }

  if (!leaving.empty()) Marginalize(leaving);
  qr_dropped = num_leaving;
  first_main = 0;
  while (states[first_main]->t < window_start) ++first_main;
  ++counters.steps;
  // The gate's covariances come from this step's factorisation.
  for (Block* b : main.blocks) {
    b->qr_index = b->order;
    b->qr_step = counters.steps;
    b->order = -1;
  }
  qr_for_gate = true;
  main.blocks.clear();
  dirty = false;
  latency.Add(push_seconds + SecondsSince(start));
  push_seconds = 0.0;
  return Status::Ok();
}

SlidingWindow::SlidingWindow(const Setup& setup, const WindowOptions& options)
    : impl_(std::make_unique<Impl>(setup, options)) {}

SlidingWindow::~SlidingWindow() = default;

Status SlidingWindow::Push(const Measurement& row) { return impl_->Push(row); }

Status SlidingWindow::Process() { return impl_->Process(); }

const std::vector<WindowEstimate>& SlidingWindow::filtered() const {
  return impl_->filtered;
}

const std::vector<WindowEstimate>& SlidingWindow::departed() const {
  return impl_->departed;
}

bool SlidingWindow::has_newest() const { return impl_->has_newest; }

const WindowEstimate& SlidingWindow::newest() const { return impl_->newest; }

Status SlidingWindow::WindowEstimates(
    std::vector<WindowEstimate>* estimates,
    std::vector<ParameterEstimate>* parameters) {
  return impl_->WindowEstimates(estimates, parameters);
}

const std::vector<ParameterEstimate>& SlidingWindow::filtered_parameters()
    const {
  return impl_->filtered_parameters;
}

const std::vector<ParameterEstimate>& SlidingWindow::departed_parameters()
    const {
  return impl_->departed_parameters;
}

double SlidingWindow::newest_time() const { return impl_->states.back()->t; }

double SlidingWindow::oldest_time() const {
  return impl_->states[impl_->first_main]->t;
}

int SlidingWindow::num_states() const {
  return static_cast<int>(impl_->states.size()) - impl_->first_main;
}

const WindowCounters& SlidingWindow::counters() const {
  return impl_->counters;
}

const WindowGateVerdict& SlidingWindow::last_gate() const {
  return impl_->last_gate;
}

const GatedRows& SlidingWindow::gated() const { return impl_->gated; }

const LatencyHistogram& SlidingWindow::latency() const {
  return impl_->latency;
}

const LatencyHistogram& SlidingWindow::cpu_latency() const {
  return impl_->cpu_latency;
}

}  // namespace fgs
