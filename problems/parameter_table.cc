#include "problems/parameter_table.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <string_view>

#include "Eigen/Cholesky"
#include "problems/csv.h"
#include "problems/output_file.h"

namespace fgs {

Status ReadParameterTable(const std::string& path,
                          std::vector<ParameterEstimate>* rows, bool* has_cov) {
  rows->clear();
  *has_cov = false;
  LineReader lines(path);
  FGS_RETURN_IF_ERROR(lines.status());
  std::string_view line;
  if (!lines.Next(&line)) {
    FGS_RETURN_IF_ERROR(lines.status());
    return Status::AtLine(path, 0, "the file is empty");
  }
  std::vector<std::string_view> f;
  SplitCsvFields(line, &f);
  const std::vector<std::string> header(f.begin(), f.end());
  if (header.size() < 3 || header[0] != "t" || header[1] != "sensor") {
    return lines.Error("header must begin t,sensor,s1");
  }
  int m = 0;
  while (2 + m < static_cast<int>(header.size()) &&
         header[2 + m] == "s" + std::to_string(m + 1)) {
    ++m;
  }
  if (m == 0) return lines.Error("no value columns s1..sm");
  const std::vector<std::string> p_names = CovarianceColumnNames(m);
  const int rest = static_cast<int>(header.size()) - 2 - m;
  if (rest != 0) {
    if (rest != static_cast<int>(p_names.size()) ||
        !std::equal(p_names.begin(), p_names.end(), header.begin() + 2 + m)) {
      return lines.Error("after s1..s" + std::to_string(m) +
                         " expected nothing or the covariance columns P11..P" +
                         std::to_string(m) + std::to_string(m));
    }
    *has_cov = true;
  }
  while (lines.Next(&line)) {
    SplitCsvFields(line, &f);
    if (f.size() != header.size()) {
      return lines.Error("expected " + std::to_string(header.size()) +
                         " fields, got " + std::to_string(f.size()));
    }
    ParameterEstimate r;
    if (!ParseFiniteDouble(f[0], &r.t)) {
      return lines.Error("time '" + std::string(f[0]) +
                         "' is not a finite number");
    }
    r.sensor = std::string(f[1]);
    if (r.sensor.empty()) return lines.Error("the sensor name is empty");
    int d = 0;
    while (d < m && !f[2 + d].empty()) ++d;
    if (d == 0) return lines.Error("no value in s1");
    for (int k = d; k < m; ++k) {
      if (!f[2 + k].empty()) {
        return lines.Error("s" + std::to_string(k + 1) +
                           " given after an "
                           "empty s" +
                           std::to_string(d + 1));
      }
    }
    r.value.resize(d);
    for (int k = 0; k < d; ++k) {
      if (!ParseFiniteDouble(f[2 + k], &r.value[k])) {
        return lines.Error("s" + std::to_string(k + 1) + ": '" +
                           std::string(f[2 + k]) + "' is not a finite number");
      }
    }
    if (*has_cov) {
      r.cov.resize(d, d);
      for (int i = 0, c = 2 + m; i < m; ++i) {
        for (int j = i; j < m; ++j, ++c) {
          if (i >= d || j >= d) continue;
          double v;
          if (!ParseFiniteDouble(f[c], &v)) {
            return lines.Error(p_names[c - 2 - m] + ": '" + std::string(f[c]) +
                               "' is not a finite number");
          }
          r.cov(i, j) = r.cov(j, i) = v;
        }
      }
    }
    rows->push_back(std::move(r));
  }
  FGS_RETURN_IF_ERROR(lines.status());
  if (rows->empty()) return Status::AtLine(path, 0, "the file has no rows");
  return Status::Ok();
}

Status ScoreParameters(const std::vector<ParameterEstimate>& estimates,
                       const std::vector<ParameterEstimate>& truth,
                       double time_tolerance,
                       std::vector<ParameterScore>* scores, int* truth_only) {
  scores->clear();
  *truth_only = 0;
  // The truth by name, in time order.
  std::map<std::string, std::vector<const ParameterEstimate*>> by_name;
  for (const ParameterEstimate& r : truth) by_name[r.sensor].push_back(&r);
  std::map<std::string, int> index;
  for (const ParameterEstimate& e : estimates) {
    if (e.cov.size() == 0) {
      return Status::Error("the estimates of " + e.sensor +
                           " have no covariance (a truth file given as the "
                           "estimates?)");
    }
    auto [it, fresh] = index.emplace(e.sensor, scores->size());
    if (fresh) {
      ParameterScore s;
      s.name = e.sensor;
      s.dim = static_cast<int>(e.value.size());
      scores->push_back(s);
    }
    ParameterScore& s = (*scores)[it->second];
    const auto t = by_name.find(e.sensor);
    const ParameterEstimate* match = nullptr;
    if (t != by_name.end()) {
      for (const ParameterEstimate* r : t->second) {
        if (std::abs(r->t - e.t) <= time_tolerance &&
            r->value.size() == e.value.size()) {
          match = r;
          break;
        }
      }
    }
    if (match == nullptr) {
      ++s.without_truth;
      continue;
    }
    ++s.matched;
    const Eigen::VectorXd error = e.value - match->value;
    if (s.rmse.empty()) {
      s.rmse.assign(s.dim, 0.0);
      s.error.assign(error.data(), error.data() + s.dim);
      for (int i = 0; i < s.dim; ++i)
        s.z.push_back(error[i] / std::sqrt(e.cov(i, i)));
    }
    for (int i = 0; i < s.dim; ++i) s.rmse[i] += error[i] * error[i];
    s.nees += error.dot(e.cov.ldlt().solve(error));
  }
  int matched = 0;
  for (ParameterScore& s : *scores) {
    matched += s.matched;
    if (s.matched == 0) continue;
    for (double& v : s.rmse) v = std::sqrt(v / s.matched);
    s.nees /= s.matched;
  }
  for (const auto& [name, rows] : by_name) {
    if (index.count(name) == 0) ++*truth_only;
  }
  if (matched == 0) {
    return Status::Error(
        "no bias or scale estimate has a truth row of the same name and time");
  }
  return Status::Ok();
}

std::string FormatParameterScores(const std::vector<ParameterScore>& scores,
                                  int truth_only) {
  std::string out;
  char buf[128];
  auto list = [&](const std::vector<double>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) {
      std::snprintf(buf, sizeof(buf), "%s%.6g", i ? " " : "", v[i]);
      s += buf;
    }
    return s;
  };
  for (const ParameterScore& s : scores) {
    if (s.matched == 0) {
      out += "parameter " + s.name + ": no truth (" +
             std::to_string(s.without_truth) + " rows)\n";
    } else if (s.matched == 1 && s.without_truth == 0) {
      out += "parameter " + s.name + ": error " + list(s.error) + ", z " +
             list(s.z) + " (error / reported std)\n";
    } else {
      std::snprintf(buf, sizeof(buf), "%.6g", s.nees);
      const std::string nees = buf;
      out += "parameter " + s.name + ": " + std::to_string(s.matched) +
             " rows matched (" + std::to_string(s.without_truth) +
             " without truth), rmse " + list(s.rmse) + ", nees " + nees + " (" +
             std::to_string(s.dim) + " dof per row)\n";
    }
  }
  if (truth_only > 0) {
    out += "parameters in the truth without estimates: " +
           std::to_string(truth_only) + "\n";
  }
  return out;
}

}  // namespace fgs
