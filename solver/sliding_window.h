// The sliding-window (fixed-lag) smoother: measurements are pushed as they
// arrive, a window of the newest states is solved, and a state that leaves
// the window is marginalised exactly into a linear prior on the states that
// remain (docs/window.md gives the design in full).
//
// A real-time loop:
//
//   SlidingWindow window(setup, options);
//   for each row:
//     if (row.t > window.newest_time()) {   // the previous time is complete
//       window.Process();
//       use window.filtered(), window.departed();
//     }
//     window.Push(row);
//   window.Process();  ... window.WindowEstimates(&rest);
//
// The graph is the batch smoother's (problems/factor_graph.h) restricted to
// the window: a state at the prior's time and at every row time more than
// the setup's time_resolution from the states before it (a row within it
// shares that state, predicted to its own time by the motion mean),
// motion factors between consecutive states, the Ceres measurement costs,
// random-walk bias states at their sensor's row times, constant biases and
// scales for the whole run. Each Process() solves the window on its
// square-root information form (solver/window_qr.h). Factors are linearised
// once, when they arrive (new states start at the motion model's
// prediction), and relinearised only when their linearisation has become
// inaccurate at the current estimate; then the Gauss-Newton step is
// repeated. The factorisation of the blocks before the first changed one is
// kept from the previous step, so a step costs the newest few blocks'
// elimination and an O(window) back-substitution.
//
// Marginalisation. The states that leave are eliminated first in that same
// factorisation; the rows they carry to the rest are the Schur complement of
// the leaving blocks in square-root form, kept as a LinearFactor
//   r0 + sum_i J_i (x_i - x0_i)
// on the blocks they touched. It stays linearised where it was made (first
// estimate Jacobians): in a linear problem the window is then exactly the
// Kalman filter (newest state) and the fixed-lag smoother (leaving state).
//
// Rows: a row within time_resolution of a state in the window shares it
// (the batch graph's larger ct share tolerances depend on rows still to
// come, so the window does not use them); an integrated sensor's first row
// opens its first interval and is no factor itself; a row between
// two states of the window inserts a state (the motion factor between them is
// replaced by two); a row older than the window's oldest state, or inside an
// interval whose factor has already been marginalised, is dropped with a
// warning and counted. Random-walk bias states leave with the state they sit
// at (each sensor's newest one stays until the next arrives, since the next
// random-walk factor needs it); the start state of an integrated sensor's
// pending interval stays likewise. Memory is bounded by the window. A row
// of a gated sensor that fails its chi-square gate (see Push) adds nothing
// and is counted.

#ifndef FGS_SOLVER_SLIDING_WINDOW_H_
#define FGS_SOLVER_SLIDING_WINDOW_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"
#include "solver/core/gate.h"
#include "solver/window_latency.h"

namespace fgs {

struct WindowOptions {
  // The window: the newest `states` states (>= 1), or, when lag >= 0, every
  // state within `lag` seconds of the newest. Exactly one of the two.
  int states = 0;
  double lag = -1.0;

  enum class Solver {
    kSquareRoot,  // Gauss-Newton on the window's square-root form (default)
    kCeres,       // ceres::Solve on a problem rebuilt every step (reference)
  };
  Solver solver = Solver::kSquareRoot;
  // Gauss-Newton iterations (factorisations) per step at most.
  int max_iterations = 5;
  // A factor is relinearised when its linearisation no longer predicts its
  // whitened residual at the current estimate to within this (in standard
  // deviations of the residual); a step ends when none needs it. Linear
  // factors never do, so a linear problem takes one factorisation per step.
  double linearization_tolerance = 1e-3;
  // The log's name in messages ("log.csv:12: ...").
  std::string source = "log";
  // Log a warning for each dropped row (the first 100; then count only).
  bool warn_dropped = true;
  // Also record each step's thread CPU time (cpu_latency()): on a shared
  // machine the wall-clock latency includes the time the thread waited for
  // a core. Each clock read costs time, so it is off by default.
  bool cpu_latency = false;
  // Also report the estimated biases and scales at every step
  // (filtered_parameters(), departed_parameters()): one marginal covariance
  // per such block and step. Off by default.
  bool parameter_estimates = false;
};

// An error if the options are out of range.
Status ValidateWindowOptions(const WindowOptions& options);

struct WindowEstimate {
  double t = 0.0;
  Eigen::VectorXd x;  // angles wrapped to (-pi, pi]
  Eigen::MatrixXd P;
};

struct WindowCounters {
  int64_t rows_pushed = 0;       // Push() calls
  int64_t rows_used = 0;         // rows that became factors
  int64_t rows_dropped = 0;      // older than the window: dropped
  int64_t rows_gated = 0;        // rejected by their sensor's gate
  int64_t steps = 0;             // Process() calls that solved
  int64_t iterations = 0;        // factorisations of the window
  int64_t relinearizations = 0;  // factors relinearised
  // Block eliminations done by the window's factorisations (the others
  // were kept from the previous factorisation).
  int64_t eliminations = 0;
  // Steps that stopped at max_iterations, or at a Gauss-Newton step that
  // did not lower the cost even when halved (rejected_steps counts those).
  int64_t unconverged_steps = 0;
  int64_t rejected_steps = 0;
  int64_t states_marginalized = 0;
};

// The chi-square gate's verdict on one row (setup key `gate: p`; the test
// is solver/core/gate.h TestGateAfterMotion, see Push).
struct WindowGateVerdict {
  bool tested = false;  // the sensor has a gate and the row reached it
  double nis = 0.0;     // r^T S^-1 r against the window's prediction
  double threshold = 0.0;
  bool passed = true;
};

class SlidingWindow {
 public:
  // The setup must have been validated (LoadSetup / ParseSetup). Invalid
  // options (ValidateWindowOptions) make every Push and Process fail.
  SlidingWindow(const Setup& setup, const WindowOptions& options);
  ~SlidingWindow();
  SlidingWindow(const SlidingWindow&) = delete;
  SlidingWindow& operator=(const SlidingWindow&) = delete;

