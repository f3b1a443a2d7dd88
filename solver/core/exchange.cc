#include "solver/core/exchange.h"

#include "glog/logging.h"

namespace fgs {

void GatherSegments(const Exchange* exchange,
                    const std::vector<std::vector<double>>& mine,
                    std::vector<std::vector<double>>* all) {
  if (exchange == nullptr || exchange->size() == 1) {
    *all = mine;
    return;
  }
  // Packed as: count, then per segment its length and values.
  std::vector<double> packed(1, static_cast<double>(mine.size()));
  for (const std::vector<double>& s : mine) {
    packed.push_back(static_cast<double>(s.size()));
    packed.insert(packed.end(), s.begin(), s.end());
  }
  std::vector<double> gathered;
  exchange->AllGather(packed, &gathered);
  all->clear();
  size_t at = 0;
  for (int r = 0; r < exchange->size(); ++r) {
    CHECK_LT(at, gathered.size());
    const size_t count = static_cast<size_t>(gathered[at++]);
    for (size_t s = 0; s < count; ++s) {
      const size_t n = static_cast<size_t>(gathered[at++]);
      all->emplace_back(gathered.begin() + at, gathered.begin() + at + n);
      at += n;
    }
  }
  CHECK_EQ(at, gathered.size());
}

void SumOverParts(const Exchange* exchange, int k,
                  const std::vector<double>& segments,
                  const std::vector<double>& tail, double* out) {
  CHECK_EQ(segments.size() % static_cast<size_t>(k), 0u);
  CHECK_EQ(tail.size(), static_cast<size_t>(k));
  for (int c = 0; c < k; ++c) out[c] = 0.0;
  if (exchange == nullptr || exchange->size() == 1) {
    for (size_t i = 0; i < segments.size(); ++i) out[i % k] += segments[i];
    for (int c = 0; c < k; ++c) out[c] += tail[c];
    return;
  }
  // Each rank sends its segment count, its tail and its segments; the
  // tail summed is rank 0's (every rank holds the same tail).
  const size_t n = segments.size() / k;
  std::vector<double> mine(1, static_cast<double>(n));
  mine.insert(mine.end(), tail.begin(), tail.end());
  mine.insert(mine.end(), segments.begin(), segments.end());
  std::vector<double> all;
  exchange->AllGather(mine, &all);
  size_t at = 0;
  for (int r = 0; r < exchange->size(); ++r) {
    CHECK_LT(at, all.size());
    const size_t count = static_cast<size_t>(all[at]);
    const size_t first = at + 1 + k;
    for (size_t i = 0; i < count * k; ++i) out[i % k] += all[first + i];
    at = first + count * k;
  }
  CHECK_EQ(at, all.size());
  for (int c = 0; c < k; ++c) out[c] += all[1 + c];
}

int FirstRankWith(const Exchange* exchange, bool mine) {
  if (exchange == nullptr || exchange->size() == 1) return mine ? 0 : -1;
  std::vector<double> all;
  exchange->AllGather({mine ? 1.0 : 0.0}, &all);
  for (size_t r = 0; r < all.size(); ++r) {
    if (all[r] != 0.0) return static_cast<int>(r);
  }
  return -1;
}

double ValueOf(const Exchange* exchange, int root, double mine) {
  if (exchange == nullptr || exchange->size() == 1) return mine;
  std::vector<double> all;
  exchange->AllGather({mine}, &all);
  return all[root];
}

std::string TextOf(const Exchange* exchange, int root,
                   const std::string& mine) {
  if (exchange == nullptr || exchange->size() == 1) return mine;
  std::vector<std::string> all;
  exchange->AllGatherText(exchange->rank() == root ? mine : std::string(),
                          &all);
  return all[root];
}

Status AgreeOnStatus(const Exchange* exchange, const Status& mine) {
  const int failed = FirstRankWith(exchange, !mine.ok());
  if (failed < 0) return Status::Ok();
  return Status::Error(TextOf(exchange, failed, mine.message()));
}

}  // namespace fgs
