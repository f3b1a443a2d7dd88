// An independent simulator of the three "hard" families of
// tests/data/hard (see its README.md), for tests that want more cases
// than the shared ones.  It uses only the standard library and Eigen and none
// of fgs's own code, so a bug in fgs's models or simulator is not copied here.
// A case is a pure function of its seed (std::mt19937_64).
//
// Times lie on a 1 ms grid (held as integer milliseconds); the truth has every
// state column at the prior's time and at every distinct row time; rows are
// sorted by time and, at equal times, by the sensors' order in the setup.
// Every measurement is  y = (1 + k) h(x) + s + r  (k = 0 and s = 0 for a
// sensor without a scale or a bias), angles wrapped to (-pi, pi].
//
// far_start (cv, x = [p1 p2 v1 v2], 60 s):  white-noise acceleration of
//   density q = 0.5 per axis, simulated on the 1 ms grid with the exact
//   discrete F = [[I, dt I], [0, I]] and Q = q [[dt^3/3 I, dt^2/2 I],
//   [dt^2/2 I, dt I]].  Prior at t 0: mean [0 0 5 0], std [100 100 20 20]; the
//   true start is drawn from it (so typically ~100 m off), its velocity redrawn
//   until the speed is at least 4 m/s.  Sensors: gnss (gnss_position, R = I,
//   constant bias ~ N(0, 10^2)) at 1 Hz from t 1; radar (range_bearing at
//   [50, -20], R = diag(0.25, 2.5e-5), constant bias: range ~ N(0, 5^2),
//   bearing ~ N(0, 0.05^2)) at 5 Hz from t 0.2; wheel (speed |v|, R 0.0025,
//   constant bias ~ N(0, 1), constant scale ~ N(0, 0.05^2) clamped to
//   |k| <= 0.15) at 10 Hz from t 0.1.  true_values: gnss.bias, radar.bias,
//   wheel.bias, wheel.scale.
//
// outage (ct, x = [p1 p2 v phi omega], 300 s):  dp/dt = v [cos phi, sin phi],
//   dphi/dt = omega, dv/dt and domega/dt white noise of densities 0.5 and 0.01,
//   simulated on the 1 ms grid with exact Wiener increments for v and for the
//   integrated Wiener process (phi, omega), the position by the trapezoid of
//   each step; v is reflected at 3 m/s so the vehicle never stops.  Prior at
//   t 0: mean [0 0 8 0 0], std [5 5 5 1 0.1]; the true start is drawn from it,
//   its speed redrawn into [6, 12] m/s.  Sensors: gnss (std [2 2]) at 1 Hz
//   from t 1, silent for 60 s from a time drawn in [100, 180] s; gyro
//   (yaw_rate, std 0.005, random-walk bias q 1e-6 starting from N(0, 0.05^2))
//   and wheel (speed, std 0.05) at 10 Hz from t 0.1.  No true_values (the
//   only bias is a random walk), so no true.txt.
//
// plaza_like (ct setup, 300 s; the truth is not the ct model):  a car that
//   starts at rest at the origin and drives straight legs at 1.5-3 m/s joined
//   by right-angle turns (+-pi/2 at 0.3-0.4 rad/s, slowing to 1.5 m/s in the
//   turn), with about three stops of 5-20 s per 300 s.  The planner's commands
//   reach the car through first-order lags (1 s on the speed, 0.5 s on the
//   turn rate) with small random perturbations that vanish at rest; the car
//   turns back toward the centre near the edge of [-40, 50] x [-30, 50] m.
//   Prior std [1 1 3 0.2 0.5], mean = the true start plus a draw from it; the
//   train drive's prior is at t 100, the test drive's at t 5000.  Sensors:
//   wheel (distance since its previous row, std 0.005, scale ~ U(-0.03,
//   0.03)) and heading (heading_change, std 0.002, scale ~ U(-0.01, 0.01),
//   rate bias ~ U(-0.005, 0.005) rad/s: y = wrap((1 + k) dphi + s dt + r)) at
//   10 Hz from 0.1 s after the prior; beacon_0..3 (range to [-30 10],
//   [15 -25], [40 30], [-5 45], std 0.5) every 0.92 s +- 1 ms from
//   0.23 (i + 1) s after the prior, all four with one common scale ~
//   U(0.03, 0.08) and one common bias ~ U(-0.3, 0.3).  Train and test share
//   the calibration (drawn from the seed alone) and differ in trajectory and
//   noise.  true_values: wheel.scale, heading.scale, heading.bias, then
//   beacon_i.scale and beacon_i.bias.

#ifndef FGS_TESTS_HARD_FAMILIES_H_
#define FGS_TESTS_HARD_FAMILIES_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace fgs::testing {

struct HardCase {
  std::string name;        // e.g. "far_start_7", "plaza_like_3/train"
  std::string setup_yaml;  // a complete setup in the fgs YAML format
  std::string log_csv;     // header "t,sensor,y1[,y2]", then the rows
  std::string truth_csv;   // "t,x1..xn": every state column, at the prior's
                           // time and at every distinct row time
  // The simulated constant biases and scales, as in true.txt:
  // {"gnss.bias", {v1, v2}}, {"wheel.scale", {k}}, ...
  std::vector<std::pair<std::string, std::vector<double>>> true_values;
};

HardCase MakeFarStartCase(uint64_t seed);
HardCase MakeOutageCase(uint64_t seed);
// Two drives (train, test) with different trajectories sharing one sensor
// calibration (the same true scales and biases, the same beacons).
std::pair<HardCase, HardCase> MakePlazaLikeCases(uint64_t seed);

// Writes setup.yaml, log.csv, truth.csv and, when the case has true values,
// true.txt (one line per value: "NAME v1 [v2]") into dir, creating it if
// missing.  Returns false on an I/O failure.
bool WriteHardCase(const HardCase& c, const std::string& dir);

}  // namespace fgs::testing

#endif  // FGS_TESTS_HARD_FAMILIES_H_
