// The quantities of a state that sensors observe, named for the models
// that need to know: how far apart in time a row may share a state
// (problems/factor_graph.h), and what an integrated type integrates.

#ifndef FGS_FACTORS_OBSERVABLES_H_
#define FGS_FACTORS_OBSERVABLES_H_

namespace fgs {

// What a row's value follows: a position, a velocity, a heading or a turn
// rate; kOther where its error in those units is not known (a bearing's
// depends on the range).
enum class Observes { kPosition, kVelocity, kHeading, kTurnRate, kOther };

// What an integrated type integrates over its interval.
enum class Integral { kNone, kSpeed, kTurnRate };

}  // namespace fgs

#endif  // FGS_FACTORS_OBSERVABLES_H_
