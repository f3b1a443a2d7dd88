#include "problems/log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "problems/output_file.h"

namespace fgs {
namespace {

// A value no sensor of the type can report (docs/formats.md, "Plausible
// values"), or "": an angle beyond kMaxTurns turns, a range below what the
// sensor can read (LowestRange), any value beyond kMaxMagnitude (1e9 of the
// log's units: far beyond any drive, and where double-precision residuals
// stop resolving the noise).
constexpr double kMaxTurns = 4.0;
constexpr double kMaxMagnitude = 1e9;
// Standard deviations of the noise, and of an offset's prior, beyond which
// a negative range is not a reading.
constexpr double kRangeSigmas = 6.0;

// The lowest range component i of the sensor can plausibly read: a range
// row is y = (1 + k) |d| + b + e with |d| >= 0 and 1 + k > 0, so y may lie
// below zero by the noise and by a negative offset b, down to the offset's
// lowest plausible value less kRangeSigmas noise stds. -infinity where the
// offset is free (estimated without a prior, or a random walk).
double LowestRange(const SensorSpec& s, int i) {
  const double noise = kRangeSigmas * std::sqrt(std::max(0.0, s.R(i, i)));
  const ParameterSpec& b = s.bias;
  if (!b.enabled()) return -noise;
  if (b.model != ParameterModel::kConstant) {
    return -std::numeric_limits<double>::infinity();
  }
  const double mean = b.value.size() > i ? b.value[i] : 0.0;
  if (b.has_prior) {
    return mean - kRangeSigmas * std::sqrt(std::max(0.0, b.prior_cov(i, i))) -
           noise;
  }
  if (b.has_value) return mean - noise;  // held at its value
  return -std::numeric_limits<double>::infinity();
}

std::string Implausible(const SensorSpec& s, int i, double y) {
  const SensorTypeInfo& type = *s.type;
  if (type.is_angle[i] && std::abs(y) > kMaxTurns * 2.0 * M_PI) {
    return "is an angle beyond 4 turns (radians are expected)";
  }
  const std::string name = type.name;
  if ((name == "range" || (name == "range_bearing" && i == 0)) && y < 0.0) {
    const double lowest = LowestRange(s, i);
    if (y < lowest) {
      char floor[32];  // to 6 digits: 6 * 0.1 reads -0.6
      std::snprintf(floor, sizeof(floor), "%.6g", lowest);
      return "is a negative range beyond the sensor's noise and offset "
             "(the lowest plausible reading is " +
             std::string(floor) + ")";
    }
  }
  if (std::abs(y) > kMaxMagnitude) return "is beyond 1e9 in magnitude";
  return "";
}

}  // namespace

namespace {

// Times beyond this (3000 years) are a unit mistake (ms, ns), and their
// differences would overflow the motion noise q dt^3.
constexpr double kMaxAbsTime = 1e11;
// Distinct row times closer than this are rounding noise, not two instants:
// the motion noise over such an interval underflows.
constexpr double kMinTimeStep = 1e-9;

}  // namespace

LogReader::LogReader(const std::string& path, const Setup& setup)
    : lines_(path), setup_(setup), status_(lines_.status()) {}

bool LogReader::Next(Measurement* m) {
  if (!status_.ok()) return false;
  std::string_view line;
  std::vector<std::string_view>& f = fields_;
  while (lines_.Next(&line)) {
    SplitCsvFields(line, &f);
    if (first_) {
      first_ = false;
      if (!f.empty() && f[0] == "t") {
        if (f.size() < 3 || f[1] != "sensor") {
          status_ = lines_.Error("header must begin t,sensor,y1");
          return false;
        }
        continue;
      }
    }
    if (f.size() < 3) {
      status_ = lines_.Error("expected t,sensor,y1[,y2...], got " +
                             std::to_string(f.size()) + " field(s)");
      return false;
    }
    if (!ParseFiniteDouble(f[0], &m->t)) {
      status_ = lines_.Error("time '" + std::string(f[0]) +
                             "' is not a finite number");
      return false;
    }
    if (std::abs(m->t) > kMaxAbsTime) {
      status_ = lines_.Error("time " + std::string(f[0]) +
                             " is beyond +-1e11 s (times are in seconds)");
      return false;
    }
    m->sensor = setup_.FindSensor(std::string(f[1]));
    if (m->sensor < 0) {
      status_ = lines_.Error("unknown sensor '" + std::string(f[1]) +
                             "' (not in " + setup_.path + ")");
      return false;
    }
    const SensorSpec& s = setup_.sensors[m->sensor];
    m->dim = s.type->dim;
    const int given = static_cast<int>(f.size()) - 2;
    if (given != m->dim) {
      status_ = lines_.Error("sensor '" + s.name + "' (" + s.type->name +
                             ") takes " + std::to_string(m->dim) +
                             " value(s), the row has " + std::to_string(given));
      return false;
    }
    for (int i = 0; i < m->dim; ++i) {
      if (!ParseFiniteDouble(f[2 + i], &m->y[i])) {
        status_ =
            lines_.Error("value y" + std::to_string(i + 1) + " '" +
                         std::string(f[2 + i]) + "' is not a finite number");
        return false;
      }
      const std::string why = Implausible(s, i, m->y[i]);
      if (!why.empty()) {
        status_ = lines_.Error("value y" + std::to_string(i + 1) + " '" +
                               std::string(f[2 + i]) + "' of sensor '" +
                               s.name + "' (" + s.type->name + ") " + why);
        return false;
      }
    }
    m->line = lines_.line_number();
    return true;
  }
  status_ = lines_.status();
  return false;
}

Status SortAndCheckRows(const std::string& path, const Setup& setup,
                        std::vector<Measurement>* rows) {
  std::stable_sort(
      rows->begin(), rows->end(),
      [](const Measurement& a, const Measurement& b) { return a.t < b.t; });
  for (size_t i = 0; i < rows->size(); ++i) {
    const Measurement& m = (*rows)[i];
    if (m.t < setup.prior_t) {
      return Status::AtLine(path, m.line,
                            "time " + FormatDouble(m.t) +
                                " is before the prior's time " +
                                FormatDouble(setup.prior_t));
    }
    const double previous_t = i > 0 ? (*rows)[i - 1].t : setup.prior_t;
    if (m.t > previous_t && m.t - previous_t < kMinTimeStep) {
      return Status::AtLine(
          path, m.line,
          "time " + FormatDouble(m.t) + " is only " +
              FormatDouble(m.t - previous_t) + " s after " +
              (i > 0 ? "line " + std::to_string((*rows)[i - 1].line) + "'s"
                     : std::string("the prior's")) +
              " time " + FormatDouble(previous_t) +
              " (distinct times must be at least 1e-9 s apart; give "
              "simultaneous rows the same time)");
    }
    // Exact duplicates sit next to each other among rows at equal times.
    for (size_t j = i; j-- > 0 && (*rows)[j].t == m.t;) {
      const Measurement& o = (*rows)[j];
      if (o.sensor == m.sensor && std::equal(o.y, o.y + o.dim, m.y)) {
        return Status::AtLine(path, std::max(o.line, m.line),
                              "duplicate of line " +
                                  std::to_string(std::min(o.line, m.line)) +
                                  " (same time, sensor and values)");
      }
    }
  }
  return Status::Ok();
}

Status ReadLog(const std::string& path, const Setup& setup,
               std::vector<Measurement>* rows) {
  rows->clear();
  LogReader reader(path, setup);
  Measurement m;
  while (reader.Next(&m)) rows->push_back(m);
  FGS_RETURN_IF_ERROR(reader.status());
  if (rows->empty()) return Status::AtLine(path, 0, "the log has no rows");
  return SortAndCheckRows(path, setup, rows);
}

Status WriteLog(const std::string& path, const Setup& setup,
                const std::vector<Measurement>& rows) {
  int max_dim = 1;
  for (const SensorSpec& s : setup.sensors)
    max_dim = std::max(max_dim, s.type->dim);
  AtomicFileWriter file(path);
  std::string& out = file.buffer();
  out = "t,sensor";
  for (int i = 0; i < max_dim; ++i) out += ",y" + std::to_string(i + 1);
  out += "\n";
  for (const Measurement& m : rows) {
    AppendDouble(&out, m.t);
    out += ',';
    out += setup.sensors[m.sensor].name;
    for (int i = 0; i < m.dim; ++i) {
      out += ',';
      AppendDouble(&out, m.y[i]);
    }
    out += '\n';
    file.MaybeFlush();
  }
  return file.Commit();
}

}  // namespace fgs
