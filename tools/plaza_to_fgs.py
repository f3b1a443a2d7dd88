#!/usr/bin/python3
"""Convert a Plaza-style ranging-radio data set into fgs inputs.

Usage: plaza_to_fgs.py INPUT_DIR OUTPUT_DIR [--no-heading-scale]

INPUT_DIR holds four CSV files with one header line each (the repository's
data/plaza2 is one such folder; its README.md describes the files):

  odometry.csv      t,delta_distance,delta_heading  (increments since the
                    previous row; row i covers (t[i-1], t[i]])
  ranges.csv        t,beacon_id,range
  beacons.csv       beacon_id,x,y
  ground_truth.csv  t,x,y,heading

OUTPUT_DIR (created if missing) receives, each written atomically:

  log.csv             t,sensor,y1: every odometry row as a `wheel` (distance)
                      row and a `heading` (heading_change) row, every range
                      as a `beacon_<id>` row, time-ordered
  truth.csv           t,x1,x2: the ground truth's positions only, at the
                      rows where it moves (and its first and last row), the
                      truth to calibrate with (fgs_calibrate --truths=...)
  truth_pose.csv      t,x1,x2,x4: positions and the ground truth's heading,
                      for evaluation only (see "The truth's heading" below)
  setup.yaml          ct setup whose noise values come from the study below,
                      asking fgs to estimate constant biases and scales
  setup_nominal.yaml  the same setup without any bias or scale entries

The study compares every sensor with the ground truth:

  ranges    y - |p_truth(t) - p_beacon| per beacon: mean offset, least-squares
            fit y = (1 + k) d + s, robust std (1.4826 * MAD) of what is left
  wheel     delta_distance against the truth's path length over the same
            interval: fit y = (1 + k) d, robust std of the residual, and the
            residual accumulated over blocks of several time scales T
  heading   delta_heading against the truth's wrapped heading change: fit
            y = (1 + k) dh + s dt (s is a rate), robust std of the residual;
            and the corrected heading against the truth's course (direction
            of travel, the ct heading) over blocks of several time scales
  motion    speed and turn rate from the truth, block-averaged over the
            same time scales; q = 1.5 * mean(increment^2) / T

Integrated sensors and the motion get the largest value over the scales
(conservative, so that a smoother's NEES stays honest); docs/plaza2.md
explains each choice and gives plaza2's numbers.

Physical floors. Every std, q and prior std chosen from the data is at
least a floor that a real sensor (or a real car) of its kind cannot beat: a
statistic against a ground truth that was itself computed from the sensor
(plaza2's odometry agrees with its truth to 1.7e-05 m and 2.4e-06 rad per
row) measures how the truth was made, not the sensor's noise, and a std
that small would make the smoother treat the sensor as exact. The floors
(constants below; the report and the setup's comment say
"(floor; the data gave ...)" where one decides a value):

  range std         0.05 m. A radio range is a time of flight, 0.3 m per
                    ns: 5 cm is a timing error of 0.17 ns, about what the
                    best UWB radios reach in clear line of sight (plaza2's
                    ranges show 0.56 m).
  wheel std         per row, at least 1 % of the median |delta_distance|
                    per row and at least 1 mm. Tyre radius (load, speed,
                    cornering) and slip change a car's distance by about
                    1 % from row to row; quantisation and time stamps give
                    a millimetre per row even with a fine encoder (a 1 ms
                    stamp error at plaza2's 4.8 m/s is 4.8 mm).
  heading std       per row, 1e-3 rad. A heading increment from two wheel
                    encoders (1 mm each over a track of about 1.5 m is
                    0.9e-3 rad), or from a yaw-rate gyro, whose scale
                    nonlinearity (0.1 to 0.5 % of the turn) and time stamps
                    (1 ms at the 0.9 rad/s of a sharp turn is 0.9e-3 rad)
                    count in every turn, is not better than that.
  q_speed           1.5 a^2 T with a = 1 m/s^2 and T the study's shortest
                    block: what the study's own estimator gives for a car
                    accelerating or braking steadily at 1 m/s^2, the gentle
                    end of ordinary driving (1 to 3 m/s^2). A smaller q
                    fights every start and stop.
  q_turn_rate       1.5 alpha^2 T with alpha = 0.5 rad/s^2: entering a
                    right-angle turn at low speed takes the turn rate from
                    0 to about 0.8 rad/s in 1.5 s.
  prior std         position at least the range floor (it is one range's
                    std); heading at least 0.01 rad (the truth's body
                    heading and the direction of travel differ by side slip
                    and mounting, rarely less than half a degree); speed at
                    least 1 m/s and turn rate at least 0.2 rad/s (neither
                    is in the truth: the prior must not claim to know them
                    better than a car rolling off at walking pace on its
                    tightest turn, about 5 m radius).
  calibration       scale prior_std at least 0.01 (a prior tighter than 1 %
  prior_std         would claim a calibration before calibrating); range
                    bias at least the (floored) range std; heading bias (a
                    rate) at least the heading floor per median odometry
                    step.

The truth's heading. Plaza2's ground truth heading is the vehicle's body
heading; the ct state's heading x4 is the direction of travel. They differ
by side slip and mounting (rms 0.036 rad on plaza2's moving steps), and a
calibration that holds the state to the truth heading forces a sideways
step into every ct motion factor, which the least-squares optimum absorbs
by faking a wheel scale (docs/plaza2.md). So truth.csv, the truth to
calibrate with, has the positions only; truth_pose.csv adds the truth's
heading, for evaluation (a heading error against it includes the slip).
Held positions in turn fix the ct heading to the direction of each truth
step, which is only meaningful while the vehicle moves: at rest plaza2's
truth creeps sideways (about 7 mm/s in its first 21 s) in directions that
are noise. truth.csv therefore has the rows whose two neighbouring truth
steps are both faster than MOVING_FRACTION of the largest step speed
(plaza2: 0.96 m/s, 3770 of 4091 rows), plus the first and the last row,
which fgs_calibrate needs for the truth to cover the log.

Malformed or inconsistent input gives a one-line `file:line: what` error on
stderr and exit status 1; nothing is written in that case.
"""

import argparse
import math
import os
import re
import sys
import tempfile
import textwrap

import numpy as np

