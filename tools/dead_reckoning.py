#!/usr/bin/python3
"""Dead-reckoning baseline for a Plaza-style data set.

Usage: dead_reckoning.py INPUT_DIR [--wheel-scale K] [--heading-scale K]
                         [--heading-bias S]

Integrates the odometry alone from the ground truth's first pose,

    x += d cos(h + dh / 2),  y += d sin(h + dh / 2),  h += dh,

and prints the position RMSE against the ground truth (linearly
interpolated to the odometry times) as one line:

    dead_reckoning_rmse <metres>

The optional calibration undoes the sensor models of docs/plaza2.md,
y = (1 + k) x + s dt: d = y_d / (1 + k_wheel), dh = (y_h - s dt) /
(1 + k_heading). Without it the raw odometry is integrated. Give negative
values with '=', e.g. --heading-bias=-6.93e-3.

INPUT_DIR is read and checked as by plaza_to_fgs.py (same files, same
one-line `file:line: what` errors, exit status 1).
"""

import argparse
import os
import sys

import numpy as np

# Reuse the converter's readers and checks; leave no __pycache__ behind.
sys.dont_write_bytecode = True
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plaza_to_fgs import InputError, Odometry, Truth, load_folder  # noqa: E402


def dead_reckon(data, wheel_scale=0.0, heading_scale=0.0, heading_bias=0.0):
    """Times and (x, y) of the dead-reckoned path after the first pose."""
    truth = Truth(data["truth"])
    odometry = Odometry(data["odometry"], truth)
    t0 = truth.t[0]
    x, y, h = truth.x[0], truth.y[0], truth.heading[0]
    times, path = [], []
    for t, start, d, dh in zip(odometry.end, odometry.start,
                               odometry.distance, odometry.turn):
        if t <= t0:
            continue  # the row lies before the start pose
        # The first row's interval may start before t0; count from t0 then.
        dt = t - (start if np.isfinite(start) and start >= t0 else t0)
        d = d / (1.0 + wheel_scale)
        dh = (dh - heading_bias * dt) / (1.0 + heading_scale)
        x += d * np.cos(h + 0.5 * dh)
        y += d * np.sin(h + 0.5 * dh)
        h += dh
        times.append(t)
        path.append((x, y))
    return truth, np.array(times), np.array(path).reshape(-1, 2)


def position_rmse(truth, times, path):
    """RMSE of the path against the truth, at the times the truth covers."""
    inside = truth.covers(times)
    if not np.any(inside):
        return None
    tx, ty = truth.position(times[inside])
    error = path[inside] - np.column_stack((tx, ty))
    return float(np.sqrt(np.mean(np.sum(error ** 2, axis=1))))


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Position RMSE of odometry-only dead reckoning.")
    parser.add_argument("input_dir")
    parser.add_argument("--wheel-scale", type=float, default=0.0,
                        help="wheel scale error k to undo (default 0)")
    parser.add_argument("--heading-scale", type=float, default=0.0,
                        help="heading_change scale error k to undo")
    parser.add_argument("--heading-bias", type=float, default=0.0,
                        help="heading_change bias rate s (rad/s) to undo")
    args = parser.parse_args(argv)
    try:
        data = load_folder(args.input_dir)
        truth, times, path = dead_reckon(data, args.wheel_scale,
                                         args.heading_scale,
                                         args.heading_bias)
        rmse = position_rmse(truth, times, path)
        if rmse is None:
            raise InputError(
                f"{os.path.join(args.input_dir, 'odometry.csv')}: no row "
                "inside the ground truth's time span")
    except InputError as e:
        print(e, file=sys.stderr)
        return 1
    print(f"dead_reckoning_rmse {rmse:.6f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
