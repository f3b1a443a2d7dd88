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
  // SetNoiseReference, and residuals evaluated under the reference it
  // replaces rewritten into those under the new one, as if the cost were
  // evaluated again at the same point (the whitening is the only part of a
  // residual that the reference moves; null: none). *rewhitened is false
  // where the cost cannot (no earlier reference, say): evaluate it again
  // then.
  virtual bool MoveNoiseReference(double const* const* parameters,
                                  double* residuals, bool* rewhitened) {
    (void)residuals;
    *rewhitened = false;
    return SetNoiseReference(parameters);
  }
};

}  // namespace fgs

#endif  // FGS_FACTORS_STATE_DEPENDENT_NOISE_H_