# Robust std of a Gaussian sample from its median absolute deviation.
MAD_TO_STD = 1.4826
# A range residual beyond this many robust stds counts as an outlier. A
# Gaussian puts a sample there with probability 5.7e-7, so even one of them
# in a log of thousands of rows says the noise is not Gaussian.
OUTLIER_SIGMAS = 5.0
# Huber scale (in whitened units) written when the ranges show outliers.
HUBER_SCALE = 3.0
# Fewest range rows inside the truth's span for a per-beacon fit.
MIN_RANGES_PER_BEACON = 10
# Fewest pairs of moving blocks (or moving steps) for a heading statistic.
MIN_BLOCK_PAIRS = 10
# Physical floors (reasons in the module docstring and docs/plaza2.md): no
# chosen value goes below these, whatever the data give.
# Range std (m).
RANGE_STD_FLOOR = 0.05
# Wheel distance std per row: this fraction of the median |delta_distance|
# per row, and at least WHEEL_STD_FLOOR_MIN (m).
WHEEL_STD_FLOOR_FRACTION = 0.01
WHEEL_STD_FLOOR_MIN = 1e-3
# Heading change std per row (rad).
HEADING_STD_FLOOR = 1e-3
# Accelerations a car needs: q_speed >= 1.5 a^2 T and q_turn_rate >=
# 1.5 alpha^2 T at the study's shortest block T.
ACCELERATION_FLOOR = 1.0       # m/s^2
TURN_ACCELERATION_FLOOR = 0.5  # rad/s^2
# Prior on the first state: heading (rad), speed (m/s), turn rate (rad/s);
# the position's floor is RANGE_STD_FLOOR.
PRIOR_HEADING_STD_FLOOR = 0.01
PRIOR_SPEED_STD_FLOOR = 1.0
PRIOR_TURN_RATE_STD_FLOOR = 0.2
# Smallest prior std given to a scale error k (1 %): a calibration prior
# should be loose even when the fitted value is near zero.
MIN_SCALE_PRIOR_STD = 0.01
# Block time scales of the study: the shortest is this many median truth
# steps, then doubling, SCALE_COUNT of them while at least SCALE_MIN_BLOCKS
# blocks fit in the log (plaza2: 0.1 to 6.4 s).
SCALE_FIRST_STEPS = 1
SCALE_COUNT = 7
SCALE_MIN_BLOCKS = 20
# A truth step counts as moving (for the heading-versus-course check) above
# this fraction of the largest speed.
MOVING_FRACTION = 0.2
# Blocks turning more than this (rad) are left out of the heading-versus-
# course statistic: their chord no longer points along their mean course.
MAX_BLOCK_TURN = 0.5
# Heading prior std used when the truth never moves enough to compare its
# heading with its course.
FALLBACK_HEADING_STD = 0.1

ODOMETRY_HEADER = ["t", "delta_distance", "delta_heading"]
RANGES_HEADER = ["t", "beacon_id", "range"]
BEACONS_HEADER = ["beacon_id", "x", "y"]
TRUTH_HEADER = ["t", "x", "y", "heading"]


class InputError(Exception):
    """Bad input; the message is the whole one-line report."""


# ---------------------------------------------------------------------------
# Reading and checking the input files
# ---------------------------------------------------------------------------

def read_csv(path, header):
    """Read a CSV file with the given header.

    Returns a list of (line_number, fields) for the data rows, fields being
    stripped strings, exactly len(header) of them. Blank lines are skipped.
    """
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            # Split on \n only, so that line numbers are an editor's.
            lines = [line.rstrip("\r") for line in f.read().split("\n")]
    except FileNotFoundError:
        raise InputError(f"{path}: file not found")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read: {e}")
    rows = []
    seen_header = False
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        fields = [field.strip() for field in line.split(",")]
        if not seen_header:
            if fields != header:
                raise InputError(
                    f"{path}:{number}: expected header "
                    f"'{','.join(header)}', got '{line.strip()}'")
            seen_header = True
            continue
        if len(fields) != len(header):
            raise InputError(f"{path}:{number}: expected {len(header)} "
                             f"values, got {len(fields)}")
        rows.append((number, fields))
    if not seen_header:
        raise InputError(f"{path}:1: empty file, expected header "
                         f"'{','.join(header)}'")
    if not rows:
        raise InputError(f"{path}: no data rows")
    return rows


def parse_float(path, number, column, text):
    """A finite float from a CSV field, or an InputError naming the spot."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value):
        raise InputError(f"{path}:{number}: column '{column}': "
                         f"'{text}' is not a finite number")
    return value


def parse_beacon_id(path, number, text):
    """Normalise a beacon id so that '5', '05' and '5.0' name one beacon.

    Ids become part of a sensor name (beacon_<id>), so they are limited to
    letters, digits, '_' and '-'.
    """
    try:
        value = float(text)
        if math.isfinite(value) and value == int(value):
            return str(int(value))
    except ValueError:
        pass
    if not re.fullmatch(r"[A-Za-z0-9_-]+", text):
        raise InputError(f"{path}:{number}: column 'beacon_id': '{text}' is "
                         "not a valid id (letters, digits, '_', '-')")
    return text


def read_numeric(path, header):
    """Read an all-numeric CSV: (line numbers, array of shape (n, cols))."""
    rows = read_csv(path, header)
    numbers = [number for number, _ in rows]
    values = [[parse_float(path, number, column, text)
               for column, text in zip(header, fields)]
              for number, fields in rows]
    return numbers, np.array(values, dtype=float)


def check_increasing(path, numbers, t):
    """Times must increase strictly (intervals and interpolation need it)."""
    for i in range(1, len(t)):
        if not t[i] > t[i - 1]:
            raise InputError(f"{path}:{numbers[i]}: t = {t[i]!r} does not "
                             f"increase (previous row t = {t[i - 1]!r})")


def load_folder(input_dir):
    """Read and check the four files; returns a dict of arrays."""
    def path(name):
        return os.path.join(input_dir, name)

    if not os.path.isdir(input_dir):
        raise InputError(f"{input_dir}: not a directory")

    # Beacons: unique ids, insertion order kept for the setup.
    beacons_path = path("beacons.csv")
    beacons = {}
    for number, fields in read_csv(beacons_path, BEACONS_HEADER):
        bid = parse_beacon_id(beacons_path, number, fields[0])
        if bid in beacons:
            raise InputError(f"{beacons_path}:{number}: duplicate beacon id "
                             f"'{fields[0]}'")
        beacons[bid] = (parse_float(beacons_path, number, "x", fields[1]),
                        parse_float(beacons_path, number, "y", fields[2]))

    # Ground truth: strictly increasing times, at least two rows.
    truth_path = path("ground_truth.csv")
    numbers, truth = read_numeric(truth_path, TRUTH_HEADER)
    check_increasing(truth_path, numbers, truth[:, 0])
    if len(truth) < 2:
        raise InputError(f"{truth_path}: need at least 2 rows, got "
                         f"{len(truth)}")

    # Odometry: strictly increasing times (each row is an interval).
    odometry_path = path("odometry.csv")
    numbers, odometry = read_numeric(odometry_path, ODOMETRY_HEADER)
    check_increasing(odometry_path, numbers, odometry[:, 0])

    # Ranges: known beacons, non-negative ranges, any time order.
    ranges_path = path("ranges.csv")
    range_t, range_id, range_y = [], [], []
    for number, fields in read_csv(ranges_path, RANGES_HEADER):
        t = parse_float(ranges_path, number, "t", fields[0])
        bid = parse_beacon_id(ranges_path, number, fields[1])
        if bid not in beacons:
            raise InputError(f"{ranges_path}:{number}: unknown beacon id "
                             f"'{fields[1]}' (not in beacons.csv)")
        y = parse_float(ranges_path, number, "range", fields[2])
        if y < 0:
            raise InputError(f"{ranges_path}:{number}: column 'range': "
                             f"negative range {fields[2]}")
        range_t.append(t)
        range_id.append(bid)
        range_y.append(y)
    # Stable sort by time: rows with equal times keep their file order.
    order = sorted(range(len(range_t)), key=lambda i: range_t[i])

    return {
        "beacons": beacons,
        "truth": truth,
        "odometry": odometry,
        "range_t": np.array([range_t[i] for i in order]),
        "range_id": [range_id[i] for i in order],
        "range_y": np.array([range_y[i] for i in order]),
    }


# ---------------------------------------------------------------------------
# Small numerical helpers
# ---------------------------------------------------------------------------

def wrap(angle):
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle), 2.0 * np.pi)


def robust_std(residual):
    """1.4826 * median absolute deviation from the median."""
    r = np.asarray(residual, dtype=float)
    return MAD_TO_STD * float(np.median(np.abs(r - np.median(r))))


class Truth:
    """Piecewise-linear ground truth, queried at arbitrary times.

    Path length and heading are kept cumulatively (heading unwrapped), so a
    difference between two times is the distance travelled and the heading
    turned between them, also across several truth rows.
    """

    def __init__(self, rows):
        self.t = rows[:, 0]
        self.x = rows[:, 1]
        self.y = rows[:, 2]
        self.heading = rows[:, 3]
        step = np.hypot(np.diff(self.x), np.diff(self.y))
        self.path = np.concatenate(([0.0], np.cumsum(step)))
        self.turned = np.concatenate(
            ([0.0], np.cumsum(wrap(np.diff(self.heading)))))

    def covers(self, t):
        """Mask of times inside the truth's span."""
        return (t >= self.t[0]) & (t <= self.t[-1])

    def position(self, t):
        return np.interp(t, self.t, self.x), np.interp(t, self.t, self.y)

    def path_length(self, t):
        return np.interp(t, self.t, self.path)

    def heading_turned(self, t):
        return np.interp(t, self.t, self.turned)


