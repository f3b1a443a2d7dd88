#include "solver/block_qr.h"

#include <algorithm>
#include <numeric>

#include "Eigen/QR"
#include "glog/logging.h"

namespace fgs {

BlockQr::BlockQr(std::vector<int> block_sizes)
    : sizes_(std::move(block_sizes)),
      pending_(sizes_.size()),
      r_rows_(sizes_.size()),
      z_(sizes_.size()) {
  offsets_.assign(sizes_.size() + 1, 0);
  for (size_t i = 0; i < sizes_.size(); ++i) offsets_[i + 1] = offsets_[i] + sizes_[i];
  column_norm2_ = Eigen::VectorXd::Zero(offsets_.back());
}

void BlockQr::Push(RowGroup group) {
  const int first = group.blocks.front();
  pending_[first].push_back(std::move(group));
}

void BlockQr::AddRows(const std::vector<int>& blocks,
                      const std::vector<const double*>& jacobians,
                      const double* r, int m) {
  CHECK_EQ(blocks.size(), jacobians.size());
  if (blocks.empty()) return;
  std::vector<int> order(blocks.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return blocks[a] < blocks[b]; });
  RowGroup g;
  int width = 0;
  for (int k : order) width += sizes_[blocks[k]];
  g.J.resize(m, width);
  g.r = Eigen::Map<const Eigen::VectorXd>(r, m);
  int col = 0;
  for (int k : order) {
    const int s = sizes_[blocks[k]];
    g.blocks.push_back(blocks[k]);
    g.J.middleCols(col, s) =
        Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                       Eigen::RowMajor>>(jacobians[k], m, s);
    column_norm2_.segment(offsets_[blocks[k]], s) +=
        g.J.middleCols(col, s).colwise().squaredNorm().transpose();
    col += s;
  }
  Push(std::move(g));
}

Status BlockQr::Factorize(const std::vector<std::string>& labels) {
  const int n = num_blocks();
  for (int j = 0; j < n; ++j) {
    std::vector<RowGroup>& groups = pending_[j];
    const int sj = sizes_[j];
    auto undetermined = [&](int component) {
      const std::string label =
          j < static_cast<int>(labels.size()) ? labels[j] : "block " + std::to_string(j);
      return Status::Error(label + " is not determined by the data and priors (component " +
                           std::to_string(component + 1) + ")");
    };
    if (groups.empty()) return undetermined(0);
    // The blocks these rows touch, and their column offsets in the stack.
    std::vector<int> cols;
    for (const RowGroup& g : groups) cols.insert(cols.end(), g.blocks.begin(), g.blocks.end());
    std::sort(cols.begin(), cols.end());
    cols.erase(std::unique(cols.begin(), cols.end()), cols.end());
    std::vector<int> col_offset(cols.size() + 1, 0);
    for (size_t c = 0; c < cols.size(); ++c) col_offset[c + 1] = col_offset[c] + sizes_[cols[c]];
    const int width = col_offset.back();
    int rows = 0;
    for (const RowGroup& g : groups) rows += static_cast<int>(g.r.size());
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(rows, width + 1);
    int row = 0;
    for (const RowGroup& g : groups) {
      const int m = static_cast<int>(g.r.size());
      int gc = 0;
      for (int b : g.blocks) {
        const int c = static_cast<int>(std::lower_bound(cols.begin(), cols.end(), b) - cols.begin());
        a.block(row, col_offset[c], m, sizes_[b]) = g.J.middleCols(gc, sizes_[b]);
        gc += sizes_[b];
      }
      a.block(row, width, m, 1) = g.r;
      row += m;
    }
    groups.clear();
    groups.shrink_to_fit();
    Eigen::VectorXd norms = a.leftCols(sj).colwise().norm().transpose();
    if (rows < sj) return undetermined(rows);
    Eigen::HouseholderQR<Eigen::Ref<Eigen::MatrixXd>> qr(a);
    const Eigen::MatrixXd& f = qr.matrixQR();
    for (int c = 0; c < sj; ++c) {
      if (!(std::abs(f(c, c)) > 1e-9 * norms[c]) || norms[c] == 0.0) return undetermined(c);
      // The stack may hold only what earlier eliminations left of this
      // column: rounding noise, if the rows saw it only in a fixed
      // combination with an earlier block. Judge against the whole column.
      if (!(std::abs(f(c, c)) > 1e-12 * std::sqrt(column_norm2_[offsets_[j] + c]))) {
        return undetermined(c);
      }
    }
    auto& out = r_rows_[j];
    out.clear();
    out.emplace_back(j, f.block(0, 0, sj, sj).triangularView<Eigen::Upper>().toDenseMatrix());
    for (size_t c = 1; c < cols.size(); ++c) {
      out.emplace_back(cols[c], f.block(0, col_offset[c], sj, sizes_[cols[c]]));
    }
    z_[j] = f.block(0, width, sj, 1);
    // What remains touches only the later blocks.
    const int keep = std::min(rows, width) - sj;
    if (cols.size() > 1 && keep > 0) {
      RowGroup g;
      g.blocks.assign(cols.begin() + 1, cols.end());
      g.J = f.block(sj, sj, keep, width - sj).triangularView<Eigen::Upper>();
      g.r = f.block(sj, width, keep, 1);
      Push(std::move(g));
    }
  }
  return Status::Ok();
}

Eigen::VectorXd BlockQr::Step() const {
  Eigen::VectorXd dx = Eigen::VectorXd::Zero(dim());
  for (int j = num_blocks() - 1; j >= 0; --j) {
    const auto& row = r_rows_[j];
    Eigen::VectorXd rhs = -z_[j];
    for (size_t c = 1; c < row.size(); ++c) {
      const int i = row[c].first;
      rhs.noalias() -= row[c].second * dx.segment(offsets_[i], sizes_[i]);
    }
    dx.segment(offsets_[j], sizes_[j]) =
        row.front().second.triangularView<Eigen::Upper>().solve(rhs);
  }
  return dx;
}

BlockLdlt BlockQr::ToLdlt() const {
  BlockSymmetricMatrix factor(sizes_);
  for (int j = 0; j < num_blocks(); ++j) {
    const auto& row = r_rows_[j];
    const auto rjj = row.front().second.triangularView<Eigen::Upper>();
    const Eigen::MatrixXd rjj_inv =
        rjj.solve(Eigen::MatrixXd::Identity(sizes_[j], sizes_[j]));
    factor.At(j, j) = rjj_inv * rjj_inv.transpose();  // D_j^-1
    for (size_t c = 1; c < row.size(); ++c) {
      factor.At(row[c].first, j) = (rjj_inv * row[c].second).transpose();  // L_ij
    }
  }
  return BlockLdlt::FromFactor(std::move(factor));
}

}  // namespace fgs