  // Adds a row: a factor (and a state if the row's time is new). Rows older
  // than the window are dropped, counted and Ok. Errors, as one line naming
  // options.source and the row's line: a time before the prior's, a
  // duplicate of a row in the window, an empty interval for an integrated
  // sensor (as the batch smoother rejects them).
  //
  // Gating (a sensor with `gate: p`): the row is tested, on its own, against
  // the prediction of the last Process(): from the newest state it solved at
  // or before the row's time (its estimate then, with the joint covariance
  // of that state, the row's free bias and scale blocks and an integrated
  // sensor's interval start, from that step's factorisation), through the
  // motion model to the row's time. Before the first Process() the
  // prediction is the prior's. Rows pushed since the last Process() are not
  // in the prediction, so rows at one new time are tested independently. A
  // gated row is counted and Ok, and adds nothing: no factor, no bias block,
  // no state, except that an integrated sensor's next interval starts at a
  // gated row's time (its state is created for that, carrying no row).
  Status Push(const Measurement& row);

  // Solves the window with every row pushed so far, then marginalises the
  // states beyond the window. Afterwards filtered(), departed() and newest()
  // describe this step. Nothing to do (no new rows) is Ok with both empty.
  Status Process();

  // The filtered estimate (given the rows at times <= t) of every state
  // first completed by this Process(), oldest first: the newest state, and
  // any state inserted by an out-of-order row since the last Process() whose
  // time is later than every time reported before.
  const std::vector<WindowEstimate>& filtered() const;
  // The states that left the window in this Process(), oldest first, each
  // with its estimate given every row up to the newest time: the fixed-lag
  // smoothed estimate.
  const std::vector<WindowEstimate>& departed() const;

  // Biases and scales, with options.parameter_estimates (else empty), as
  // fgs_smooth reports them (ParameterEstimate, problems/trajectory.h:
  // sensor "name" for a bias, "name:scale" for a scale; angle components of
  // a bias wrapped; covariances from the window's factorisation).
  //
  // filtered_parameters(): for each state of filtered(), in that order, the
  // filtered estimates at its time t (given the rows at times <= t), with
  // that t: every estimated constant bias and scale that a row at or before
  // t has informed, and each random-walk bias state at t; within a time,
  // sensors in the setup's order, a sensor's bias before its scale.
  const std::vector<ParameterEstimate>& filtered_parameters() const;
  // The random-walk bias states marginalised in this Process(), oldest
  // first, at their times, each with its estimate given every row up to the
  // newest time: the fixed-lag smoothed estimate. (A chain's newest bias
  // state stays until its sensor's next row, so it may leave after the state
  // it sits at.) Constant biases and scales never leave.
  const std::vector<ParameterEstimate>& departed_parameters() const;
  // The newest state's estimate after the last Process() (false before).
  bool has_newest() const;
  const WindowEstimate& newest() const;

  // The smoothed estimate of every state still in the window, oldest first
  // (at the end of a run: with departed(), every state appears once). With
  // `parameters` (whatever options.parameter_estimates): also the smoothed
  // estimates of the random-walk bias states still in the window and of
  // every estimated constant bias and scale that a row has informed (at the
  // prior's time, as fgs_smooth writes them), by sensor in the setup's
  // order, a sensor's bias states (oldest first) before its scale. At the
  // end of a run, departed_parameters() and these hold every bias state
  // once, and the constants given every row.
  Status WindowEstimates(std::vector<WindowEstimate>* estimates,
                         std::vector<ParameterEstimate>* parameters = nullptr);

  // The newest state's time (the prior's at the start).
  double newest_time() const;
  // The oldest state's time in the window: rows before it are dropped.
  double oldest_time() const;
  int num_states() const;  // in the window

  const WindowCounters& counters() const;
  // The gate's verdict on the row of the last Push (tested false: its sensor
  // has no gate, or the row was dropped or rejected before the gate).
  const WindowGateVerdict& last_gate() const;
  // The rows the gates rejected: counted per sensor, the first ten of each
  // kept (row: the index of the Push call).
  const GatedRows& gated() const;
  // Per step: the Push() calls since the previous Process() and Process(),
  // wall clock; and their thread CPU time, if options.cpu_latency.
  const LatencyHistogram& latency() const;
  const LatencyHistogram& cpu_latency() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_SLIDING_WINDOW_H_
