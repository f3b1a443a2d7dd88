// The window's graph: its blocks and factors, and the rows pushed into it
// (states found or inserted, intervals opened, rows dropped).

#include "factors/random_walk_cost.h"
#include "solver/sliding_window_impl.h"

namespace fgs {

void SlidingWindow::Impl::AddFactor(Factor::Kind kind,
                                    ceres::CostFunction* cost,
                                    std::vector<Block*> blocks, double t,
                                    const ceres::LossFunction* loss,
                                    const Measurement* row) {
  auto f = std::make_unique<Factor>();
  for (Block* b : blocks) b->dirty = true;
  f->kind = kind;
  f->cost.reset(cost);
  if (kind == Factor::Kind::kMotion) {
    f->noise = dynamic_cast<StateDependentNoise*>(cost);
  }
  f->loss = loss;
  f->blocks = std::move(blocks);
  f->t = t;
  if (row != nullptr) f->row = *row;
  factors.push_back(std::move(f));
}

void SlidingWindow::Impl::RestartInterval(const Factor* split, Block* start,
                                          double start_t) {
  const Measurement later = split->row;
  Block* later_state = split->blocks[1];
  const std::vector<Block*> later_parameters(split->blocks.begin() + 2,
                                             split->blocks.end());
  RemoveFactor(split);
  AddMeasurement(later, start, start_t, later_state, later_parameters);
}

void SlidingWindow::Impl::RemoveFactor(const Factor* f) {
  auto it = std::find_if(
      factors.begin(), factors.end(),
      [f](const std::unique_ptr<Factor>& g) { return g.get() == f; });
  CHECK(it != factors.end());
  for (Block* b : f->blocks) b->dirty = true;
  factors.erase(it);
}

Factor* SlidingWindow::Impl::FindFactor(Factor::Kind kind, const Block* a,
                                        const Block* b) {
  for (auto& f : factors) {
    if (f->kind != kind || f->blocks.empty() || f->blocks[0] != a) continue;
    if (b == nullptr || (f->blocks.size() > 1 && f->blocks[1] == b)) {
      return f.get();
    }
  }
  return nullptr;
}

bool SlidingWindow::Impl::IsAnchor(const Block* state) const {
  for (const SensorState& s : sensors) {
    if (s.anchor == state) return true;
  }
  return false;
}

std::unique_ptr<Block> SlidingWindow::Impl::NewBlock(Block::Kind kind, double t,
                                                     const double* x,
                                                     int size) {
  auto b = std::make_unique<Block>();
  b->kind = kind;
  b->t = t;
  b->id = next_id++;
  b->x.assign(x, x + size);
  b->x_ref = b->x;
  return b;
}

Status SlidingWindow::Impl::Fault(const Factor& f,
                                  const std::string& what) const {
  if (f.kind == Factor::Kind::kMeasurement) {
    return Status::AtLine(options.source, f.row.line,
                          what + " for this row (sensor '" +
                              setup.sensors[f.row.sensor].name +
                              "', t=" + FormatDouble(f.row.t) + ")");
  }
  return Status::Error(options.source + ": " + what + " at " +
                       Label(*f.blocks.back()));
}

bool SlidingWindow::Impl::HoldNoise(Factor* f) {
  StateDependentNoise* held = f->noise;
  if (held == nullptr) return false;
  if (f->IsAt(f->noise_x)) return true;  // held here already
  params.resize(f->blocks.size());
  for (size_t k = 0; k < f->blocks.size(); ++k) {
    params[k] = f->blocks[k]->x.data();
  }
  // The cache, if valid, was evaluated under the reference replaced here.
  // (Where the noise cannot be held here, the previous reference stays,
  // and with it the cached residual.)
  bool rewhitened = false;
  if (!held->MoveNoiseReference(params.data(),
                                f->r_valid ? f->r_cache.data() : nullptr,
                                &rewhitened)) {
    return true;
  }
  f->r_valid = f->r_valid && rewhitened;
  f->CopyValues(&f->noise_x);
  return true;
}

bool Factor::IsAt(const std::vector<double>& values) const {
  size_t at = 0;
  for (const Block* b : blocks) {
    for (double v : b->x) {
      if (at >= values.size() || v != values[at++]) return false;
    }
  }
  return at == values.size();
}

void Factor::CopyValues(std::vector<double>* values) const {
  values->clear();
  for (const Block* b : blocks) {
    values->insert(values->end(), b->x.begin(), b->x.end());
  }
}

void SlidingWindow::Impl::CacheResidual(Factor* f, const double* r) {
  f->r_cache.assign(r, r + f->cost->num_residuals());
  f->CopyValues(&f->x_cache);
  f->r_valid = true;
}

const double* SlidingWindow::Impl::Residual(Factor* f) {
  // Still at the point it was evaluated at?
  if (f->r_valid && f->IsAt(f->x_cache)) return f->r_cache.data();
  params.resize(f->blocks.size());
  for (size_t k = 0; k < f->blocks.size(); ++k) {
    params[k] = f->blocks[k]->x.data();
  }
  residual.resize(f->cost->num_residuals());
  f->r_valid = false;
  if (!f->cost->Evaluate(params.data(), residual.data(), nullptr)) {
    return nullptr;
  }
  CacheResidual(f, residual.data());
  return f->r_cache.data();
}

double SlidingWindow::Impl::TotalCost() {
  double cost = 0.0;
  for (const auto& f : factors) {
    const double* r = Residual(f.get());
    if (r == nullptr) return std::numeric_limits<double>::infinity();
    cost += RobustCost(f->loss, f->cost->num_residuals(), r);
  }
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

std::string SlidingWindow::Impl::Label(const Block& b) const {
  switch (b.kind) {
    case Block::Kind::kState:
      return "state at t=" + FormatDouble(b.t);
    case Block::Kind::kWalk:
      return "bias " + setup.sensors[b.sensor].name +
             " at t=" + FormatDouble(b.t);
    case Block::Kind::kBias:
      return "bias " + setup.sensors[b.sensor].name;
    case Block::Kind::kScale:
      return "scale " + setup.sensors[b.sensor].name;
  }
  return "block";
}

Eigen::VectorXd SlidingWindow::Impl::Predict(const Block& from,
                                             ceres::CostFunction* motion,
                                             double dt) {
  // The motion model's mean (factors/motion_prediction.h); where Newton's
  // method does not settle, its best point, which the solve then improves.
  MotionPrediction p;
  PredictMotion(motion, *setup.motion, from.x.data(), dt, &p);
  if (!p.x.allFinite()) {
    p.x.resize(n);
    setup.motion->propagate(from.x.data(), dt, p.x.data());
    for (int i = 0; i < n; ++i) {
      if (state_angles[i]) p.x[i] = WrapAngle(p.x[i]);
    }
  }
  return p.x;
}

Block* SlidingWindow::Impl::NearestState(double t, double tolerance) const {
  auto begin = states.begin() + first_main;
  auto it = std::lower_bound(
      begin, states.end(), t,
      [](const std::unique_ptr<Block>& s, double v) { return s->t < v; });
  Block* nearest = nullptr;
  if (it != states.end()) nearest = it->get();
  if (it != begin &&
      (nearest == nullptr || t - (*(it - 1))->t < nearest->t - t)) {
    nearest = (it - 1)->get();
  }
  if (nearest != nullptr && std::abs(nearest->t - t) <= tolerance) {
    return nearest;
  }
  return nullptr;
}

Block* SlidingWindow::Impl::FindOrInsertState(double t, double tolerance) {
  if (Block* near = NearestState(t, tolerance)) return near;
  auto begin = states.begin() + first_main;
  auto it = std::lower_bound(
      begin, states.end(), t,
      [](const std::unique_ptr<Block>& s, double v) { return s->t < v; });
  CHECK(it != begin) << "a row older than the window was not dropped";
  Block* a = (it - 1)->get();
  Block* b = it == states.end() ? nullptr : it->get();
  ceres::CostFunction* to_new = MakeMotionCost(setup, t - a->t);
  const Eigen::VectorXd x = Predict(*a, to_new, t - a->t);
  auto s = NewBlock(Block::Kind::kState, t, x.data(), n);
  Block* added = s.get();
  if (b != nullptr) {
    // Between two states: the motion factor a -> b becomes a -> s -> b.
    const Factor* ab = FindFactor(Factor::Kind::kMotion, a, b);
    CHECK(ab != nullptr);
    RemoveFactor(ab);
    AddFactor(Factor::Kind::kMotion, MakeMotionCost(setup, b->t - t),
              {added, b}, b->t);
  }
  AddFactor(Factor::Kind::kMotion, to_new, {a, added}, t);
  states.insert(it, std::move(s));
  return added;
}

Block* SlidingWindow::Impl::ConstantBlock(int sensor, bool is_scale) {
  SensorState& ss = sensors[sensor];
  std::unique_ptr<Block>& slot = is_scale ? ss.scale : ss.bias;
  if (slot != nullptr) return slot.get();
  const ParameterSpec& spec =
      is_scale ? setup.sensors[sensor].scale : setup.sensors[sensor].bias;
  slot = NewBlock(is_scale ? Block::Kind::kScale : Block::Kind::kBias, kNoTime,
                  spec.value.data(), static_cast<int>(spec.value.size()));
  slot->sensor = sensor;
  slot->fixed = !spec.estimated();
  if (spec.estimated() && spec.has_prior) {
    AddFactor(Factor::Kind::kParameterPrior,
              MakeGaussianPrior(spec.value, spec.prior_cov), {slot.get()},
              kNoTime);
  }
  return slot.get();
}

Block* SlidingWindow::Impl::WalkBlock(int sensor, double t, Block* state) {
  SensorState& ss = sensors[sensor];
  const ParameterSpec& spec = setup.sensors[sensor].bias;
  auto& walk = ss.walk;
  auto it = std::lower_bound(
      walk.begin(), walk.end(), t,
      [](const std::unique_ptr<Block>& b, double v) { return b->t < v; });
  if (it != walk.end() && (*it)->t == t) return it->get();
  Block* pred = it == walk.begin() ? nullptr : (it - 1)->get();
  Block* succ = it == walk.end() ? nullptr : it->get();
  const Block* start = pred != nullptr ? pred : succ;
  auto b = start != nullptr
               ? NewBlock(Block::Kind::kWalk, t, start->x.data(), start->size())
               : NewBlock(Block::Kind::kWalk, t, spec.value.data(),
                          static_cast<int>(spec.value.size()));
  b->sensor = sensor;
  b->state = state;
  Block* added = b.get();
  if (pred != nullptr) {
    if (succ != nullptr) {
      const Factor* ps = FindFactor(Factor::Kind::kWalk, pred, succ);
      CHECK(ps != nullptr);
      RemoveFactor(ps);
    }
    AddFactor(Factor::Kind::kWalk, MakeRandomWalkFactor(spec.q, t - pred->t),
              {pred, added}, t);
  } else if (spec.has_prior) {
    // The chain's first block carries the prior (as in the batch graph).
    if (succ != nullptr) {
      const Factor* prior =
          FindFactor(Factor::Kind::kParameterPrior, succ, nullptr);
      if (prior != nullptr) RemoveFactor(prior);
    }
    AddFactor(Factor::Kind::kParameterPrior,
              MakeGaussianPrior(spec.value, spec.prior_cov), {added}, t);
  }
  if (succ != nullptr) {
    AddFactor(Factor::Kind::kWalk, MakeRandomWalkFactor(spec.q, succ->t - t),
              {added, succ}, succ->t);
  }
  walk.insert(it, std::move(b));
  return added;
}

ceres::CostFunction* SlidingWindow::Impl::RowCost(const Measurement& m,
                                                  const Block* prev,
                                                  double start_t,
                                                  double state_t) const {
  // As the batch graph's (problems/factor_graph.cc): offsets of the row's
  // (and its interval start's) time from its states' times.
  double offset[2] = {m.t - state_t, 0.0};
  double dt = 0.0;
  if (prev != nullptr) {
    dt = m.t - start_t;
    offset[1] = offset[0];
    offset[0] = start_t - prev->t;
  }
  return MakeMeasurementCost(setup, m, dt, offset);
}

void SlidingWindow::Impl::AddMeasurement(
    const Measurement& m, Block* prev, double start_t, Block* state,
    const std::vector<Block*>& parameters) {
  std::vector<Block*> blocks;
  if (prev != nullptr) blocks.push_back(prev);
  blocks.push_back(state);
  blocks.insert(blocks.end(), parameters.begin(), parameters.end());
  AddFactor(Factor::Kind::kMeasurement, RowCost(m, prev, start_t, state->t),
            std::move(blocks), m.t, sensors[m.sensor].loss.get(), &m);
  factors.back()->start_t = prev != nullptr ? start_t : kNoTime;
}

void SlidingWindow::Impl::Drop(const Measurement& m, const std::string& why) {
  ++counters.rows_dropped;
  if (options.warn_dropped) {
    if (drop_warnings < kMaxDropWarnings) {
      LOG(WARNING) << Status::AtLine(options.source, m.line,
                                     "row at t=" + FormatDouble(m.t) + " (" +
                                         setup.sensors[m.sensor].name +
                                         ") dropped: " + why)
                          .message();
    } else if (drop_warnings == kMaxDropWarnings) {
      LOG(WARNING) << options.source << ": further dropped rows are counted, "
                   << "not logged";
    }
    ++drop_warnings;
  }
}

Status SlidingWindow::Impl::Push(const Measurement& m) {
  FGS_RETURN_IF_ERROR(options_status);
  const double cpu_start = options.cpu_latency ? ThreadCpuSeconds() : 0.0;
  const Status status = PushRow(m);
  if (options.cpu_latency) push_cpu_seconds += ThreadCpuSeconds() - cpu_start;
  return status;
}

// A sensor's earliest row has no previous row: it opens the first interval
// and carries no factor (as in the batch graph). When a row earlier still
// arrives, it opens the interval instead, and the former opening row
// becomes a factor measuring from it.
Status SlidingWindow::Impl::OpenInterval(const Measurement& m,
                                         double tolerance) {
  SensorState& ss = sensors[m.sensor];
  const SensorSpec& spec = setup.sensors[m.sensor];
  Block* state = FindOrInsertState(m.t, tolerance);
  if (ss.has_rows) {
    Block* later = NearestState(ss.first_t, tolerance);
    if (later == nullptr) {
      Drop(m, "the first interval of sensor '" + spec.name +
                  "' has already been marginalised");
      return Status::Ok();
    }
    if (later == state) {
      return Status::AtLine(
          options.source, m.line,
          "sensor '" + spec.name + "' (" + spec.type->name +
              ") measures over an interval, and this row lies within the "
              "time resolution of the sensor's next row; rows of an "
              "integrated sensor must be further apart");
    }
    AddMeasurement(ss.first_row, state, m.t, later,
                   ParametersAt(ss.first_row.sensor, later));
  } else {
    ss.anchor = state;
    ss.last_row_t = m.t;
  }
  // The bias random walk starts at the opening row, as the batch graph's
  // chain does (its prior sits there).
  if (spec.bias.model == ParameterModel::kRandomWalk) {
    WalkBlock(m.sensor, state->t, state);
  }
  ss.has_rows = true;
  ss.first_t = m.t;
  ss.first_row = m;
  ++counters.rows_used;
  dirty = true;
  return Status::Ok();
}

std::vector<Block*> SlidingWindow::Impl::ParametersAt(int sensor,
                                                      Block* state) {
  const SensorSpec& spec = setup.sensors[sensor];
  std::vector<Block*> parameters;
  if (spec.bias.model == ParameterModel::kConstant) {
    parameters.push_back(ConstantBlock(sensor, false));
  } else if (spec.bias.model == ParameterModel::kRandomWalk) {
    parameters.push_back(WalkBlock(sensor, state->t, state));
  }
  if (spec.scale.enabled()) parameters.push_back(ConstantBlock(sensor, true));
  return parameters;
}

Status SlidingWindow::Impl::PushRow(const Measurement& m) {
  const Clock::time_point start = Clock::now();
  ++counters.rows_pushed;
  last_gate = WindowGateVerdict();
  if (m.sensor < 0 || m.sensor >= static_cast<int>(setup.sensors.size()) ||
      m.dim != setup.sensors[m.sensor].type->dim) {
    return Status::AtLine(options.source, m.line,
                          "the row's sensor or number of values does not "
                          "match the setup");
  }
  const SensorSpec& spec = setup.sensors[m.sensor];
  SensorState& ss = sensors[m.sensor];
  if (!std::isfinite(m.t) || m.t < setup.prior_t) {
    return Status::AtLine(options.source, m.line,
                          "time " + FormatDouble(m.t) +
                              " is before the prior's time " +
                              FormatDouble(setup.prior_t));
  }
  const double tolerance = ss.tolerance;
  const double oldest = states[first_main]->t;
  if (m.t < oldest - tolerance) {
    Drop(m, "older than the window's oldest state (t=" + FormatDouble(oldest) +
                ")");
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }
  // Exact duplicates count the same information twice (ReadLog rejects
  // them too).
  for (const auto& f : factors) {
    if (f->kind == Factor::Kind::kMeasurement && f->row.t == m.t &&
        f->row.sensor == m.sensor && std::equal(m.y, m.y + m.dim, f->row.y)) {
      return Status::AtLine(options.source, m.line,
                            "duplicate of line " + std::to_string(f->row.line) +
                                " (same time, sensor and values)");
    }
  }
  auto empty_interval = [&]() {
    return Status::AtLine(
        options.source, m.line,
        "sensor '" + spec.name + "' (" + spec.type->name +
            ") measures over the interval since its previous row, and this "
            "row's interval is empty");
  };
  // The state the row would share, if any (else it starts one at m.t).
  const Block* shared = NearestState(m.t, tolerance);
  const double state_t = shared != nullptr ? shared->t : m.t;
  // Integrated types: the interval's start (state and time), and the later
  // row whose interval this row splits, if it arrived out of order.
  Block* prev = nullptr;
  double start_t = kNoTime;
  Factor* split = nullptr;
  if (spec.type->num_states == 2) {
    if (!ss.has_rows || m.t < ss.first_t) {
      // The sensor's earliest row so far opens its first interval.
      if (ss.has_rows && m.t == ss.first_t) return empty_interval();
      FGS_RETURN_IF_ERROR(OpenInterval(m, tolerance));
      push_seconds += SecondsSince(start);
      return Status::Ok();
    }
    if (m.t > ss.last_row_t) {
      prev = ss.anchor;
      start_t = ss.last_row_t;
    } else if (m.t == ss.last_row_t || m.t == ss.first_t) {
      return empty_interval();
    } else {
      for (auto& f : factors) {
        if (f->kind == Factor::Kind::kMeasurement &&
            f->row.sensor == m.sensor && f->row.t > m.t &&
            (split == nullptr || f->row.t < split->row.t)) {
          split = f.get();
        }
      }
      if (split == nullptr || split->start_t > m.t) {
        Drop(m, "its interval of sensor '" + spec.name +
                    "' has already been marginalised");
        push_seconds += SecondsSince(start);
        return Status::Ok();
      }
      prev = split->blocks[0];
      start_t = split->start_t;
    }
    if (start_t == m.t) return empty_interval();
    if (shared == prev || (split != nullptr && shared == split->blocks[1])) {
      return Status::AtLine(
          options.source, m.line,
          "sensor '" + spec.name + "' (" + spec.type->name +
              ") measures over an interval, and this row lies within the "
              "time resolution (" +
              FormatDouble(tolerance) +
              " s) of the state of the interval's other end; rows of an "
              "integrated sensor must be further apart");
    }
  }
  // Random-walk biases: a row before the live part of the chain would split
  // a random-walk factor that has already been marginalised.
  if (spec.bias.model == ParameterModel::kRandomWalk && ss.walk_marginalized &&
      (ss.walk.empty() || state_t < ss.walk.front()->t)) {
    Drop(m, "the bias random walk of sensor '" + spec.name +
                "' has already been marginalised there");
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }

  if (!PassesGate(m, prev, start_t, state_t)) {
    ++counters.rows_gated;
    GatedRow g;
    g.row = static_cast<int>(counters.rows_pushed - 1);
    g.line = m.line;
    g.sensor = m.sensor;
    g.nis = last_gate.nis;
    g.threshold = last_gate.threshold;
    gated.Add(g);
    if (spec.type->num_states == 2) {
      // The sensor's next row measures from this row's time, as in the
      // batch graph: that interval starts at a state here. The gated row's
      // own interval carries nothing; a later row whose interval it splits
      // now measures from here.
      Block* state = FindOrInsertState(m.t, tolerance);
      if (split != nullptr) RestartInterval(split, state, m.t);
      if (!ss.has_rows || m.t > ss.last_row_t) {
        ss.anchor = state;
        ss.last_row_t = m.t;
      }
      ss.has_rows = true;
      dirty = true;
    }
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }

  Block* state = FindOrInsertState(m.t, tolerance);
  AddMeasurement(m, prev, start_t, state, ParametersAt(m.sensor, state));
  // A later row whose interval this row splits now measures from here.
  if (split != nullptr) RestartInterval(split, state, m.t);
  if (spec.type->num_states == 2 && (!ss.has_rows || m.t > ss.last_row_t)) {
    ss.anchor = state;
    ss.last_row_t = m.t;
  }
  ss.has_rows = true;
  ++counters.rows_used;
  dirty = true;
  push_seconds += SecondsSince(start);
  return Status::Ok();
}

}  // namespace fgs