# ---------------------------------------------------------------------------
# The study: each sensor against the ground truth
# ---------------------------------------------------------------------------

def robust_line_fit(design, y, iterations=5):
    """Least squares that ignores residuals beyond OUTLIER_SIGMAS.

    Plain least squares first, then refits on the rows within
    OUTLIER_SIGMAS robust stds of the median residual, a few times, so
    that gross outliers do not move the fitted scale and offset.
    """
    if np.linalg.matrix_rank(design) < design.shape[1]:
        # All distances equal (e.g. the vehicle never moves): offset only.
        return np.array([1.0, float(np.mean(y - design[:, 0]))])
    keep = np.ones(len(y), dtype=bool)
    for _ in range(iterations):
        coef, *_ = np.linalg.lstsq(design[keep], y[keep], rcond=None)
        residual = y - design @ coef
        sigma = robust_std(residual[keep])
        if sigma == 0:
            break
        new_keep = (np.abs(residual - np.median(residual[keep]))
                    <= OUTLIER_SIGMAS * sigma)
        if np.sum(new_keep) < design.shape[1] or np.all(new_keep == keep):
            break
        keep = new_keep
    return coef


def study_ranges(data, truth):
    """Per-beacon range statistics and the pooled robust std.

    Each beacon's scale and offset come from a least-squares fit that
    leaves out gross outliers (robust_line_fit); the residual statistics
    cover all rows.
    """
    px, py = truth.position(data["range_t"])
    inside = truth.covers(data["range_t"])
    ids = np.array(data["range_id"], dtype=object)
    per_beacon = {}
    residuals = []
    for bid, (bx, by) in data["beacons"].items():
        mask = (ids == bid) & inside
        n_total = int(np.sum(ids == bid))
        if n_total == 0:
            continue
        stats = {"n_total": n_total, "n": int(np.sum(mask))}
        per_beacon[bid] = stats
        if stats["n"] < MIN_RANGES_PER_BEACON:
            continue
        d = np.hypot(px[mask] - bx, py[mask] - by)
        y = data["range_y"][mask]
        design = np.column_stack((d, np.ones_like(d)))
        gain, offset = robust_line_fit(design, y)
        residual = y - design @ np.array([gain, offset])
        stats.update(mean_offset=float(np.mean(y - d)), k=float(gain - 1.0),
                     s=float(offset), std=float(np.std(residual)),
                     robust_std=robust_std(residual), residual=residual)
        residuals.append(residual)
    if not residuals:
        raise InputError(
            f"{os.path.join(data['dir'], 'ranges.csv')}: no beacon has "
            f"{MIN_RANGES_PER_BEACON} ranges inside the ground truth's time "
            "span; cannot estimate the range noise")
    pooled = np.concatenate(residuals)
    pooled_std = robust_std(pooled)
    sigma = pooled_std or float(np.std(pooled))
    for stats in per_beacon.values():
        if "residual" in stats:
            residual = stats.pop("residual") - np.median(pooled)
            z = residual / sigma if sigma > 0 else np.zeros_like(residual)
            stats["max_z"] = float(np.max(np.abs(z)))
            stats["outliers"] = int(np.sum(np.abs(z) > OUTLIER_SIGMAS))
    outliers = sum(s.get("outliers", 0) for s in per_beacon.values())
    return {"beacons": per_beacon, "robust_std": pooled_std,
            "std": float(np.std(pooled)), "n": len(pooled),
            "outliers": outliers, "has_outliers": outliers > 0}


def time_scales(truth, truth_path):
    """Block lengths T (s) for the multi-scale statistics.

    The shortest is SCALE_FIRST_STEPS median truth steps, then
    doubling, while at least SCALE_MIN_BLOCKS blocks fit in the truth.
    """
    median_dt = float(np.median(np.diff(truth.t)))
    span = truth.t[-1] - truth.t[0]
    scales = []
    for j in range(SCALE_COUNT):
        T = SCALE_FIRST_STEPS * median_dt * 2 ** j
        if span // T < SCALE_MIN_BLOCKS:
            break
        scales.append(T)
    if not scales:
        raise InputError(
            f"{truth_path}: too short for the noise study (need "
            f"{SCALE_MIN_BLOCKS} blocks of {SCALE_FIRST_STEPS} "
            "truth steps)")
    return scales


