#include "problems/trajectory.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "Eigen/Cholesky"
#include "problems/csv.h"
#include "problems/output_file.h"

namespace fgs {
namespace {

// Parses "x<k>" or "P<ij>" style names; returns the index or -1.
int ParseIndex(const std::string& name, char prefix) {
  if (name.size() < 2 || name[0] != prefix) return -1;
  int v = 0;
  for (size_t i = 1; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9' || v > 1000) return -1;
    v = 10 * v + (name[i] - '0');
  }
  return v;
}

}  // namespace

bool StateTable::Has(int component) const {
  return std::find(columns.begin(), columns.end(), component) != columns.end();
}

std::vector<std::string> CovarianceColumnNames(int n) {
  std::vector<std::string> names;
  for (int i = 1; i <= n; ++i) {
    for (int j = i; j <= n; ++j) {
      names.push_back("P" + std::to_string(i) + std::to_string(j));
    }
  }
  return names;
}

Status ReadStateTable(const std::string& path, int state_dim,
                      StateTable* table) {
  *table = StateTable();
  table->path = path;
  LineReader lines(path);
  FGS_RETURN_IF_ERROR(lines.status());
  std::string line;
  if (!lines.Next(&line)) {
    FGS_RETURN_IF_ERROR(lines.status());
    return Status::AtLine(path, 0, "the file is empty");
  }
  const std::vector<std::string> header = SplitCsvLine(line);
  if (header.empty() || header[0] != "t") {
    return lines.Error("header must begin with t, then x1..xn");
  }
  // Header: t, x columns, then optionally the P columns.
  size_t i = 1;
  int max_x = 0;
  for (; i < header.size() && !header[i].empty() && header[i][0] == 'x'; ++i) {
    const int k = ParseIndex(header[i], 'x');
    if (k < 1) return lines.Error("bad column name '" + header[i] + "'");
    // The covariance's names P<i><j> are unambiguous up to 9 components
    // (fgs states have 4 or 5).
    if (k > 9) {
      return lines.Error("column " + header[i] +
                         " is not a state column (at most x9)");
    }
    if (state_dim > 0 && k > state_dim) {
      return lines.Error("column " + header[i] + " is not in the state (" +
                         std::to_string(state_dim) + " components)");
    }
    if (std::find(table->columns.begin(), table->columns.end(), k - 1) !=
        table->columns.end()) {
      return lines.Error("column " + header[i] + " appears twice");
    }
    table->columns.push_back(k - 1);
    max_x = std::max(max_x, k);
  }
  if (table->columns.empty()) return lines.Error("no state columns x1..xn");
  const size_t num_x = table->columns.size();
  if (i < header.size()) {
    // Covariance columns: exactly the upper triangle of the full state.
    int n = state_dim > 0 ? state_dim : max_x;
    const std::string p_range =
        "P11..P" + std::to_string(n) + std::to_string(n);
    if (header[i].empty()) {
      return lines.Error("column " + std::to_string(i + 1) +
                         " has no name (a trailing comma?)");
    }
    if (header[i][0] != 'P') {
      return lines.Error("unknown column '" + header[i] +
                         "' (expected t, x1..xn, then optionally " + p_range +
                         ")");
    }
    const std::vector<std::string> got(header.begin() + i, header.end());
    if (got.size() != static_cast<size_t>(n * (n + 1) / 2) ||
        got != CovarianceColumnNames(n)) {
      return lines.Error(
          "after the state columns expected the covariance "
          "columns " +
          p_range);
    }
    if (static_cast<int>(num_x) != n) {
      return lines.Error("estimates with covariances must give all " +
                         std::to_string(n) + " state columns");
    }
    table->has_cov = true;
  }
  table->dim = state_dim > 0 ? state_dim : max_x;
  const int n = table->dim;
  const size_t expected_fields = header.size();
  while (lines.Next(&line)) {
    const std::vector<std::string> f = SplitCsvLine(line);
    if (f.size() != expected_fields) {
      return lines.Error("expected " + std::to_string(expected_fields) +
                         " values, got " + std::to_string(f.size()));
    }
    std::vector<double> v(f.size());
    for (size_t k = 0; k < f.size(); ++k) {
      if (!ParseFiniteDouble(f[k], &v[k])) {
        return lines.Error("column " + header[k] + ": '" + f[k] +
                           "' is not a finite number");
      }
    }
    if (!table->t.empty() && !(v[0] > table->t.back())) {
      return lines.Error("times must increase strictly (" + f[0] + " follows " +
                         FormatDouble(table->t.back()) + ")");
    }
    Eigen::VectorXd x =
        Eigen::VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
    for (size_t k = 0; k < num_x; ++k) x[table->columns[k]] = v[1 + k];
    table->t.push_back(v[0]);
    table->x.push_back(x);
    table->lines.push_back(lines.line_number());
    if (table->has_cov) {
      Eigen::MatrixXd P(n, n);
      size_t c = 1 + num_x;
      for (int a = 0; a < n; ++a) {
        for (int b = a; b < n; ++b) P(a, b) = P(b, a) = v[c++];
      }
      if (Eigen::LLT<Eigen::MatrixXd>(P).info() != Eigen::Success) {
        return lines.Error("the covariance is not positive definite");
      }
      table->P.push_back(P);
    }
  }
  FGS_RETURN_IF_ERROR(lines.status());
  if (table->t.empty()) return Status::AtLine(path, 0, "the file has no rows");
  return Status::Ok();
}

Status WriteEstimates(const std::string& path, const std::vector<double>& t,
                      const std::vector<Eigen::VectorXd>& x,
                      const std::vector<Eigen::MatrixXd>& P) {
  if (t.empty()) return Status::AtLine(path, 0, "no estimates to write");
  const int n = static_cast<int>(x.front().size());
  for (size_t k = 0; k < t.size(); ++k) {
    if (!std::isfinite(t[k]) || !x[k].allFinite() || !P[k].allFinite()) {
      return Status::AtLine(path, 0,
                            "not written: the estimate at t=" +
                                FormatDouble(t[k]) + " is not finite");
    }
  }
  AtomicFileWriter file(path);
  std::string& out = file.buffer();
  out = "t";
  for (int i = 1; i <= n; ++i) out += ",x" + std::to_string(i);
  for (const std::string& name : CovarianceColumnNames(n)) out += "," + name;
  out += "\n";
  for (size_t k = 0; k < t.size(); ++k) {
    AppendDouble(&out, t[k]);
    for (int i = 0; i < n; ++i) {
      out += ',';
      AppendDouble(&out, x[k][i]);
    }
    for (int i = 0; i < n; ++i) {
      for (int j = i; j < n; ++j) {
        out += ',';
        AppendDouble(&out, P[k](i, j));
      }
    }
    out += '\n';
    file.MaybeFlush();
  }
  return file.Commit();
}

Status WriteParameterEstimates(const std::string& path,
                               const std::vector<ParameterEstimate>& rows) {
  int m = 1;
  for (const ParameterEstimate& r : rows) {
    m = std::max(m, static_cast<int>(r.value.size()));
    if (!std::isfinite(r.t) || !r.value.allFinite() || !r.cov.allFinite()) {
      return Status::AtLine(path, 0,
                            "not written: the estimate of " + r.sensor +
                                " at t=" + FormatDouble(r.t) +
                                " is not finite");
    }
  }
  // Without any covariance (a simulation's true values): no P columns.
  // (An empty file of estimates keeps them: it is estimates, none yet.)
  bool with_cov = rows.empty();
  for (const ParameterEstimate& r : rows) with_cov |= r.cov.size() > 0;
  std::string out = "t,sensor";
  for (int i = 1; i <= m; ++i) out += ",s" + std::to_string(i);
  if (with_cov) {
    for (const std::string& name : CovarianceColumnNames(m)) out += "," + name;
  }
  out += "\n";
  for (const ParameterEstimate& r : rows) {
    const int d = static_cast<int>(r.value.size());
    out += FormatDouble(r.t) + "," + r.sensor;
    for (int i = 0; i < m; ++i) {
      out += ",";
      if (i < d) out += FormatDouble(r.value[i]);
    }
    for (int i = 0; i < m && with_cov; ++i) {
      for (int j = i; j < m; ++j) {
        out += ",";
        if (i < r.cov.rows() && j < r.cov.cols())
          out += FormatDouble(r.cov(i, j));
      }
    }
    out += "\n";
  }
  return WriteFileAtomically(path, out);
}

}  // namespace fgs
