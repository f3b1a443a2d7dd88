// One update of the initial-guess filter (initializer.h) with the rows at
// one state: the maximum a posteriori estimate of the prediction and the
// rows, with step control, and the rows that its linearisation cannot carry
// held back.
//
// The update is an iterated EKF (Gauss-Newton on the prediction and the
// rows) in covariance form:
//   nu = -r(s_i) - J_s (s^ - s_i),   S = J P J^T + I,   K = P J^T S^-1,
//   s_{i+1} = s^ + K_s nu,
// each iterate accepted only if it lowers the merit
//   (s - s^)^T P_ss^-1 (s - s^) / 2 + |r(s)|^2 / 2,
// else the step to it is halved (up to ten times).
//
// Starts: the prediction, and, where a row gives a position on its own
// (gnss, a range-bearing inversion) that the prediction does not expect
// (an innovation nu^T S^-1 nu above 3^2, with S = J P J^T + I whitened),
// the prediction moved there; the start that ends at the lower merit wins.
// A far-off prior then does not decide which of the measurement's basins
// the filter falls into.
//
// Held back: a row is used only if its model is linear over the update's
// posterior spread. With the posterior (s+, P+), L L^T the covariance of the
// row's inputs, the linearisation error at the sigma points s+ +- L e_j,
//   |r(s+ +- L e_j) - r(s+) -+ J L e_j|,
// must stay within one noise standard deviation; else the row is held back
// and the update redone without it. A wheel speed |v| with the direction of
// v unknown, or a range with the bearing unknown, waits until other rows
// have determined the state; the batch solve uses every row.

#ifndef FGS_SOLVER_FILTER_UPDATE_H_
#define FGS_SOLVER_FILTER_UPDATE_H_

#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "problems/factor_graph.h"
#include "solver/filter_layout.h"

namespace fgs {

class FilterUpdate {
 public:
  FilterUpdate(const FilterLayout& layout, const FactorGraph& graph);

  struct Result {
    std::vector<int> used;       // measurement entries
    std::vector<int> held_back;  // measurement entries
  };
  // Updates the prediction (s, P) with the rows (indices into
  // graph.measurements) at one state.
  void Update(const std::vector<int>& rows, Eigen::VectorXd* s,
              Eigen::MatrixXd* P, Result* result);

 private:
  // Stacks the rows' residuals and Jacobians at s; false if one fails.
  bool Linearize(const std::vector<int>& rows, const Eigen::VectorXd& s);
  double Merit(const std::vector<int>& rows, const Eigen::VectorXd& s,
               const Eigen::VectorXd& s_hat);
  // (s - s^)^T P_ss^-1 (s - s^) / 2, the merit's prior term.
  double PriorMerit(const Eigen::VectorXd& s,
                    const Eigen::VectorXd& s_hat) const;
  // The merit at s from the rows last linearised there (r_).
  double LinearizedMerit(const Eigen::VectorXd& s,
                         const Eigen::VectorXd& s_hat) const;
  // The iterated update from *s; returns its merit, and sets
  // linearized_at_result_ if r_ and J_ hold the rows at the result.
  // `linearized`: r_ and J_ hold them at *s already.
  double Iterate(const std::vector<int>& rows, const Eigen::VectorXd& s_hat,
                 const Eigen::MatrixXd& P, bool linearized, Eigen::VectorXd* s);
  // Starts other than the prediction, from rows that give a position.
  // `linearized`: r_ and J_ hold the rows at s_hat.
  std::vector<Eigen::VectorXd> PositionStarts(const std::vector<int>& rows,
                                              const Eigen::VectorXd& s_hat,
                                              const Eigen::MatrixXd& P,
                                              bool linearized);
  // Whether a row's innovation nu (whitened, with its Jacobian J at the
  // prediction) lies within 3 of its standard deviations.
  bool Expected(const Eigen::Ref<const Eigen::VectorXd>& nu,
                const Eigen::Ref<const Eigen::MatrixXd>& J,
                const Eigen::MatrixXd& P);
  // r_at_s and J: the row's whitened residual and Jacobian at s.
  bool Linear(int row, const Eigen::VectorXd& s, const Eigen::MatrixXd& P,
              const double* r_at_s, const Eigen::Ref<const Eigen::MatrixXd>& J);
  // JP_ = J P and S_ = L, the lower Cholesky factor of the innovation
  // covariance S = J P J^T + I (the rows are whitened); false if S is not
  // positive definite.
  bool FactorInnovation(const Eigen::Ref<const Eigen::MatrixXd>& J,
                        const Eigen::MatrixXd& P);
  // x = S^-1 x for `cols` columns of S_'s size, stored one after another.
  void SolveInnovation(double* x, int cols) const;
  // *d = a - b with the angle components wrapped.
  void Difference(const Eigen::VectorXd& a, const Eigen::VectorXd& b,
                  Eigen::VectorXd* d) const;
  void Wrap(Eigen::VectorXd* s) const;

  const FilterLayout& layout_;
  const FactorGraph& graph_;
  std::vector<bool> s_angle_;
  Eigen::LDLT<Eigen::MatrixXd> pss_ldlt_;
  // Stacked rows at the last Linearize.
  Eigen::VectorXd r_;
  Eigen::MatrixXd J_;
  std::vector<double> row_r_;
  Eigen::MatrixXd row_J_;
  bool linearized_at_result_ = false;
  // Scratch of Iterate and PriorMerit, kept so that an update allocates
  // nothing once the sizes have been seen.
  Eigen::VectorXd nu_, next_, step_, j_step_;
  mutable Eigen::VectorXd prior_d_, prior_solved_;
  Eigen::MatrixXd JP_, S_;  // S_: the innovation's Cholesky factor
  // Scratch of Update, Expected and Linear.
  Eigen::VectorXd s_hat_, best_;
  Eigen::MatrixXd P_hat_, IKJ_, IKJP_, P_post_;
  std::vector<int> use_, keep_, drop_, inputs_;
  std::vector<double> sub_, l_, jl_, delta_, jl_u_;
  std::vector<int> perm_;
  Eigen::VectorXd r1_, moved_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_FILTER_UPDATE_H_
