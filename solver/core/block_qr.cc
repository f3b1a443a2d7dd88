#include "solver/core/block_qr.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "Eigen/QR"
#include "glog/logging.h"
#include "solver/core/exchange.h"
#include "solver/core/parallel_for.h"

namespace fgs {
namespace {

using ConstRowMajorMap =
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                   Eigen::RowMajor>>;

// Householder QR, in place, of the first `size` columns of a column-major
// rows x cols matrix (leading dimension rows), the reflections applied to
// every later column: what Eigen's unblocked HouseholderQR computes (the
// same reflections, R on and above the diagonal, the essential parts below),
// without its allocations and expression overhead on these small stacks.
void HouseholderInPlace(int rows, int size, int cols, double* a) {
  for (int k = 0; k < size; ++k) {
    double* v = a + static_cast<size_t>(k) * rows;  // column k
    double tail = 0.0;
    for (int i = k + 1; i < rows; ++i) tail += v[i] * v[i];
    const double c0 = v[k];
    double tau = 0.0;
    if (tail > std::numeric_limits<double>::min()) {
      double beta = std::sqrt(c0 * c0 + tail);
      if (c0 >= 0.0) beta = -beta;
      const double scale = 1.0 / (c0 - beta);
      for (int i = k + 1; i < rows; ++i) v[i] *= scale;
      tau = (beta - c0) / beta;
      v[k] = beta;
    } else {
      for (int i = k + 1; i < rows; ++i) v[i] = 0.0;
      continue;  // H = I
    }
    // Column c -= tau v (v^T column c), v = [1, v_{k+1..}].
    for (int c = k + 1; c < cols; ++c) {
      double* w = a + static_cast<size_t>(c) * rows;
      double dot = w[k];
      for (int i = k + 1; i < rows; ++i) dot += v[i] * w[i];
      dot *= tau;
      w[k] -= dot;
      for (int i = k + 1; i < rows; ++i) w[i] -= dot * v[i];
    }
  }
}

}  // namespace

BlockQr::BlockQr(std::vector<int> block_sizes, BlockPartition partition)
    : sizes_(std::move(block_sizes)),
      num_threads_(std::max(1, partition.num_threads)),
      exchange_(partition.exchange),
      head_(sizes_.size(), -1),
      tail_(sizes_.size(), -1),
      row_begin_(sizes_.size(), 0),
      row_end_(sizes_.size(), 0) {
  const int n = static_cast<int>(sizes_.size());
  offsets_.assign(n + 1, 0);
  for (int i = 0; i < n; ++i) offsets_[i + 1] = offsets_[i] + sizes_[i];
  column_norm2_ = Eigen::VectorXd::Zero(offsets_.back());
  z_ = Eigen::VectorXd::Zero(offsets_.back());
  tail_begin_ = partition.tail_begin < 0 ? n : partition.tail_begin;
  std::vector<int> begins = partition.segment_begin;
  if (begins.empty()) begins.assign(1, 0);
  CHECK_EQ(begins[0], 0);
  CHECK_LE(tail_begin_, n);
  CHECK(std::is_sorted(begins.begin(), begins.end()));
  CHECK_LE(begins.back(), tail_begin_);
  part_of_block_.assign(n, 0);
  parts_.resize(begins.size() + 1);
  for (size_t s = 0; s < begins.size(); ++s) {
    Part& part = parts_[s];
    part.begin = begins[s];
    part.end = s + 1 < begins.size() ? begins[s + 1] : tail_begin_;
    part.tail_norm2.assign(offsets_[n] - offsets_[tail_begin_], 0.0);
    std::fill(part_of_block_.begin() + part.begin,
              part_of_block_.begin() + part.end, static_cast<int>(s));
  }
  Part& tail = parts_.back();
  tail.begin = tail_begin_;
  tail.end = n;
  std::fill(part_of_block_.begin() + tail_begin_, part_of_block_.end(),
            num_parts() - 1);
}

void BlockQr::Reserve(size_t num_groups, size_t num_doubles, int p) {
  // Factorising adds about one group per block (their values go in made,
  // reused: NewGroup).
  Part& part = parts_[p];
  const size_t blocks = static_cast<size_t>(part.end - part.begin);
  part.groups.reserve(num_groups + blocks);
  part.group_blocks.reserve(3 * (num_groups + blocks));
  part.data.reserve(num_doubles);
}

void BlockQr::Clear() {
  for (Part& part : parts_) {
    part.groups.clear();
    part.group_blocks.clear();
    part.data.clear();
    part.made.clear();
    part.made_pending = 0;
    part.entries.clear();
    part.r_data.clear();
    part.has_input_marks = false;
    part.to_tail.clear();
    part.direct.clear();
    std::fill(part.tail_norm2.begin(), part.tail_norm2.end(), 0.0);
  }
  std::fill(head_.begin(), head_.end(), -1);
  std::fill(tail_.begin(), tail_.end(), -1);
  z_.setZero();
  column_norm2_.setZero();
  sealed_ = false;
  factorized_ = false;
  has_sigma_ = false;
  rows_released_ = false;
}

void BlockQr::ReleaseRows() {
  CHECK(factorized_);
  for (Part& part : parts_) {
    std::vector<Group>().swap(part.groups);
    std::vector<int>().swap(part.group_blocks);
    std::vector<double>().swap(part.data);
    std::vector<double>().swap(part.made);
    part.made_pending = 0;
  }
  rows_released_ = true;
}

void BlockQr::Seal() const {
  if (sealed_) return;
  // The segments' rows on the tail's columns, in segment order (every
  // rank's), then the tail's own.
  const int t = offsets_[tail_begin_];
  const int k = dim() - t;
  if (k > 0) {
    std::vector<double> segments,
        own(column_norm2_.data() + t, column_norm2_.data() + dim());
    for (int p = 0; p + 1 < num_parts(); ++p) {
      std::vector<double>& norm2 = parts_[p].tail_norm2;
      segments.insert(segments.end(), norm2.begin(), norm2.end());
      std::fill(norm2.begin(), norm2.end(), 0.0);
    }
    SumOverParts(exchange_, k, segments, own, column_norm2_.data() + t);
  }
  input_first_.assign(num_parts() + 1, 0);
  for (int p = 0; p < num_parts(); ++p) {
    const Part& part = parts_[p];
    input_first_[p + 1] =
        input_first_[p] + static_cast<int>(part.has_input_marks
                                               ? part.input_groups
                                               : part.groups.size());
  }
  sealed_ = true;
}

void BlockQr::FinishRows() { Seal(); }

void BlockQr::Restart(Part* part) {
  if (!part->has_input_marks) {
    part->input_groups = part->groups.size();
    part->input_group_blocks = part->group_blocks.size();
    part->has_input_marks = true;
    // Eliminating leaves in R at most about as many values as came in (so
    // they are seldom regrown and copied). made is reused from its start
    // whenever no made group is pending (NewGroup), and so stays small.
    part->r_data.reserve(part->data.size());
    // At least a block and its successor in each block row of R (a motion
    // factor's pattern), so that the entries seldom grow.
    part->entries.reserve(2 * static_cast<size_t>(part->end - part->begin));
    return;
  }
  part->groups.resize(part->input_groups);
  part->group_blocks.resize(part->input_group_blocks);
  part->made.clear();
  part->made_pending = 0;
  std::fill(head_.begin() + part->begin, head_.begin() + part->end, -1);
  std::fill(tail_.begin() + part->begin, tail_.begin() + part->end, -1);
  for (size_t g = 0; g < part->groups.size(); ++g) {
    part->groups[g].next = -1;
    if (!part->groups[g].direct) Push(part, static_cast<int>(g));
  }
}

int BlockQr::NewGroup(Part* part, const int* blocks, int num_blocks, int rows,
                      int width, bool made) {
  Group g;
  DCHECK_LT(rows, 1 << 29);
  g.rows = rows;
  g.width = width;
  g.num_blocks = num_blocks;
  // (Four billion block indices would take 16 GB on their own.)
  CHECK_LE(part->group_blocks.size(), std::numeric_limits<uint32_t>::max());
  g.blocks_at = static_cast<uint32_t>(part->group_blocks.size());
  part->group_blocks.insert(part->group_blocks.end(), blocks,
                            blocks + num_blocks);
  g.made = made;
  if (made) {
    if (part->made_pending == 0) part->made.clear();
    ++part->made_pending;
  }
  std::vector<double>& values = made ? part->made : part->data;
  g.data_at = values.size();
  values.resize(values.size() + static_cast<size_t>(rows) * (width + 1), 0.0);
  part->groups.push_back(g);
  return static_cast<int>(part->groups.size()) - 1;
}

void BlockQr::Push(Part* part, int group) {
  const int first = part->group_blocks[part->groups[group].blocks_at];
  if (tail_[first] < 0) {
    head_[first] = group;
  } else {
    part->groups[tail_[first]].next = group;
  }
  tail_[first] = group;
}

Eigen::Map<const Eigen::MatrixXd> BlockQr::EntryMatrix(int j, int e) const {
  const Entry& entry = EntryAt(j, e);
  return Eigen::Map<const Eigen::MatrixXd>(
      &parts_[part_of_block_[j]].r_data[entry.data_at], sizes_[j],
      sizes_[entry.block]);
}

void BlockQr::AddRows(const std::vector<int>& blocks,
                      const std::vector<const double*>& jacobians,
                      const double* r, int m, int tag, int part_index) {
  CHECK_EQ(blocks.size(), jacobians.size());
  if (blocks.empty()) return;
  // The distinct blocks, ascending (a block given twice has its Jacobians
  // summed).
  int sorted[16];
  std::vector<int> sorted_heap;
  int* distinct = sorted;
  if (blocks.size() > 16) {
    sorted_heap.resize(blocks.size());
    distinct = sorted_heap.data();
  }
  std::copy(blocks.begin(), blocks.end(), distinct);
  std::sort(distinct, distinct + blocks.size());
  const int num_distinct = static_cast<int>(
      std::unique(distinct, distinct + blocks.size()) - distinct);
  CHECK(!sealed_) << "rows added after FinishRows or a factorisation";
  const int p = part_index >= 0 ? part_index : part_of_block_[distinct[0]];
  Part* part = &parts_[p];
  const bool in_segment = p + 1 < num_parts();
  // A segment's rows on the tail alone: passed on as they are.
  const bool direct = in_segment && distinct[0] >= tail_begin_;
  if (in_segment) {
    CHECK(direct || part_of_block_[distinct[0]] == p)
        << "rows given to a part that does not hold their first block";
    CHECK(part_of_block_[distinct[num_distinct - 1]] == p ||
          distinct[num_distinct - 1] >= tail_begin_)
        << "a row group across two segments of the partition";
  } else {
    CHECK_GE(distinct[0], tail_begin_) << "tail rows on a segment's block";
  }
  int width = 0;
  for (int k = 0; k < num_distinct; ++k) width += sizes_[distinct[k]];
  const int g = NewGroup(part, distinct, num_distinct, m, width, false);
  part->groups[g].tag = tag;
  part->groups[g].direct = direct;
  double* a = GroupData(part, part->groups[g]);  // column-major, zeroed
  auto column_of = [&](int block) {
    int col = 0;
    for (int k = 0; distinct[k] != block; ++k) col += sizes_[distinct[k]];
    return col;
  };
  for (size_t k = 0; k < blocks.size(); ++k) {
    const int s = sizes_[blocks[k]];
    const int col = column_of(blocks[k]);
    const double* jac = jacobians[k];  // row-major m x s
    for (int i = 0; i < m; ++i) {
      for (int c = 0; c < s; ++c) {
        a[static_cast<size_t>(col + c) * m + i] += jac[i * s + c];
      }
    }
  }
  std::copy(r, r + m, a + static_cast<size_t>(width) * m);
  const int t = offsets_[tail_begin_];
  for (int c = 0, k = 0; k < num_distinct; ++k) {
    const int b = distinct[k];
    for (int e = 0; e < sizes_[b]; ++e, ++c) {
      double sum = 0.0;
      for (int i = 0; i < m; ++i)
        sum += a[static_cast<size_t>(c) * m + i] *
               a[static_cast<size_t>(c) * m + i];
      // A segment's rows on the tail: summed in segment order by Seal.
      if (in_segment && b >= tail_begin_) {
        part->tail_norm2[offsets_[b] + e - t] += sum;
      } else {
        column_norm2_[offsets_[b] + e] += sum;
      }
    }
  }
  if (direct) {
    part->direct.push_back(g);
  } else {
    Push(part, g);
  }
}

bool BlockQr::Eliminate(Part* part, const double* damping, double damping_scale,
                        int* bad_block, int* bad_component) {
  part->entries.clear();
  part->r_data.clear();
  // Its rows on the tail alone first, then what eliminating leaves there.
  part->to_tail = part->direct;
  z_.segment(offsets_[part->begin], offsets_[part->end] - offsets_[part->begin])
      .setZero();
  const bool is_segment = part != &parts_.back();
  std::vector<int> cols, col_offset;
  std::vector<double> work;
  Eigen::VectorXd norms;
  for (int j = part->begin; j < part->end; ++j) {
    row_begin_[j] = row_end_[j] = static_cast<int>(part->entries.size());
    const int sj = sizes_[j];
    auto undetermined = [&](int component) {
      *bad_block = j;
      *bad_component = component;
      return false;
    };
    if (head_[j] < 0 && damping == nullptr) return undetermined(0);
    // The blocks these rows touch, and their column offsets in the stack.
    cols.assign(1, j);
    int rows = damping != nullptr ? sj : 0;
    for (int g = head_[j]; g >= 0; g = part->groups[g].next) {
      const Group& group = part->groups[g];
      const int* b = &part->group_blocks[group.blocks_at];
      cols.insert(cols.end(), b, b + group.num_blocks);
      rows += group.rows;
    }
    std::sort(cols.begin(), cols.end());
    cols.erase(std::unique(cols.begin(), cols.end()), cols.end());
    col_offset.assign(cols.size() + 1, 0);
    for (size_t c = 0; c < cols.size(); ++c) {
      col_offset[c + 1] = col_offset[c] + sizes_[cols[c]];
    }
    const int width = col_offset.back();
    // The stack [J r], column-major (leading dimension rows): the damping
    // rows of block j first, then the groups.
    work.assign(static_cast<size_t>(rows) * (width + 1), 0.0);
    double* const a = work.data();
    auto at = [&](int i, int c) -> double& {
      return a[static_cast<size_t>(c) * rows + i];
    };
    int row = 0;
    if (damping != nullptr) {
      for (int c = 0; c < sj; ++c) {
        at(c, c) = damping_scale * damping[offsets_[j] + c];
      }
      row = sj;
    }
    for (int g = head_[j]; g >= 0; g = part->groups[g].next) {
      const Group& group = part->groups[g];
      const int m = group.rows;
      const double* d = GroupData(*part, group);
      const int* b = &part->group_blocks[group.blocks_at];
      int c = 0;
      for (int k = 0, gc = 0; k < group.num_blocks; ++k) {
        while (cols[c] != b[k]) ++c;  // both ascending
        for (int e = 0; e < sizes_[b[k]]; ++e, ++gc) {
          std::copy_n(d + static_cast<size_t>(gc) * m, m,
                      &at(row, col_offset[c] + e));
        }
      }
      std::copy_n(d + static_cast<size_t>(group.width) * m, m, &at(row, width));
      row += m;
      if (group.made) --part->made_pending;
    }
    head_[j] = tail_[j] = -1;
    norms.resize(sj);
    for (int c = 0; c < sj; ++c) {
      double sum = 0.0;
      for (int i = 0; i < rows; ++i) sum += at(i, c) * at(i, c);
      norms[c] = std::sqrt(sum);
    }
    if (rows < sj) return undetermined(rows);
    HouseholderInPlace(rows, std::min(rows, width), width + 1, a);
    for (int c = 0; c < sj; ++c) {
      if (damping != nullptr) {
        // Regularised: only a pivot that vanishes (a column the rows and
        // the damping both leave empty) or is not finite fails.
        if (!(std::abs(at(c, c)) > 0.0) || !std::isfinite(at(c, c))) {
          return undetermined(c);
        }
        continue;
      }
      if (!(std::abs(at(c, c)) > 1e-9 * norms[c]) || norms[c] == 0.0) {
        return undetermined(c);
      }
      // The stack may hold only what earlier eliminations left of this
      // column: rounding noise, if the rows saw it only in a fixed
      // combination with an earlier block. Judge against the whole column.
      if (!(std::abs(at(c, c)) >
            1e-12 * std::sqrt(column_norm2_[offsets_[j] + c]))) {
        return undetermined(c);
      }
    }
    // Block row j of R (R_jj upper triangular), and z_j.
    for (size_t c = 0; c < cols.size(); ++c) {
      const int s = sizes_[cols[c]];
      Entry e;
      e.block = cols[c];
      e.data_at = part->r_data.size();
      part->r_data.resize(part->r_data.size() + static_cast<size_t>(sj) * s);
      double* out = &part->r_data[e.data_at];
      for (int k = 0; k < s; ++k) {
        for (int i = 0; i < sj; ++i) {
          out[static_cast<size_t>(k) * sj + i] =
              c == 0 && i > k ? 0.0 : at(i, col_offset[c] + k);
        }
      }
      part->entries.push_back(e);
    }
    row_end_[j] = static_cast<int>(part->entries.size());
    for (int i = 0; i < sj; ++i) z_[offsets_[j] + i] = at(i, width);
    // What remains touches only the later blocks: rows sj .. sj + keep - 1
    // of the columns after block j, upper triangular.
    const int keep = std::min(rows, width) - sj;
    if (cols.size() > 1 && keep > 0) {
      const int rest = width - sj;
      const int g =
          NewGroup(part, cols.data() + 1, static_cast<int>(cols.size()) - 1,
                   keep, rest, true);
      double* out = GroupData(part, part->groups[g]);  // zeroed
      for (int k = 0; k < rest; ++k) {
        for (int i = 0; i <= std::min(k, keep - 1); ++i) {
          out[static_cast<size_t>(k) * keep + i] = at(sj + i, sj + k);
        }
      }
      for (int i = 0; i < keep; ++i) {
        out[static_cast<size_t>(rest) * keep + i] = at(sj + i, width);
      }
      // A segment's rows on the tail: its reduced system, stacked in
      // segment order once every segment is done.
      if (is_segment && cols[1] >= part->end) {
        part->to_tail.push_back(g);
      } else {
        Push(part, g);
      }
    }
  }
  return true;
}

bool BlockQr::Factorize(const double* damping, int* bad_block,
                        int* bad_component, double damping_scale) {
  CHECK(!rows_released_);
  Seal();
  factorized_ = false;
  has_sigma_ = false;
  const int segments = num_parts() - 1;
  std::vector<int> bad(segments, -1), component(segments, 0);
  ParallelFor(num_threads_, segments, [&](int s) {
    Restart(&parts_[s]);
    if (!Eliminate(&parts_[s], damping, damping_scale, &bad[s],
                   &component[s])) {
      CHECK_GE(bad[s], 0);
    }
  });
  // The first block that failed, in block order, as one pass would find
  // (on the first rank with one).
  int local = -1;
  for (int s = 0; s < segments && local < 0; ++s) {
    if (bad[s] >= 0) local = s;
  }
  failed_rank_ = FirstRankWith(exchange_, local >= 0);
  if (failed_rank_ >= 0) {
    const bool mine = exchange_ == nullptr || exchange_->rank() == failed_rank_;
    if (bad_block != nullptr) *bad_block = mine ? bad[local] : -1;
    if (bad_component != nullptr) *bad_component = mine ? component[local] : 0;
    return false;
  }
  failed_rank_ = 0;
  StackOnTail();
  Part* tail = &parts_.back();
  int tail_bad = -1, tail_component = 0;
  if (!Eliminate(tail, damping, damping_scale, &tail_bad, &tail_component)) {
    if (bad_block != nullptr) *bad_block = tail_bad;
    if (bad_component != nullptr) *bad_component = tail_component;
    return false;
  }
  factorized_ = true;
  return true;
}

void BlockQr::StackOnTail() {
  Part* tail = &parts_.back();
  Restart(tail);
  const int segments = num_parts() - 1;
  auto add = [&](const int* blocks, int num_blocks, int rows, int width,
                 const double* data) {
    const int copy = NewGroup(tail, blocks, num_blocks, rows, width, true);
    std::copy_n(data, static_cast<size_t>(rows) * (width + 1),
                GroupData(tail, tail->groups[copy]));
    Push(tail, copy);
  };
  if (exchange_ == nullptr || exchange_->size() == 1) {
    for (int s = 0; s < segments; ++s) {
      const Part& from = parts_[s];
      for (int g : from.to_tail) {
        const Group& group = from.groups[g];
        add(&from.group_blocks[group.blocks_at], group.num_blocks, group.rows,
            group.width, GroupData(from, group));
      }
    }
    return;
  }
  // Every rank's segments' groups, packed as: the group count, then per
  // group its block count, its blocks (from the tail's first), rows, width
  // and [J r].
  std::vector<std::vector<double>> mine(segments), all;
  for (int s = 0; s < segments; ++s) {
    const Part& from = parts_[s];
    std::vector<double>& out = mine[s];
    out.push_back(static_cast<double>(from.to_tail.size()));
    for (int g : from.to_tail) {
      const Group& group = from.groups[g];
      out.push_back(group.num_blocks);
      for (int k = 0; k < group.num_blocks; ++k) {
        out.push_back(from.group_blocks[group.blocks_at + k] - tail_begin_);
      }
      out.push_back(group.rows);
      out.push_back(group.width);
      const double* d = GroupData(from, group);
      out.insert(out.end(), d,
                 d + static_cast<size_t>(group.rows) * (group.width + 1));
    }
  }
  GatherSegments(exchange_, mine, &all);
  std::vector<int> blocks;
  for (const std::vector<double>& in : all) {
    size_t at = 0;
    const int groups = static_cast<int>(in[at++]);
    for (int g = 0; g < groups; ++g) {
      const int num_blocks = static_cast<int>(in[at++]);
      blocks.resize(num_blocks);
      for (int k = 0; k < num_blocks; ++k) {
        blocks[k] = tail_begin_ + static_cast<int>(in[at++]);
      }
      const int rows = static_cast<int>(in[at++]);
      const int width = static_cast<int>(in[at++]);
      add(blocks.data(), num_blocks, rows, width, &in[at]);
      at += static_cast<size_t>(rows) * (width + 1);
    }
  }
}

double BlockQr::SquaredZ() const {
  CHECK(factorized_);
  // Part by part: each rank's segments' share, then the tail's.
  const int parts = num_parts();
  std::vector<double> segments(parts - 1);
  for (int p = 0; p + 1 < parts; ++p) {
    const Part& part = parts_[p];
    segments[p] = z_.segment(offsets_[part.begin],
                             offsets_[part.end] - offsets_[part.begin])
                      .squaredNorm();
  }
  const Part& tail = parts_.back();
  const std::vector<double> own(
      1, z_.segment(offsets_[tail.begin],
                    offsets_[tail.end] - offsets_[tail.begin])
             .squaredNorm());
  double sum = 0.0;
  SumOverParts(exchange_, 1, segments, own, &sum);
  return sum;
}

void BlockQr::Substitute(const Part& part, const Eigen::VectorXd& rhs,
                         double sign, Eigen::VectorXd* dx) const {
  int max_size = 0;
  for (int j = part.begin; j < part.end; ++j)
    max_size = std::max(max_size, sizes_[j]);
  Eigen::VectorXd work(max_size);
  for (int j = part.end - 1; j >= part.begin; --j) {
    const int sj = sizes_[j];
    auto h = work.head(sj);
    h = sign * rhs.segment(offsets_[j], sj);
    for (int e = 1; e < RowEntries(j); ++e) {
      const int i = EntryAt(j, e).block;
      h.noalias() -= EntryMatrix(j, e) * dx->segment(offsets_[i], sizes_[i]);
    }
    EntryMatrix(j, 0).triangularView<Eigen::Upper>().solveInPlace(h);
    dx->segment(offsets_[j], sj) = h;
  }
}

Eigen::VectorXd BlockQr::Step() const {
  CHECK(factorized_);
  Eigen::VectorXd dx = Eigen::VectorXd::Zero(dim());
  Substitute(parts_.back(), z_, -1.0, &dx);
  ParallelFor(num_threads_, num_parts() - 1,
              [&](int s) { Substitute(parts_[s], z_, -1.0, &dx); });
  return dx;
}

int BlockQr::num_input_groups() const {
  Seal();
  return input_first_.back();
}

void BlockQr::InputGroupRange(int p, int* first, int* end) const {
  Seal();
  *first = input_first_[p];
  *end = input_first_[p + 1];
}

int BlockQr::PartOfGroup(int group) const {
  Seal();
  return static_cast<int>(
             std::upper_bound(input_first_.begin(), input_first_.end(), group) -
             input_first_.begin()) -
         1;
}

int BlockQr::input_tag(int group) const {
  const int p = PartOfGroup(group);
  return parts_[p].groups[group - input_first_[p]].tag;
}

void BlockQr::InputRows(int group, const Eigen::VectorXd& dx,
                        std::vector<double>* r,
                        std::vector<double>* j_dx) const {
  CHECK(!rows_released_);
  const int p = PartOfGroup(group);
  const Part& part = parts_[p];
  const Group& g = part.groups[group - input_first_[p]];
  const int m = g.rows;
  const double* d = GroupData(part, g);
  r->assign(d + static_cast<size_t>(g.width) * m,
            d + static_cast<size_t>(g.width + 1) * m);
  j_dx->assign(m, 0.0);
  double* out = j_dx->data();
  int c = 0;
  for (int k = 0; k < g.num_blocks; ++k) {
    const int b = part.group_blocks[g.blocks_at + k];
    for (int e = 0; e < sizes_[b]; ++e, ++c) {
      const double v = dx[offsets_[b] + e];
      if (v == 0.0) continue;
      const double* col = d + static_cast<size_t>(c) * m;
      for (int i = 0; i < m; ++i) out[i] += col[i] * v;
    }
  }
}

Eigen::VectorXd BlockQr::SolveNormalOfRows(
    const std::vector<Eigen::VectorXd>& w_by_group) const {
  CHECK(factorized_);
  CHECK(!rows_released_);
  Seal();
  const int parts = num_parts();
  const Part& tail = parts_.back();
  const int t0 = offsets_[tail.begin];
  const int tail_dim = offsets_[tail.end] - t0;
  // R^T y = J^T w, block by block ascending: y_j = R_jj^-T (b_j - sum_{k<j}
  // R_kj^T y_k), each solved y_j scattered into the later blocks of its row
  // of R. A part's J^T w and its scatter onto the tail go to its own list,
  // summed over every rank's parts in order (SquaredZ's rule), so that the
  // answer has the same bits at every thread and rank count.
  Eigen::VectorXd y = Eigen::VectorXd::Zero(dim());
  std::vector<double> segments(static_cast<size_t>(parts - 1) * tail_dim, 0.0);
  std::vector<double> own(tail_dim, 0.0);
  // The forward solve over blocks [begin, end); a segment's scatter onto the
  // tail goes to its list to_tail, the tail's own into y.
  auto solve_rows = [&](int begin, int end, double* to_tail) {
    for (int j = begin; j < end; ++j) {
      auto yj = y.segment(offsets_[j], sizes_[j]);
      EntryMatrix(j, 0).transpose().triangularView<Eigen::Lower>().solveInPlace(
          yj);
      for (int e = 1; e < RowEntries(j); ++e) {
        const int i = EntryAt(j, e).block;
        double* target = to_tail != nullptr && i >= tail.begin
                             ? to_tail + (offsets_[i] - t0)
                             : y.data() + offsets_[i];
        Eigen::Map<Eigen::VectorXd>(target, sizes_[i]).noalias() -=
            EntryMatrix(j, e).transpose() * yj;
      }
    }
  };
  auto forward = [&](int p, double* to_tail) {
    const Part& part = parts_[p];
    for (int group = input_first_[p]; group < input_first_[p + 1]; ++group) {
      const Group& g = part.groups[group - input_first_[p]];
      const Eigen::VectorXd& w = w_by_group[group];
      if (w.size() == 0) continue;
      CHECK_EQ(w.size(), g.rows);
      const int m = g.rows;
      const double* d = GroupData(part, g);
      int c = 0;
      for (int k = 0; k < g.num_blocks; ++k) {
        const int b = part.group_blocks[g.blocks_at + k];
        double* out = b >= tail.begin ? to_tail + (offsets_[b] - t0)
                                      : y.data() + offsets_[b];
        for (int e = 0; e < sizes_[b]; ++e, ++c) {
          double sum = 0.0;
          for (int i = 0; i < m; ++i)
            sum += d[static_cast<size_t>(c) * m + i] * w[i];
          out[e] += sum;
        }
      }
    }
    // The tail is solved once every part's share is in.
    if (p < parts - 1) solve_rows(part.begin, part.end, to_tail);
  };
  ParallelFor(num_threads_, parts - 1, [&](int p) {
    forward(p, segments.data() + static_cast<size_t>(p) * tail_dim);
  });
  forward(parts - 1, own.data());
  if (tail_dim > 0) {
    SumOverParts(exchange_, tail_dim, segments, own, y.data() + t0);
  }
  solve_rows(tail.begin, tail.end, nullptr);
  // R x = y: the tail, then the segments.
  Eigen::VectorXd x = Eigen::VectorXd::Zero(dim());
  Substitute(tail, y, 1.0, &x);
  ParallelFor(num_threads_, parts - 1,
              [&](int s) { Substitute(parts_[s], y, 1.0, &x); });
  return x;
}

namespace {

// C (rows x cols) += sign * A (rows x inner) * op(B), column-major, op(B) = B
// (inner x cols) or B^T (B cols x inner); plain loops, for the small blocks
// of the selected inverse.
void MultiplyAdd(int rows, int cols, int inner, double sign, const double* a,
                 const double* b, bool transpose_b, double* c) {
  for (int j = 0; j < cols; ++j) {
    for (int k = 0; k < inner; ++k) {
      const double bkj =
          sign * (transpose_b ? b[static_cast<size_t>(k) * cols + j]
                              : b[static_cast<size_t>(j) * inner + k]);
      const double* ak = a + static_cast<size_t>(k) * rows;
      double* cj = c + static_cast<size_t>(j) * rows;
      for (int i = 0; i < rows; ++i) cj[i] += ak[i] * bkj;
    }
  }
}

}  // namespace

void BlockQr::SelectedInverse(Part* part,
                              std::vector<Eigen::MatrixXd>* covs) const {
  // Sigma on R's pattern: the entry of block row j for block i holds
  // Sigma_ji (size_j x size_i, column-major), where R's entry holds R_ji.
  part->sigma.resize(part->r_data.size());
  auto sigma_at = [&](int j, int e) {
    return &parts_[part_of_block_[j]].sigma[EntryAt(j, e).data_at];
  };
  auto r_at = [&](int j, int e) {
    return &parts_[part_of_block_[j]].r_data[EntryAt(j, e).data_at];
  };
  // The entry of block row k for block i (i >= k).
  auto find = [&](int k, int i) {
    for (int e = 0; e < RowEntries(k); ++e) {
      if (EntryAt(k, e).block == i) return e;
    }
    LOG(FATAL) << "selected inverse: block (" << k << ", " << i
               << ") is outside the pattern";
    return -1;
  };
  int max_size = 0;
  for (int j = part->begin; j < part->end; ++j)
    max_size = std::max(max_size, sizes_[j]);
  std::vector<double> w(static_cast<size_t>(max_size) * max_size),
      acc(static_cast<size_t>(max_size) * max_size),
      wt(static_cast<size_t>(max_size) * max_size);
  for (int j = part->end - 1; j >= part->begin; --j) {
    const int sj = sizes_[j];
    const int num_entries = RowEntries(j);
    // W = R_jj^-1, upper triangular, by back substitution column by column.
    const double* rjj = r_at(j, 0);
    std::fill(w.begin(), w.begin() + static_cast<size_t>(sj) * sj, 0.0);
    for (int c = 0; c < sj; ++c) {
      double* wc = &w[static_cast<size_t>(c) * sj];
      for (int i = c; i >= 0; --i) {
        double v = i == c ? 1.0 : 0.0;
        for (int k = i + 1; k <= c; ++k)
          v -= rjj[static_cast<size_t>(k) * sj + i] * wc[k];
        wc[i] = v / rjj[static_cast<size_t>(i) * sj + i];
      }
    }
    // Sigma_ji = -W sum_k R_jk Sigma_ki, i in N(j).
    for (int a = 1; a < num_entries; ++a) {
      const int i = EntryAt(j, a).block;
      const int si = sizes_[i];
      std::fill(acc.begin(), acc.begin() + static_cast<size_t>(sj) * si, 0.0);
      for (int b = 1; b < num_entries; ++b) {
        const int k = EntryAt(j, b).block;
        const int sk = sizes_[k];
        if (k <= i) {
          MultiplyAdd(sj, si, sk, 1.0, r_at(j, b), sigma_at(k, find(k, i)),
                      false, acc.data());
        } else {
          MultiplyAdd(sj, si, sk, 1.0, r_at(j, b), sigma_at(i, find(i, k)),
                      true, acc.data());
        }
      }
      double* sji = sigma_at(j, a);
      std::fill(sji, sji + static_cast<size_t>(sj) * si, 0.0);
      MultiplyAdd(sj, si, sj, -1.0, w.data(), acc.data(), false, sji);
    }
    // Sigma_jj = W (W^T - sum_k R_jk Sigma_jk^T), symmetrised.
    for (int c = 0; c < sj; ++c) {
      for (int i = 0; i < sj; ++i) {
        acc[static_cast<size_t>(c) * sj + i] =
            w[static_cast<size_t>(i) * sj + c];
      }
    }
    for (int b = 1; b < num_entries; ++b) {
      const int k = EntryAt(j, b).block;
      MultiplyAdd(sj, sj, sizes_[k], -1.0, r_at(j, b), sigma_at(j, b), true,
                  acc.data());
    }
    std::fill(wt.begin(), wt.begin() + static_cast<size_t>(sj) * sj, 0.0);
    MultiplyAdd(sj, sj, sj, 1.0, w.data(), acc.data(), false, wt.data());
    double* sjj = sigma_at(j, 0);
    for (int c = 0; c < sj; ++c) {
      for (int i = 0; i < sj; ++i) {
        sjj[static_cast<size_t>(c) * sj + i] =
            0.5 * (wt[static_cast<size_t>(c) * sj + i] +
                   wt[static_cast<size_t>(i) * sj + c]);
      }
    }
    (*covs)[j] = Eigen::Map<const Eigen::MatrixXd>(sjj, sj, sj);
  }
}

void BlockQr::MarginalCovariances(std::vector<Eigen::MatrixXd>* covs) const {
  CHECK(factorized_);
  covs->resize(num_blocks());
  // The tail first (every segment's Sigma needs the tail's), then the
  // segments, each on its own.
  SelectedInverse(&parts_.back(), covs);
  ParallelFor(num_threads_, num_parts() - 1,
              [&](int s) { SelectedInverse(&parts_[s], covs); });
  has_sigma_ = true;
}

void BlockQr::TailCovariances(std::vector<Eigen::MatrixXd>* covs) const {
  CHECK(factorized_);
  covs->assign(num_blocks(), Eigen::MatrixXd());
  SelectedInverse(&parts_.back(), covs);  // (as MarginalCovariances would)
}

const double* BlockQr::CovarianceBlock(int j, int i) const {
  CHECK(factorized_);
  if (!has_sigma_ || j > i) return nullptr;
  const Part& part = parts_[part_of_block_[j]];
  for (int e = 0; e < RowEntries(j); ++e) {
    if (EntryAt(j, e).block == i) return &part.sigma[EntryAt(j, e).data_at];
  }
  return nullptr;
}

}  // namespace fgs
