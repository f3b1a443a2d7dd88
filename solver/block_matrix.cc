#include "solver/block_matrix.h"

#include <algorithm>
#include <cmath>

#include "glog/logging.h"

namespace fgs {
namespace {

BlockSymmetricMatrix::Column::iterator FindRow(BlockSymmetricMatrix::Column& c,
                                               int i) {
  return std::lower_bound(c.begin(), c.end(), i,
                          [](const std::pair<int, Eigen::MatrixXd>& e,
                             int row) { return e.first < row; });
}

}  // namespace

BlockSymmetricMatrix::BlockSymmetricMatrix(std::vector<int> block_sizes)
    : sizes_(std::move(block_sizes)), columns_(sizes_.size()) {
  offsets_.resize(sizes_.size() + 1, 0);
  for (size_t i = 0; i < sizes_.size(); ++i)
    offsets_[i + 1] = offsets_[i] + sizes_[i];
}

Eigen::MatrixXd& BlockSymmetricMatrix::At(int i, int j) {
  DCHECK_GE(i, j);
  Column& c = columns_[j];
  auto it = FindRow(c, i);
  if (it == c.end() || it->first != i) {
    it = c.insert(it, {i, Eigen::MatrixXd::Zero(sizes_[i], sizes_[j])});
  }
  return it->second;
}

const Eigen::MatrixXd* BlockSymmetricMatrix::Find(int i, int j) const {
  auto& c = const_cast<Column&>(columns_[j]);
  auto it = FindRow(c, i);
  if (it == c.end() || it->first != i) return nullptr;
  return &it->second;
}

Eigen::MatrixXd BlockSymmetricMatrix::ToDense() const {
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(dim(), dim());
  for (int j = 0; j < num_blocks(); ++j) {
    for (const auto& [i, b] : columns_[j]) {
      m.block(offsets_[i], offsets_[j], sizes_[i], sizes_[j]) = b;
      if (i != j)
        m.block(offsets_[j], offsets_[i], sizes_[j], sizes_[i]) = b.transpose();
    }
  }
  return m;
}

BlockLdlt BlockLdlt::FromFactor(BlockSymmetricMatrix factor) {
  BlockLdlt ldlt;
  ldlt.factor_ = std::move(factor);
  return ldlt;
}

BlockSymmetricMatrix BlockLdlt::SelectedInverse() const {
  const int n = factor_.num_blocks();
  std::vector<int> sizes(n);
  for (int j = 0; j < n; ++j) sizes[j] = factor_.block_size(j);
  BlockSymmetricMatrix sigma(sizes);
  for (int j = n - 1; j >= 0; --j) {
    const auto& col = factor_.column(j);
    const size_t m = col.size();
    // Sigma_ij for i in N(j).
    std::vector<Eigen::MatrixXd> s_col(m);
    for (size_t a = 1; a < m; ++a) {
      const int i = col[a].first;
      Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(sizes[i], sizes[j]);
      for (size_t b = 1; b < m; ++b) {
        const int k = col[b].first;
        // Sigma_ik = Sigma_ki^T when i < k.
        if (i >= k) {
          const Eigen::MatrixXd* s = sigma.Find(i, k);
          CHECK(s != nullptr);
          acc.noalias() -= *s * col[b].second;
        } else {
          const Eigen::MatrixXd* s = sigma.Find(k, i);
          CHECK(s != nullptr);
          acc.noalias() -= s->transpose() * col[b].second;
        }
      }
      s_col[a] = std::move(acc);
    }
    Eigen::MatrixXd sjj = col.front().second;  // D_j^-1
    for (size_t b = 1; b < m; ++b)
      sjj.noalias() -= col[b].second.transpose() * s_col[b];
    sigma.At(j, j) = 0.5 * (sjj + sjj.transpose());
    for (size_t a = 1; a < m; ++a)
      sigma.At(col[a].first, j) = std::move(s_col[a]);
  }
  return sigma;
}

}  // namespace fgs
