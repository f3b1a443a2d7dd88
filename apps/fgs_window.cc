// fgs_window: sliding-window (fixed-lag) estimation, the log's rows taken in
// file order as if they arrived in that order.

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "apps/app_util.h"
#include "gflags/gflags.h"
#include "problems/log.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/trajectory.h"
#include "solver/sliding_window.h"
#include "solver/window_output.h"

DEFINE_string(setup, "", "sensor setup (YAML)");
DEFINE_string(log, "",
              "measurement log (CSV: t,sensor,y1[,y2]), in arrival order");
DEFINE_string(out, "",
              "output: the filtered estimate of the newest state at each "
              "processed time (CSV)");
DEFINE_string(
    lagged_out, "",
    "output: the estimate of each state as it leaves the window (CSV)");
DEFINE_string(biases_out, "",
              "output: every estimated bias and scale with its covariance, "
              "in fgs_smooth's --biases_out format (CSV: t,sensor,s1[,s2..],"
              "P11,..): each random-walk bias state as it leaves the window "
              "(fixed lag), each constant bias and scale at the end of the "
              "run (given every row)");
DEFINE_string(filtered_biases_out, "",
              "output: the filtered estimate of every estimated bias and "
              "scale at each processed time (the times of --out; CSV, the "
              "columns of --biases_out)");
DEFINE_int32(window, 0, "the window as a number of states (>= 1)");
DEFINE_double(lag, -1.0, "the window as a time span in seconds (>= 0)");
DEFINE_string(solver, "square_root",
              "square_root (Gauss-Newton on the window's square-root form) or "
              "ceres (ceres::Solve every step; slower, for reference)");
DEFINE_int32(max_iterations, 5,
             "Gauss-Newton iterations per step at most (1 to 1000)");

