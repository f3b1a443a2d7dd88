// A cost whose noise covariance depends on the state (the ct motion
// factor's position covariance depends on the speed and the path). Its
// whitening is held at a reference point, the linearisation point, and the
// solver moves the reference between solves (solver/core/trust_region.h):
// a least-squares cost whitened by C(x) itself, without log det C, would let
// the estimator lower its cost by inflating C (a faster vehicle has a wider
// lateral spread), which biases speeds and scales.

#ifndef FGS_FACTORS_STATE_DEPENDENT_NOISE_H_
#define FGS_FACTORS_STATE_DEPENDENT_NOISE_H_

namespace fgs {

class StateDependentNoise {
 public:
  virtual ~StateDependentNoise() = default;
  // Holds the noise at these parameter values (one pointer per block, as
  // the cost takes them). False if it cannot be evaluated there (then the
  // previous reference stays).
  virtual bool SetNoiseReference(double const* const* parameters) = 0;
};

}  // namespace fgs

#endif  // FGS_FACTORS_STATE_DEPENDENT_NOISE_H_
