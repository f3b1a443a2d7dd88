#include "solver/smooth_many.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <iomanip>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "glog/logging.h"
#include "problems/log.h"
#include "problems/output_file.h"
#include "problems/trajectory.h"
#include "solver/fleet_share.h"

namespace fgs {
namespace {

namespace fs = std::filesystem;

// A path's identity for "the same file": resolved, or as written when it
// cannot be.
std::string Identity(const std::string& path) {
  std::error_code error;
  fs::path p = fs::weakly_canonical(path, error);
  if (error) p = fs::absolute(path, error).lexically_normal();
  return p.string();
}

Status CheckOutputFolder(const std::string& out_dir) {
  if (out_dir.empty()) {
    return Status::Error("--out_dir is required with --logs (see --help)");
  }
  std::error_code error;
  const fs::file_status st = fs::status(out_dir, error);
  std::string folder = out_dir;
  if (fs::exists(st)) {
    if (!fs::is_directory(st)) {
      return Status::AtLine(out_dir, 0, "--out_dir is not a folder");
    }
  } else {
    folder = fs::path(out_dir).lexically_normal().parent_path().string();
    if (folder.empty()) folder = ".";
    if (!fs::is_directory(folder, error)) {
      return Status::AtLine(out_dir, 0,
                            "--out_dir: the folder " + folder +
                                " that would hold it does not exist");
    }
  }
  if (access(folder.c_str(), W_OK) != 0) {
    return Status::AtLine(
        out_dir, 0, "--out_dir: the folder " + folder + " is not writable");
  }
  return Status::Ok();
}

// Writes the log's outputs: each first to a temporary beside it, then both
// renamed, so that a log whose second file cannot be written leaves neither
// (and any earlier files of those names as they were).
Status WriteOutputs(const LogSmoothing& r, const SmootherResult& result) {
  const std::string suffix = ".partial." + std::to_string(getpid());
  const std::string est_tmp = r.estimates + suffix;
  const std::string bias_tmp = r.biases.empty() ? "" : r.biases + suffix;
  Status s = WriteEstimates(est_tmp, result.t, result.x, result.P);
  if (s.ok() && !bias_tmp.empty()) {
    s = WriteParameterEstimates(bias_tmp, result.parameters);
  }
  auto clean = [&] {
    std::remove(est_tmp.c_str());
    if (!bias_tmp.empty()) std::remove(bias_tmp.c_str());
  };
  if (!s.ok()) {
    clean();
    // The message names the temporary: name the output instead.
    std::string message = s.message();
    for (const auto& [tmp, out] :
         {std::pair{est_tmp, r.estimates}, std::pair{bias_tmp, r.biases}}) {
      if (tmp.empty()) continue;
      for (size_t p = message.find(tmp); p != std::string::npos;
           p = message.find(tmp, p + out.size())) {
        message.replace(p, tmp.size(), out);
      }
    }
    return Status::Error(message);
  }
  if (std::rename(est_tmp.c_str(), r.estimates.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    clean();
    return Status::AtLine(r.estimates, 0, "cannot write: " + why);
  }
  if (!bias_tmp.empty() && std::rename(bias_tmp.c_str(), r.biases.c_str())) {
    const std::string why = std::strerror(errno);
    clean();
    return Status::AtLine(r.biases, 0, "cannot write: " + why);
  }
  return Status::Ok();
}

void SmoothOne(const Setup& setup, const SmoothManyOptions& options,
               LogSmoothing* r) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<Measurement> rows;
  r->status = ReadLog(r->log, setup, &rows);
  if (r->status.ok()) {
    r->rows = static_cast<int>(rows.size());
    SmootherOptions o = options.smoother;
    o.num_threads = 1;
    o.progress = nullptr;
    o.initial_states = nullptr;
    SmootherResult result;
    r->status = SmoothLog(setup, rows, r->log, o, &result);
    if (result.num_states > 0) r->states = result.num_states;
    r->solved = result.iterations > 0 || !result.message.empty();
    if (r->solved) {
      r->iterations = result.iterations;
      r->converged = result.converged;
      r->final_cost = result.final_cost;
    }
    if (r->status.ok()) {
      if (!result.converged) {
        r->warnings.push_back("the solver " + result.message +
                              "; wrote the unconverged estimates "
                              "(--allow_unconverged)");
      }
      if (result.start.rows_held_back > 0) {
        r->notes.push_back("the filter of the start held back " +
                           std::to_string(result.start.rows_held_back) +
                           " rows its linearisation could not carry");
      }
      for (const std::string& line :
           result.gated.Describe(setup.SensorNames())) {
        r->notes.push_back(line);
      }
      for (const std::string& w : result.fit.Warnings()) {
        r->warnings.push_back(w);
      }
      r->status = WriteOutputs(*r, result);
      r->written = r->status.ok();
    }
  }
  r->seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
}

}  // namespace

Status FleetOutputPaths(const PathList& logs, const std::string& out_dir,
                        bool write_biases,
                        const std::vector<std::string>& other_inputs,
                        std::vector<std::string>* estimates,
                        std::vector<std::string>* biases) {
  estimates->clear();
  biases->clear();
  // Every output, with the log that writes it.
  std::map<std::string, size_t> writer;
  std::vector<std::pair<std::string, size_t>> outputs;
  for (size_t i = 0; i < logs.size(); ++i) {
    const std::string stem = fs::path(logs.paths[i]).stem().string();
    estimates->push_back((fs::path(out_dir) / (stem + ".csv")).string());
    biases->push_back(
        write_biases ? (fs::path(out_dir) / (stem + ".biases.csv")).string()
                     : "");
    for (const std::string* out : {&estimates->back(), &biases->back()}) {
      if (out->empty()) continue;
      outputs.push_back({*out, i});
      const auto [it, inserted] = writer.emplace(Identity(*out), i);
      if (inserted) continue;
      const size_t j = it->second;
      return Status::Error(
          "--logs: '" + logs.paths[j] + "' (" + logs.Where(j) + ") and '" +
          logs.paths[i] + "' (" + logs.Where(i) + ") would both write " + *out +
          " (outputs are named by the log's stem): rename one, or smooth "
          "them into different --out_dir folders");
    }
  }
  // An output must not replace an input.
  std::vector<std::pair<std::string, std::string>> inputs;  // identity, name
  for (size_t i = 0; i < logs.size(); ++i) {
    inputs.push_back(
        {Identity(logs.paths[i]),
         "the log '" + logs.paths[i] + "' (" + logs.Where(i) + ")"});
  }
  for (const std::string& p : other_inputs) {
    if (!p.empty()) inputs.push_back({Identity(p), "'" + p + "'"});
  }
  for (const auto& [out, i] : outputs) {
    const std::string id = Identity(out);
    for (const auto& [in_id, in_name] : inputs) {
      std::error_code error;
      if (id == in_id || (fs::equivalent(out, in_id, error) && !error)) {
        return Status::AtLine(out, 0,
                              "the output of '" + logs.paths[i] + "' (" +
                                  logs.Where(i) + ") is " + in_name +
                                  ": it would be overwritten; choose another "
                                  "--out_dir");
      }
    }
  }
  return Status::Ok();
}

namespace {

// Text fields, each as its length, ':' and its bytes.
void Put(const std::string& field, std::string* out) {
  *out += std::to_string(field.size()) + ":" + field;
}
std::string Take(const std::string& in, size_t* at) {
  const size_t colon = in.find(':', *at);
  CHECK_NE(colon, std::string::npos);
  const size_t n = std::stoul(in.substr(*at, colon - *at));
  *at = colon + 1 + n;
  return in.substr(colon + 1, n);
}

// Every rank's results (its run [begin, end) of the list) on every rank.
void GatherResults(const Exchange* exchange, int begin, int end,
                   std::vector<LogSmoothing>* results) {
  if (exchange == nullptr || exchange->size() == 1) return;
  std::string mine;
  for (int i = begin; i < end; ++i) {
    const LogSmoothing& r = (*results)[i];
    Put(std::to_string(i), &mine);
    for (int v : {r.rows, r.states, r.iterations, static_cast<int>(r.solved),
                  static_cast<int>(r.converged), static_cast<int>(r.written),
                  static_cast<int>(r.status.ok())}) {
      Put(std::to_string(v), &mine);
    }
    Put(FormatDouble(r.final_cost), &mine);
    Put(FormatDouble(r.seconds), &mine);
    Put(r.status.message(), &mine);
    Put(std::to_string(r.notes.size()), &mine);
    for (const std::string& n : r.notes) Put(n, &mine);
    Put(std::to_string(r.warnings.size()), &mine);
    for (const std::string& w : r.warnings) Put(w, &mine);
  }
  std::vector<std::string> all;
  exchange->AllGatherText(mine, &all);
  for (const std::string& in : all) {
    size_t at = 0;
    while (at < in.size()) {
      LogSmoothing& r = (*results)[std::stoi(Take(in, &at))];
      r.rows = std::stoi(Take(in, &at));
      r.states = std::stoi(Take(in, &at));
      r.iterations = std::stoi(Take(in, &at));
      r.solved = Take(in, &at) == "1";
      r.converged = Take(in, &at) == "1";
      r.written = Take(in, &at) == "1";
      const bool ok = Take(in, &at) == "1";
      r.final_cost = std::stod(Take(in, &at));
      r.seconds = std::stod(Take(in, &at));
      const std::string message = Take(in, &at);
      r.status = ok ? Status::Ok() : Status::Error(message);
      r.notes.resize(std::stoul(Take(in, &at)));
      for (std::string& n : r.notes) n = Take(in, &at);
      r.warnings.resize(std::stoul(Take(in, &at)));
      for (std::string& w : r.warnings) w = Take(in, &at);
    }
  }
}

}  // namespace

Status SmoothMany(const Setup& setup, const PathList& logs,
                  const SmoothManyOptions& options,
                  std::vector<LogSmoothing>* results) {
  results->clear();
  if (options.num_threads < 1 || options.num_threads > 64) {
    return Status::Error("--threads must be in 1..64");
  }
  if (options.smoother.initial_states != nullptr) {
    return Status::Error(
        "a table of states is one log's start: with --logs, --initial_guess "
        "must be smoother, filter or prior");
  }
  if (logs.size() == 0) return Status::Error("--logs names no files");
  const Exchange* exchange = options.exchange;
  FGS_RETURN_IF_ERROR(
      AgreeOnStatus(exchange, CheckOutputFolder(options.out_dir)));
  std::vector<std::string> estimates, biases;
  FGS_RETURN_IF_ERROR(AgreeOnStatus(
      exchange, FleetOutputPaths(logs, options.out_dir, options.write_biases,
                                 options.other_inputs, &estimates, &biases)));
  // The folder, made by one process (rank 0).
  Status made;
  std::error_code error;
  if ((exchange == nullptr || exchange->rank() == 0) &&
      !fs::is_directory(options.out_dir, error)) {
    fs::create_directory(options.out_dir, error);
    if (error) {
      made = Status::AtLine(
          options.out_dir, 0,
          "--out_dir: cannot create the folder: " + error.message());
    }
  }
  FGS_RETURN_IF_ERROR(AgreeOnStatus(exchange, made));
  results->resize(logs.size());
  for (size_t i = 0; i < logs.size(); ++i) {
    LogSmoothing& r = (*results)[i];
    r.log = logs.paths[i];
    r.where = logs.Where(i);
    r.estimates = estimates[i];
    r.biases = biases[i];
  }

  // This rank's run of the logs (all of them in one process).
  int begin = 0, end = 0;
  ShareOfLogs(logs.paths, exchange, &begin, &end);
  std::atomic<size_t> next{static_cast<size_t>(begin)};
  std::mutex mutex;  // guards done and the progress lines
  size_t done = 0;
  auto work = [&] {
    for (size_t i = next++; i < static_cast<size_t>(end); i = next++) {
      LogSmoothing& r = (*results)[i];
      try {
        SmoothOne(setup, options, &r);
      } catch (const std::exception& e) {
        r.status = Status::AtLine(r.log, 0,
                                  std::string("internal error: ") + e.what());
        r.written = false;
      }
      std::lock_guard<std::mutex> lock(mutex);
      ++done;
      if (options.progress != nullptr) {
        options.progress->Update("smoothing", [&] {
          return std::to_string(done) + " of " + std::to_string(end - begin) +
                 " logs done" +
                 (begin > 0 || end < static_cast<int>(results->size())
                      ? " on this rank"
                      : "");
        });
      }
    }
  };
  const size_t threads = std::min<size_t>(options.num_threads, logs.size());
  std::vector<std::thread> pool;
  for (size_t k = 1; k < threads; ++k) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  GatherResults(exchange, begin, end, results);
  return Status::Ok();
}

std::vector<std::string> SummaryTable(
    const std::vector<LogSmoothing>& results) {
  std::vector<std::vector<std::string>> cells = {{"log", "rows", "states",
                                                  "iterations", "converged",
                                                  "final_cost", "seconds"}};
  auto count = [](int n) {
    return n < 0 ? std::string("-") : std::to_string(n);
  };
  for (const LogSmoothing& r : results) {
    std::ostringstream cost, seconds;
    cost << r.final_cost;
    seconds << std::fixed << std::setprecision(3) << r.seconds;
    cells.push_back({r.log, count(r.rows), count(r.states), count(r.iterations),
                     r.solved ? (r.converged ? "yes" : "no") : "-",
                     r.solved ? cost.str() : "-", seconds.str()});
  }
  std::vector<size_t> width(cells[0].size(), 0);
  for (const auto& row : cells) {
    for (size_t c = 0; c < row.size(); ++c) {
      width[c] = std::max(width[c], row[c].size());
    }
  }
  std::vector<std::string> lines;
  for (size_t k = 0; k < cells.size(); ++k) {
    std::string line;
    for (size_t c = 0; c < cells[k].size(); ++c) {
      const std::string& cell = cells[k][c];
      const std::string pad(width[c] - cell.size(), ' ');
      const bool left = c == 0 || c == 4;  // the log and converged
      if (c > 0) line += "  ";
      line += left ? cell + pad : pad + cell;
    }
    if (k > 0 && !results[k - 1].status.ok()) {
      // One line of printable text, as the programs' error lines: a binary
      // file's bytes quoted in the message become '?'.
      std::string message = results[k - 1].status.message();
      for (char& ch : message) {
        if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f) ch = '?';
      }
      line += "  FAILED: " + message;
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    lines.push_back(line);
  }
  return lines;
}

int CountFailed(const std::vector<LogSmoothing>& results) {
  int failed = 0;
  for (const LogSmoothing& r : results) failed += !r.status.ok();
  return failed;
}

}  // namespace fgs