namespace fgs {
namespace {

Status WriteAll(const std::vector<WindowEstimate>& estimates,
                EstimateStream* stream) {
  if (stream == nullptr) return Status::Ok();
  for (const WindowEstimate& e : estimates) {
    FGS_RETURN_IF_ERROR(stream->Write(e));
  }
  return Status::Ok();
}

// fgs_smooth's row order: by sensor in the setup's order, a sensor's bias
// (its states in time order) before its scale.
void SortAsBatch(const Setup& setup, std::vector<ParameterEstimate>* rows) {
  std::map<std::string, int> rank;
  for (size_t i = 0; i < setup.sensors.size(); ++i) {
    rank[setup.sensors[i].name] = static_cast<int>(2 * i);
    rank[setup.sensors[i].name + ":scale"] = static_cast<int>(2 * i + 1);
  }
  std::stable_sort(rows->begin(), rows->end(),
                   [&](const ParameterEstimate& a, const ParameterEstimate& b) {
                     return rank.at(a.sensor) < rank.at(b.sensor);
                   });
}

Status Run() {
  FGS_RETURN_IF_ERROR(RequireFlags(
      {{"setup", FLAGS_setup}, {"log", FLAGS_log}, {"out", FLAGS_out}}));
  FGS_RETURN_IF_ERROR(
      CheckOutputs({{"setup", FLAGS_setup}, {"log", FLAGS_log}},
                   {{"out", FLAGS_out},
                    {"lagged_out", FLAGS_lagged_out},
                    {"biases_out", FLAGS_biases_out},
                    {"filtered_biases_out", FLAGS_filtered_biases_out}}));
  WindowOptions options;
  const bool by_count =
      !gflags::GetCommandLineFlagInfoOrDie("window").is_default;
  const bool by_lag = !gflags::GetCommandLineFlagInfoOrDie("lag").is_default;
  if (by_count == by_lag) {
    return Status::Error(
        "give exactly one of --window (states) and --lag (seconds)");
  }
  if (by_count && FLAGS_window < 1) {
    return Status::Error("--window must be at least 1 state, not " +
                         std::to_string(FLAGS_window));
  }
  if (by_lag && !(FLAGS_lag >= 0.0 && std::isfinite(FLAGS_lag))) {
    return Status::Error("--lag must be a finite number of seconds >= 0");
  }
  if (FLAGS_max_iterations < 1 || FLAGS_max_iterations > 1000) {
    return Status::Error("--max_iterations must be in 1..1000");
  }
  if (by_count) options.states = FLAGS_window;
  if (by_lag) options.lag = FLAGS_lag;
  if (FLAGS_solver == "ceres") {
    options.solver = WindowOptions::Solver::kCeres;
  } else if (FLAGS_solver != "square_root") {
    return Status::Error("--solver must be square_root or ceres, not '" +
                         FLAGS_solver + "'");
  }
  options.max_iterations = FLAGS_max_iterations;
  options.source = FLAGS_log;
  options.cpu_latency = true;
  const bool biases = !FLAGS_biases_out.empty();
  const bool filtered_biases = !FLAGS_filtered_biases_out.empty();
  options.parameter_estimates = biases || filtered_biases;

  Setup setup;
  FGS_RETURN_IF_ERROR(LoadSetup(FLAGS_setup, &setup));
  LogReader reader(FLAGS_log, setup);
  FGS_RETURN_IF_ERROR(reader.status());
  EstimateStream out, lagged;
  FGS_RETURN_IF_ERROR(out.Open(FLAGS_out, setup.state_dim()));
  EstimateStream* lagged_ptr = nullptr;
  if (!FLAGS_lagged_out.empty()) {
    FGS_RETURN_IF_ERROR(lagged.Open(FLAGS_lagged_out, setup.state_dim()));
    lagged_ptr = &lagged;
  }

  SlidingWindow window(setup, options);
  // The bias files are written whole at the end, with fgs_smooth's writer
  // (WriteParameterEstimates: atomically, the header's width from the rows).
  std::vector<ParameterEstimate> lagged_parameters, filtered_parameters;
  auto process = [&]() -> Status {
    FGS_RETURN_IF_ERROR(window.Process());
    FGS_RETURN_IF_ERROR(WriteAll(window.filtered(), &out));
    if (biases) {
      lagged_parameters.insert(lagged_parameters.end(),
                               window.departed_parameters().begin(),
                               window.departed_parameters().end());
    }
    if (filtered_biases) {
      filtered_parameters.insert(filtered_parameters.end(),
                                 window.filtered_parameters().begin(),
                                 window.filtered_parameters().end());
    }
    return WriteAll(window.departed(), lagged_ptr);
  };
  Measurement m;
  int64_t rows = 0;
  double previous_t = setup.prior_t;
  while (reader.Next(&m)) {
    ++rows;
    // As ReadLog checks sorted rows (problems/log.cc): distinct times closer
    // than 1e-9 s are rounding noise, whose motion noise underflows.
    if (m.t != previous_t && std::abs(m.t - previous_t) < 1e-9) {
      return Status::AtLine(
          FLAGS_log, m.line,
          "time " + FormatDouble(m.t) +
              " is within 1e-9 s of the previous "
              "row's (or the prior's) time but not equal (distinct times must "
              "be "
              "at least 1e-9 s apart; give simultaneous rows the same time)");
    }
    previous_t = m.t;
    // A later time completes the times before it.
    if (m.t > window.newest_time()) FGS_RETURN_IF_ERROR(process());
    FGS_RETURN_IF_ERROR(window.Push(m));
  }
  FGS_RETURN_IF_ERROR(reader.status());
  if (rows == 0) return Status::AtLine(FLAGS_log, 0, "the log has no rows");
  FGS_RETURN_IF_ERROR(process());
  std::vector<WindowEstimate> rest;
  std::vector<ParameterEstimate> rest_parameters;
  FGS_RETURN_IF_ERROR(
      window.WindowEstimates(&rest, biases ? &rest_parameters : nullptr));
  FGS_RETURN_IF_ERROR(WriteAll(rest, lagged_ptr));
  // The bias files first: they check that every value is finite, and a run
  // that fails there leaves no output at all.
  if (biases) {
    lagged_parameters.insert(lagged_parameters.end(), rest_parameters.begin(),
                             rest_parameters.end());
    SortAsBatch(setup, &lagged_parameters);
    FGS_RETURN_IF_ERROR(
        WriteParameterEstimates(FLAGS_biases_out, lagged_parameters));
  }
  if (filtered_biases) {
    FGS_RETURN_IF_ERROR(WriteParameterEstimates(FLAGS_filtered_biases_out,
                                                filtered_parameters));
  }
  FGS_RETURN_IF_ERROR(out.Commit());
  if (lagged_ptr != nullptr) FGS_RETURN_IF_ERROR(lagged.Commit());

  const WindowCounters& c = window.counters();
  const LatencyHistogram& l = window.latency();
  std::cout << "processed " << c.rows_pushed << " rows in " << c.steps
            << " steps (" << c.iterations << " factorisations, "
            << c.unconverged_steps << " steps unconverged, " << c.rejected_steps
            << " of them at a step that did not descend); " << c.rows_dropped
            << " rows dropped as older than the window, " << c.rows_gated
            << " gated\n";
  // Gated rows per sensor, with the log lines of the first few (as
  // fgs_smooth prints them).
  for (const std::string& line : window.gated().Describe(setup.SensorNames())) {
    std::cout << line << "\n";
  }
  const LatencyHistogram& cpu = window.cpu_latency();
  std::cout << "per-step latency: median " << l.Quantile(0.5) * 1e6
            << " us, p99 " << l.Quantile(0.99) * 1e6 << " us, max "
            << l.max() * 1e6 << " us (thread CPU time: median "
            << cpu.Quantile(0.5) * 1e6 << " us, p99 "
            << cpu.Quantile(0.99) * 1e6 << " us, max " << cpu.max() * 1e6
            << " us)\n";
  std::cout << "wrote " << out.rows() << " filtered estimates to " << FLAGS_out;
  if (lagged_ptr != nullptr) {
    std::cout << " and " << lagged.rows() << " lagged estimates to "
              << FLAGS_lagged_out;
  }
  std::cout << "\n";
  if (biases || filtered_biases) {
    std::cout << "wrote";
    if (biases) {
      std::cout << " " << lagged_parameters.size()
                << " bias and scale estimates (fixed lag) to "
                << FLAGS_biases_out;
    }
    if (biases && filtered_biases) std::cout << " and";
    if (filtered_biases) {
      std::cout << " " << filtered_parameters.size()
                << " filtered bias and scale estimates to "
                << FLAGS_filtered_biases_out;
    }
    std::cout << "\n";
  }
  return Status::Ok();
}

}  // namespace
}  // namespace fgs

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Sliding-window (fixed-lag) estimation: the log's rows are taken in file "
      "order, as they would arrive; a window of the newest states is solved "
      "and the states that leave it are marginalised exactly.\n"
      "usage: fgs_window --setup=setup.yaml --log=log.csv --out=filtered.csv "
      "(--window=N | --lag=SECONDS) [--lagged_out=lagged.csv] "
      "[--biases_out=biases.csv] [--filtered_biases_out=filtered_biases.csv]",
      &argc, &argv);
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok()) s = fgs::Run();
  if (!s.ok()) return fgs::Fail(s);
  return 0;
}