def block_grid(truth, T):
    """Block boundaries t0, t0 + T, ... inside the truth's span."""
    return truth.t[0] + T * np.arange(int((truth.t[-1] - truth.t[0]) // T)
                                      + 1)


class Odometry:
    """Odometry rows as intervals, and their running sums.

    Row i covers (t[i-1], t[i]]; row 0 starts at the last truth time before
    it (for plaza2 the truth's first row, as its README says) if that is
    about one odometry step earlier (0.5 to 1.5 median steps), otherwise
    its start is unknown and it is left out of the study. Rows whose
    interval is not inside the truth's span are left out of the per-row
    statistics.
    """

    def __init__(self, rows, truth):
        self.end = rows[:, 0]
        self.distance = rows[:, 1]
        self.turn = rows[:, 2]
        self.start = np.empty_like(self.end)
        self.start[1:] = self.end[:-1]
        self.start[0] = np.nan
        before = truth.t[truth.t < self.end[0]]
        if len(before):
            gap = self.end[0] - before[-1]
            step = (np.median(np.diff(self.end)) if len(self.end) > 1
                    else gap)
            if 0.5 * step <= gap <= 1.5 * step:
                self.start[0] = before[-1]
        self.usable = (np.isfinite(self.start) & truth.covers(self.start)
                       & truth.covers(self.end))
        self.dt = self.end - self.start
        finite = self.dt[np.isfinite(self.dt)]
        self.median_dt = float(np.median(finite)) if len(finite) else np.nan

    def running_sum(self, values):
        """Knot times and the running sum of `values` at them.

        Interpolated linearly, this is the sum over any time span covered
        by the rows (assuming each increment is spread evenly over its row).
        """
        if np.isfinite(self.start[0]):
            return (np.concatenate(([self.start[0]], self.end)),
                    np.concatenate(([0.0], np.cumsum(values))))
        return self.end, np.concatenate(([0.0], np.cumsum(values[1:])))


def study_wheel(data, truth, odometry, scales):
    """delta_distance against the truth's path length: y = (1 + k) d.

    Per row: the scale fit and the robust std of the residual. Per block of
    length T: the residual summed over the block, turned into the per-row
    std a white-noise model needs to explain it, rms / sqrt(T / dt).
    """
    usable = odometry.usable
    if np.sum(usable) < 2:
        raise InputError(f"{os.path.join(data['dir'], 'odometry.csv')}: "
                         "fewer than 2 rows inside the ground truth's span")
    d = (truth.path_length(odometry.end[usable])
         - truth.path_length(odometry.start[usable]))
    y = odometry.distance[usable]
    denominator = float(np.dot(d, d))
    gain = float(np.dot(d, y)) / denominator if denominator > 0 else 1.0
    residual = y - gain * d
    knots, wheel_sum = odometry.running_sum(odometry.distance)
    per_scale = []
    for T in scales:
        grid = block_grid(truth, T)
        grid = grid[(grid >= knots[0]) & (grid <= knots[-1])]
        if len(grid) < SCALE_MIN_BLOCKS:
            continue
        block = np.diff(np.interp(grid, knots, wheel_sum)
                        - gain * truth.path_length(grid))
        per_scale.append((T, float(np.sqrt(np.mean(block ** 2)
                                           * odometry.median_dt / T))))
    return {"n": int(np.sum(usable)), "k": gain - 1.0,
            "mean_residual": float(np.mean(y - d)),
            "std": float(np.std(residual)), "robust_std": robust_std(residual),
            "per_scale": per_scale}


def study_heading(data, truth, odometry, scales, heading_scale):
    """delta_heading against the truth's heading and its course.

    Per row, against the wrapped truth heading change dh: the fit
    y = (1 + k) dh + s dt (s a rate) and the bias-only fit (k = 0), with
    the robust std of their residuals.

    Per block of length T, against the course (direction of the truth's
    displacement over the block), which is what the ct heading is: the
    change of course between consecutive moving blocks (each turning less
    than MAX_BLOCK_TURN) minus the change of the block-mean corrected
    odometry heading. A white-noise heading_change model with per-row std
    sigma gives these differences the variance (2/3) sigma^2 T / dt, so
    sigma = sqrt(1.5 * mean(diff^2) * dt / T).
    """
    usable = odometry.usable
    dh = wrap(truth.heading_turned(odometry.end[usable])
              - truth.heading_turned(odometry.start[usable]))
    dt = odometry.dt[usable]
    y = odometry.turn[usable]
    design = np.column_stack((dh, dt))
    bias_only_rate = float(np.dot(y - dh, dt) / np.dot(dt, dt))
    if np.linalg.matrix_rank(design) < 2:
        gain, rate = 1.0, bias_only_rate  # e.g. never turns: no scale fit
    else:
        (gain, rate), *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = wrap(y - gain * dh - rate * dt)
    bias_only_residual = wrap(y - dh - bias_only_rate * dt)
    result = {"n": int(np.sum(usable)), "k": float(gain - 1.0),
              "s": float(rate), "std": float(np.std(residual)),
              "robust_std": robust_std(residual),
              "bias_only_s": bias_only_rate,
              "bias_only_robust_std": robust_std(bias_only_residual)}

    # Odometry heading corrected with the fit the setup will estimate.
    if not heading_scale:
        gain, rate = 1.0, bias_only_rate
    knots, turn_sum = odometry.running_sum(odometry.turn)
    corrected = (turn_sum - rate * (knots - knots[0])) / gain
    per_scale = []
    for T in scales:
        grid = block_grid(truth, T)
        grid = grid[(grid >= knots[0]) & (grid <= knots[-1])]
        if len(grid) < 3:
            continue
        course, usable = block_courses(truth, grid)
        # Block means of the corrected heading, from a fine sub-grid.
        m = max(5, int(round(T / odometry.median_dt)))
        sub = grid[:-1, None] + (np.arange(m) + 0.5)[None, :] * (T / m)
        mean_heading = np.interp(sub, knots, corrected).mean(axis=1)
        pair = usable[1:] & usable[:-1]
        if np.sum(pair) < MIN_BLOCK_PAIRS:
            continue
        diff = wrap(np.diff(course) - np.diff(mean_heading))[pair]
        per_scale.append((T, float(np.sqrt(1.5 * np.mean(diff ** 2)
                                           * odometry.median_dt / T))))
    result["per_scale"] = per_scale
    return result


def block_courses(truth, grid):
    """Course of each block (direction of the truth's displacement over it)
    and which blocks are fit to use it: moving (above MOVING_FRACTION of
    the largest block speed) and turning less than MAX_BLOCK_TURN, so that
    the chord's direction is the block's mean course."""
    T = grid[1] - grid[0]
    px, py = truth.position(grid)
    course = np.arctan2(np.diff(py), np.diff(px))
    speed = np.hypot(np.diff(px), np.diff(py)) / T
    turned = np.abs(np.diff(truth.heading_turned(grid)))
    usable = ((speed > MOVING_FRACTION * np.max(speed))
              & (turned < MAX_BLOCK_TURN))
    return course, usable


def study_motion(truth, scales):
    """Process noise of the ct model from the truth's speed and turn rate.

    The ct model drives speed and turn rate with white noise of intensity
    q, and its heading is the direction of travel. Over blocks of length T:

    - speed, the truth's path length over a block / T, a Wiener process:
      consecutive block means differ with variance (2/3) q T, so
      q_speed = 1.5 * mean(diff^2) / T;
    - heading, the block's course: the integral of the turn rate, so an
      integrated Wiener process, whose block means have second differences
      of variance (11/20) q T^3, so q_turn_rate = mean(diff2^2) / (0.55 T^3).
      The same from the truth's heading column (turn rate = heading turned
      / T, first differences as for the speed) is reported too.

    Short blocks see the truth's own jitter, long ones whole manoeuvres;
    the setup takes the largest value over all scales (and, for the turn
    rate, over course and heading), the conservative end.
    """
    per_scale = []
    for T in scales:
        grid = block_grid(truth, T)
        speed = np.diff(truth.path_length(grid)) / T
        turn_rate = np.diff(truth.heading_turned(grid)) / T
        course, usable = block_courses(truth, grid)
        diff2 = wrap(np.diff(wrap(np.diff(course))))
        triple = usable[2:] & usable[1:-1] & usable[:-2]
        q_course = (float(np.mean(diff2[triple] ** 2)) / (0.55 * T ** 3)
                    if np.sum(triple) >= MIN_BLOCK_PAIRS else None)
        per_scale.append({
            "T": T,
            "q_speed": 1.5 * float(np.mean(np.diff(speed) ** 2)) / T,
            "q_turn_heading": 1.5 * float(np.mean(np.diff(turn_rate) ** 2))
            / T,
            "q_turn_course": q_course,
            "max_speed": float(np.max(np.abs(speed))),
            "max_turn_rate": float(np.max(np.abs(turn_rate)))})
    return {"per_scale": per_scale,
            "q_speed": max(s["q_speed"] for s in per_scale),
            "q_turn_rate": max(max(s["q_turn_heading"],
                                   s["q_turn_course"] or 0.0)
                               for s in per_scale),
            # Speed and turn rate (from the heading) at the finest scale,
            # for their prior.
            "max_speed": per_scale[0]["max_speed"],
            "max_turn_rate": per_scale[0]["max_turn_rate"]}


def study_truth_heading(truth):
    """How well the truth heading matches the truth's direction of travel.

    Course over ground minus heading on moving truth steps: robust std, rms
    and circular mean. The ct heading is the direction of travel, so this
    says how well the truth's first heading pins it.
    """
    dx, dy = np.diff(truth.x), np.diff(truth.y)
    speed = np.hypot(dx, dy) / np.diff(truth.t)
    moving = speed > MOVING_FRACTION * np.max(speed)
    if np.sum(moving) < MIN_BLOCK_PAIRS:
        return {"n": int(np.sum(moving)), "rms": None}
    mid = truth.heading[:-1] + 0.5 * wrap(np.diff(truth.heading))
    error = wrap(np.arctan2(dy, dx) - mid)[moving]
    return {"n": int(np.sum(moving)), "robust_std": robust_std(error),
            "rms": float(np.sqrt(np.mean(error ** 2))),
            "mean": float(np.angle(np.mean(np.exp(1j * error))))}


def study(data, heading_scale):
    """All statistics of the data set."""
    truth = Truth(data["truth"])
    scales = time_scales(truth,
                         os.path.join(data["dir"], "ground_truth.csv"))
    odometry = Odometry(data["odometry"], truth)
    return {"truth": truth,
            "truth_rows": data["truth"],
            "scales": scales,
            "ranges": study_ranges(data, truth),
            "wheel": study_wheel(data, truth, odometry, scales),
            "heading": study_heading(data, truth, odometry, scales,
                                     heading_scale),
            "motion": study_motion(truth, scales),
            "truth_heading": study_truth_heading(truth),
            "odometry_median_dt": odometry.median_dt}


# ---------------------------------------------------------------------------
# Choosing the setup's numbers
# ---------------------------------------------------------------------------

def floored(c, name, data_value, floor, what):
    """c[name] = max(data_value, floor); records the floor and the data's
    value in c["floor"] and c["data"], for the report and the setup's
    comment. data_value must be a number (0 is allowed: the floor then
    decides)."""
    if not math.isfinite(data_value):
        raise InputError(f"{what}: the noise study gave {data_value}; "
                         "cannot choose a noise value")
    c["floor"][name] = floor
    c["data"][name] = data_value
    c[name] = max(data_value, floor)


def floor_note(c, name, digits=3):
    """'(floor; the data gave X)' if the floor decided c[name], else ''."""
    if name in c["floor"] and c["floor"][name] > c["data"][name]:
        return f" (floor; the data gave {c['data'][name]:.{digits}g})"
    return ""


def choose(data, stats, heading_scale):
    """Noise, prior and calibration-prior values (reasons in the comments).

    Integrated sensors (wheel, heading) get the largest per-row std over
    one row and all block scales, so that their accumulated error is
    covered too; the heading's block statistic is against the course,
    which is what the ct heading is. Every value is then held at least at
    its physical floor (module docstring).
    """
    ranges, wheel = stats["ranges"], stats["wheel"]
    heading, motion = stats["heading"], stats["motion"]
    fitted = [b for b in ranges["beacons"].values() if "k" in b]
    ranges_path = os.path.join(data["dir"], "ranges.csv")
    odometry_path = os.path.join(data["dir"], "odometry.csv")
    truth_path = os.path.join(data["dir"], "ground_truth.csv")
    heading_row_std = (heading["robust_std"] if heading_scale
                       else heading["bias_only_robust_std"])
    dt = stats["odometry_median_dt"]
    c = {"floor": {}, "data": {}}
    floored(c, "range_std", ranges["robust_std"] or ranges["std"],
            RANGE_STD_FLOOR, ranges_path)
    c["wheel_median_distance"] = float(
        np.median(np.abs(data["odometry"][:, 1])))
    floored(c, "wheel_std",
            max([wheel["robust_std"] or wheel["std"]]
                + [sigma for _, sigma in wheel["per_scale"]]),
            max(WHEEL_STD_FLOOR_FRACTION * c["wheel_median_distance"],
                WHEEL_STD_FLOOR_MIN), odometry_path)
    floored(c, "heading_std",
            max([heading_row_std or heading["std"]]
                + [sigma for _, sigma in heading["per_scale"]]),
            HEADING_STD_FLOOR, odometry_path)
    T = stats["scales"][0]
    floored(c, "q_speed", motion["q_speed"],
            1.5 * ACCELERATION_FLOOR ** 2 * T, truth_path)
    floored(c, "q_turn_rate", motion["q_turn_rate"],
            1.5 * TURN_ACCELERATION_FLOOR ** 2 * T, truth_path)
    # Calibration priors: loose, twice the largest value found (a range
    # bias also covers the raw mean offset a bias-only model would have to
    # take), never tighter than the noise (range bias, with its floor), one
    # row's noise per row (heading bias, a rate; with the heading floor) or
    # 1 % (scales).
    floored(c, "range_bias_prior",
            max([2 * abs(b["s"]) for b in fitted]
                + [abs(b["mean_offset"]) for b in fitted] + [0.0]),
            c["range_std"], ranges_path)
    floored(c, "range_scale_prior",
            max([2 * abs(b["k"]) for b in fitted] + [0.0]),
            MIN_SCALE_PRIOR_STD, ranges_path)
    floored(c, "wheel_scale_prior", 2 * abs(wheel["k"]),
            MIN_SCALE_PRIOR_STD, odometry_path)
    floored(c, "heading_bias_prior",
            max(heading_row_std / dt, 2 * abs(heading["s"]),
                2 * abs(heading["bias_only_s"])),
            HEADING_STD_FLOOR / dt, odometry_path)
    floored(c, "heading_scale_prior", 2 * abs(heading["k"]),
            MIN_SCALE_PRIOR_STD, odometry_path)
    # Prior on the first state: position as good as one range (the ranges
    # then settle the absolute position), heading as good as the truth's
    # heading matches its course (rms), speed and turn rate (mean 0, not in
    # the truth) as wide as the largest values the truth shows; each at
    # least its floor.
    floored(c, "prior_position_std", c["data"]["range_std"],
            RANGE_STD_FLOOR, ranges_path)
    rms = stats["truth_heading"]["rms"]
    floored(c, "prior_heading_std", rms if rms else FALLBACK_HEADING_STD,
            PRIOR_HEADING_STD_FLOOR, truth_path)
    floored(c, "prior_speed_std", motion["max_speed"],
            PRIOR_SPEED_STD_FLOOR, truth_path)
    floored(c, "prior_turn_rate_std", motion["max_turn_rate"],
            PRIOR_TURN_RATE_STD_FLOOR, truth_path)
    return c


# ---------------------------------------------------------------------------
# Writing the outputs
# ---------------------------------------------------------------------------

def yaml_float(x, digits=None):
    """A float YAML reads as a float (also YAML 1.1: mantissa with a dot).

    Full precision (repr) by default; `digits` significant digits for the
    noise values, which are statistics and read better short.
    """
    text = repr(float(x)) if digits is None else f"{x:.{digits}g}"
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + e + exponent


def yaml_list(values, digits=None):
    return "[" + ", ".join(yaml_float(v, digits) for v in values) + "]"


def render_log(data, t0):
    """log.csv text and the number of rows dropped as before t0."""
    rows = []
    dropped = 0
    # An odometry row at or before t0 covers an interval before the prior.
    for t, d, h in data["odometry"]:
        if t <= t0:
            dropped += 2
            continue
        rows.append((t, f"{t!r},wheel,{d!r}"))
        rows.append((t, f"{t!r},heading,{h!r}"))
    for t, bid, y in zip(data["range_t"], data["range_id"], data["range_y"]):
        if t < t0:
            dropped += 1
            continue
        rows.append((float(t), f"{float(t)!r},beacon_{bid},{float(y)!r}"))
    rows.sort(key=lambda row: row[0])  # stable: odometry first at equal t
    text = "t,sensor,y1\n" + "".join(line + "\n" for _, line in rows)
    return text, dropped


def calibration_truth_rows(truth_rows):
    """Which truth rows go into truth.csv, and the speed threshold.

    A row is kept when both truth steps next to it are moving (faster than
    MOVING_FRACTION of the largest step speed), and the first and last rows
    always (fgs_calibrate wants the truth to cover the log). Held positions
    fix the ct heading to the direction of each step; at rest that
    direction is noise (plaza2's truth creeps sideways at about 7 mm/s
    during its 21 s standstill), so resting rows are left out and the
    heading there is the odometry's.
    """
    t, x, y = truth_rows[:, 0], truth_rows[:, 1], truth_rows[:, 2]
    speed = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    threshold = MOVING_FRACTION * float(np.max(speed))
    moving = speed > threshold
    keep = np.zeros(len(t), dtype=bool)
    keep[1:-1] = moving[:-1] & moving[1:]
    keep[0] = keep[-1] = True
    return keep, threshold


def render_truth(data):
    """truth.csv: positions only, at the moving rows, the truth to
    calibrate with (the truth's heading is the body's, not the ct heading;
    module docstring)."""
    keep, _ = calibration_truth_rows(data["truth"])
    lines = ["t,x1,x2"]
    lines += [f"{t!r},{x!r},{y!r}"
              for (t, x, y, _), k in zip(data["truth"], keep) if k]
    return "\n".join(lines) + "\n"


def render_truth_pose(data):
    """truth_pose.csv: positions and the truth's heading, for evaluation."""
    lines = ["t,x1,x2,x4"]
    lines += [f"{t!r},{x!r},{y!r},{h!r}" for t, x, y, h in data["truth"]]
    return "\n".join(lines) + "\n"


def source_name(directory):
    """The input folder as the setup's comment names it: relative to the
    repository when inside it (data/plaza2), else as given, so that no
    machine's absolute path is written for the repository's own data."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.abspath(directory)
    if os.path.commonpath([root, path]) == root:
        return os.path.relpath(path, root)
    return directory


def scale_list(per_scale):
    """'T1s: v1, T2s: v2' for comments and the report."""
    return ", ".join(f"{T:.2g}s: {v:.3g}" for T, v in per_scale)


def render_setup(data, stats, c, calibrated, heading_scale):
    """setup.yaml (calibrated=True) or setup_nominal.yaml text."""
    ranges, wheel, heading = stats["ranges"], stats["wheel"], stats["heading"]
    motion = stats["motion"]
    g = 4  # significant digits of the noise values
    source = source_name(data["dir"]).replace("\n", " ")
    head_fit = (f"(1+k) dh + s dt, k = {heading['k']:.3g}, s = "
                f"{heading['s']:.3g} rad/s" if heading_scale else
                f"dh + s dt, s = {heading['bias_only_s']:.3g} rad/s")
    head_row = (heading["robust_std"] if heading_scale
                else heading["bias_only_robust_std"])
    scales = ", ".join(f"{s['T']:.2g}" for s in motion["per_scale"])
    loss = (f"huber loss, scale {HUBER_SCALE:g}" if ranges["has_outliers"]
            else "no outliers, no robust loss")
    # One paragraph per entry, wrapped below.
    comment = [
        f"fgs setup generated by tools/plaza_to_fgs.py from {source}; "
        + ("calibrated: constant biases and scales to be estimated."
           if calibrated else "nominal: no bias or scale models."),
        "Every noise value is computed from the data against the ground "
        "truth (details and numbers in docs/plaza2.md), then held at least "
        "at a physical floor that a real sensor or car of its kind cannot "
        "beat (listed in tools/plaza_to_fgs.py); where the floor decided, "
        "the entry says so and gives what the data gave.",
        f"- beacon_* std {c['range_std']:.{g}g} m{floor_note(c, 'range_std')}"
        ": robust std (1.4826*MAD) "
        "of range - (1+k) d - s, d the distance from the truth "
        "(interpolated) to the beacon, k and s fitted per beacon, pooled "
        f"over {ranges['n']} ranges; {ranges['outliers']} beyond "
        f"{OUTLIER_SIGMAS:g} std: {loss}.",
        f"- wheel std {c['wheel_std']:.{g}g} m{floor_note(c, 'wheel_std')}: "
        "the largest of the per-row "
        "robust std of delta_distance - (1+k) truth path length "
        f"({wheel['robust_std']:.3g}, k = {wheel['k']:.3g}) and the per-row "
        "std white noise needs to explain the residual summed over blocks "
        f"of T ({scale_list(wheel['per_scale'])}); floor "
        f"{c['floor']['wheel_std']:.{g}g} m = max("
        f"{WHEEL_STD_FLOOR_FRACTION:g} * median distance per row "
        f"{c['wheel_median_distance']:.3g} m, {WHEEL_STD_FLOOR_MIN:g} m).",
        f"- heading std {c['heading_std']:.{g}g} rad"
        f"{floor_note(c, 'heading_std')}: the largest of the "
        f"per-row robust std of delta_heading - ({head_fit}) against the "
        f"truth heading ({head_row:.3g}) and the per-row std white noise "
        "needs to explain the corrected odometry heading against the "
        "truth's course (the ct heading) over blocks of T "
        f"({scale_list(heading['per_scale'])}).",
        f"- motion: q_speed {c['q_speed']:.{g}g}{floor_note(c, 'q_speed')}"
        f", q_turn_rate {c['q_turn_rate']:.{g}g}"
        f"{floor_note(c, 'q_turn_rate')}: "
        "q_speed = 1.5 mean(diff^2) / T of the truth's speed "
        "averaged over blocks of T, q_turn_rate = mean(diff2^2) / (0.55 "
        "T^3) of the truth's block course (the ct heading; also 1.5 "
        "mean(diff^2) / T of its heading's turn rate), for T = "
        f"{scales} s; the largest over T; floors "
        f"{c['floor']['q_speed']:.{g}g} and "
        f"{c['floor']['q_turn_rate']:.{g}g} (1.5 a^2 T at the shortest T, "
        f"a = {ACCELERATION_FLOOR:g} m/s^2 and "
        f"{TURN_ACCELERATION_FLOOR:g} rad/s^2).",
        "- prior: the truth's first pose; position std = range std, heading "
        "std = rms of truth course - heading; speed and turn rate have "
        "mean 0 and std = the largest |speed| and |turn rate| in the truth"
        + "".join(f"; {label} {c[name]:.{g}g}{floor_note(c, name)}"
                  for label, name in (
                      ("position", "prior_position_std"),
                      ("heading", "prior_heading_std"),
                      ("speed", "prior_speed_std"),
                      ("turn rate", "prior_turn_rate_std"))
                  if floor_note(c, name)) + ".",
    ]
    if calibrated:
        comment.append(
            "- calibration prior_std: twice the largest fitted value (range "
            "bias: also the raw mean offset), at least the range std (range "
            "bias), one row's heading noise and at least the heading floor, "
            "per odometry step (heading bias, a rate) or 0.01 (scales)"
            + "".join(f"; {label} {c[name]:.{g}g}{floor_note(c, name)}"
                      for label, name in (
                          ("range bias", "range_bias_prior"),
                          ("range scale", "range_scale_prior"),
                          ("wheel scale", "wheel_scale_prior"),
                          ("heading bias", "heading_bias_prior"),
                          ("heading scale", "heading_scale_prior"))
                      if floor_note(c, name)
                      and (heading_scale or name != "heading_scale_prior"))
            + ".")
    t0, x0, y0, h0 = data["truth"][0]
    out = ["# " + line for paragraph in comment
           for line in textwrap.wrap(paragraph, 76, subsequent_indent="  ",
                                     break_on_hyphens=False)]
    out += [
        "state: ct",
        f"motion: {{q_speed: {yaml_float(c['q_speed'], g)}, "
        f"q_turn_rate: {yaml_float(c['q_turn_rate'], g)}}}",
        "prior:",
        f"  t: {yaml_float(t0)}",
        f"  mean: {yaml_list([x0, y0, 0.0, h0, 0.0])}",
        "  std: " + yaml_list([c["prior_position_std"],
                               c["prior_position_std"],
                               c["prior_speed_std"], c["prior_heading_std"],
                               c["prior_turn_rate_std"]], g),
        "sensors:",
        "  wheel:",
        "    type: distance",
        f"    std: [{yaml_float(c['wheel_std'], g)}]",
    ]
    if calibrated:
        out.append("    scale: {model: constant, prior_std: "
                   f"[{yaml_float(c['wheel_scale_prior'], g)}]}}")
    out += ["  heading:",
            "    type: heading_change",
            f"    std: [{yaml_float(c['heading_std'], g)}]"]
    if calibrated:
        out.append("    bias: {model: constant, prior_std: "
                   f"[{yaml_float(c['heading_bias_prior'], g)}]}}")
        if heading_scale:
            out.append("    scale: {model: constant, prior_std: "
                       f"[{yaml_float(c['heading_scale_prior'], g)}]}}")
    for bid, (bx, by) in data["beacons"].items():
        if bid not in ranges["beacons"]:
            continue  # no ranges from this beacon: not a sensor of this log
        out += [f"  beacon_{bid}:",
                "    type: range",
                f"    position: {yaml_list([bx, by])}",
                f"    std: [{yaml_float(c['range_std'], g)}]"]
        if calibrated:
            out += ["    bias: {model: constant, prior_std: "
                    f"[{yaml_float(c['range_bias_prior'], g)}]}}",
                    "    scale: {model: constant, prior_std: "
                    f"[{yaml_float(c['range_scale_prior'], g)}]}}"]
        if ranges["has_outliers"]:
            out.append("    loss: {type: huber, scale: "
                       f"{yaml_float(HUBER_SCALE)}}}")
    return "\n".join(out) + "\n"


def write_atomic(directory, name, text):
    """Write directory/name via a temporary file and os.replace."""
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{name}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private; give it the usual mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, os.path.join(directory, name))
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def report(stats, c, dropped, heading_scale):
    """The short statistics report on stdout, one line per sensor."""
    ranges, wheel, heading = stats["ranges"], stats["wheel"], stats["heading"]
    motion = stats["motion"]
    for bid, b in ranges["beacons"].items():
        if "k" not in b:
            print(f"range beacon_{bid}: n={b['n']} inside the truth span, "
                  "too few to fit; uses the pooled std")
            continue
        print(f"range beacon_{bid}: n={b['n']} "
              f"mean_offset={b['mean_offset']:+.4f} m k={b['k']:+.5f} "
              f"s={b['s']:+.4f} m robust_std={b['robust_std']:.4f} m "
              f"std={b['std']:.4f} m max|z|={b['max_z']:.2f} "
              f"outliers={b['outliers']}")
    print(f"range pooled: n={ranges['n']} "
          f"robust_std={ranges['robust_std']:.4f} m std={ranges['std']:.4f} "
          f"m, {ranges['outliers']} beyond {OUTLIER_SIGMAS:g} std -> "
          + ("huber loss" if ranges["has_outliers"] else "no robust loss")
          + f"; chosen std {c['range_std']:.4g} m"
          + floor_note(c, "range_std", 4))
    print(f"wheel: n={wheel['n']} k={wheel['k']:+.3e} "
          f"mean_residual={wheel['mean_residual']:+.3e} m "
          f"robust_std={wheel['robust_std']:.4g} m std={wheel['std']:.4g} m;"
          f" per-row std over blocks {scale_list(wheel['per_scale'])}; "
          f"chosen std {c['wheel_std']:.4g} m"
          + floor_note(c, "wheel_std", 4)
          + f", floor max({WHEEL_STD_FLOOR_FRACTION:g} * median distance "
          f"per row {c['wheel_median_distance']:.4g} m, "
          f"{WHEEL_STD_FLOOR_MIN:g} m)")
    print(f"heading: n={heading['n']} k={heading['k']:+.5f} "
          f"s={heading['s']:+.4e} rad/s robust_std="
          f"{heading['robust_std']:.4g} rad std={heading['std']:.4g} rad; "
          f"bias only s={heading['bias_only_s']:+.4e} rad/s robust_std="
          f"{heading['bias_only_robust_std']:.4g} rad; per-row std vs course"
          f" over blocks {scale_list(heading['per_scale'])}; chosen std "
          f"{c['heading_std']:.4g} rad" + floor_note(c, "heading_std", 4))
    per_scale = ", ".join(
        f"{s['T']:.2g} s: {s['q_speed']:.3g}/"
        + (f"{s['q_turn_course']:.3g}" if s["q_turn_course"] is not None
           else "n/a")
        + f"/{s['q_turn_heading']:.3g}" for s in motion["per_scale"])
    print(f"motion: q_speed={c['q_speed']:.4g} m^2/s^3"
          + floor_note(c, "q_speed", 4) + " q_turn_rate="
          f"{c['q_turn_rate']:.4g} rad^2/s^3"
          + floor_note(c, "q_turn_rate", 4) + " (largest of q_speed/q_turn "
          f"from course/from heading at {per_scale}; floors "
          f"{c['floor']['q_speed']:.4g}/{c['floor']['q_turn_rate']:.4g})")
    th = stats["truth_heading"]
    print(f"prior: std position={c['prior_position_std']:.4g} m"
          + floor_note(c, "prior_position_std", 4) + " speed="
          f"{c['prior_speed_std']:.4g} m/s"
          + floor_note(c, "prior_speed_std", 4) + " heading="
          f"{c['prior_heading_std']:.4g} rad"
          + floor_note(c, "prior_heading_std", 4) + " (course - heading: rms "
          + (f"{th['rms']:.4g}, robust_std {th['robust_std']:.4g}, mean "
             f"{th['mean']:+.4g}" if th["rms"] else "n/a")
          + f") turn_rate={c['prior_turn_rate_std']:.4g} rad/s"
          + floor_note(c, "prior_turn_rate_std", 4)
          + ("" if heading_scale else "; heading scale not estimated"))
    priors = [("range_bias", "range_bias_prior", "m"),
              ("range_scale", "range_scale_prior", ""),
              ("wheel_scale", "wheel_scale_prior", ""),
              ("heading_bias", "heading_bias_prior", "rad/s")]
    if heading_scale:
        priors.append(("heading_scale", "heading_scale_prior", ""))
    print("calibration prior_std: " + " ".join(
        f"{label}={c[name]:.4g}" + (f" {unit}" if unit else "")
        + floor_note(c, name, 4) for label, name, unit in priors))
    floors = [name for name in c["floor"] if floor_note(c, name)
              and (heading_scale or name != "heading_scale_prior")]
    print("floors applied: " + (", ".join(floors) if floors else "none"))
    keep, threshold = calibration_truth_rows(stats["truth_rows"])
    print(f"truth: truth.csv t,x1,x2 (to calibrate with) has {int(keep.sum())}"
          f" of {len(keep)} rows, the positions where the truth moves faster "
          f"than {threshold:.3g} m/s, and its first and last; truth_pose.csv "
          "t,x1,x2,x4 (to evaluate with) has every row and the truth's "
          "heading")
    if dropped:
        print(f"log: dropped {dropped} rows before the truth's first time")


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Convert a Plaza-style data set (odometry, ranges, "
        "beacons, ground truth) into an fgs log, truth and setups.")
    parser.add_argument("input_dir")
    parser.add_argument("output_dir")
    parser.add_argument(
        "--no-heading-scale", dest="heading_scale", action="store_false",
        help="do not ask fgs to estimate a heading_change scale error (by "
        "default it does: plaza2's odometry heading shows one)")
    args = parser.parse_args(argv)
    try:
        data = load_folder(args.input_dir)
        data["dir"] = args.input_dir
        stats = study(data, args.heading_scale)
        c = choose(data, stats, args.heading_scale)
        log_text, dropped = render_log(data, float(data["truth"][0, 0]))
        files = {
            "log.csv": log_text,
            "truth.csv": render_truth(data),
            "truth_pose.csv": render_truth_pose(data),
            "setup.yaml": render_setup(data, stats, c, True,
                                       args.heading_scale),
            "setup_nominal.yaml": render_setup(data, stats, c, False,
                                               args.heading_scale),
        }
    except InputError as e:
        print(e, file=sys.stderr)
        return 1
    try:
        os.makedirs(args.output_dir, exist_ok=True)
        for name, text in files.items():
            write_atomic(args.output_dir, name, text)
    except OSError as e:
        print(f"{args.output_dir}: cannot write: {e}", file=sys.stderr)
        return 1
    report(stats, c, dropped, args.heading_scale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
