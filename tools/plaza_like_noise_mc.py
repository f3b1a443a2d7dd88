#!/usr/bin/python3
"""Noise-only Monte Carlo on a plaza_like drive: how far is the optimum?

Keeps a case's true trajectory and calibration (truth.csv, true.txt) and
redraws only the sensor noise, N times, then smooths each log with the
case's setup as it is and prints the position RMSE of the optimum, the RMSE
its covariance predicts, and the wheel scale's error in its reported sigmas.
It separates the estimator's own spread from bad luck in one noise draw.

  tools/plaza_like_noise_mc.py CASE_DIR [--runs 16] [--build build]

CASE_DIR is a plaza_like drive (setup.yaml, log.csv, truth.csv, true.txt),
e.g. tests/data/hard/plaza_like_21/train. The rows keep their times and
sensors; wheel (distance), heading (heading_change) and beacon_i (range)
values are redrawn from the truth with the documented noise (std 0.005,
0.002, 0.5) and true calibration.
"""
import argparse
import csv
import os
import re
import subprocess
import tempfile

import numpy as np


def redraw(case, rng, out):
    truth = np.genfromtxt(os.path.join(case, "truth.csv"), delimiter=",",
                          names=True)
    tt = truth["t"]
    true = {l.split()[0]: float(l.split()[1])
            for l in open(os.path.join(case, "true.txt"))}
    setup = open(os.path.join(case, "setup.yaml")).read()
    beacons = {m.group(1): (float(m.group(2)), float(m.group(3)))
               for m in re.finditer(
                   r"(\w+):\n\s+type: range\n\s+position: \[([^,]+), ([^\]]+)\]",
                   setup)}
    rows = list(csv.reader(open(os.path.join(case, "log.csv"))))
    writer = csv.writer(open(out, "w", newline=""))
    writer.writerow(rows[0])
    previous = {}
    for t_text, sensor, *values in rows[1:]:
        t = float(t_text)
        y = float(values[0])
        if sensor == "wheel" and sensor in previous:
            span = (tt >= previous[sensor] - 1e-9) & (tt <= t + 1e-9)
            path = np.sum(np.hypot(np.diff(truth["x1"][span]),
                                   np.diff(truth["x2"][span])))
            path *= np.sign(np.mean(truth["x3"][span]) + 1e-12)
            y = (1 + true["wheel.scale"]) * path + rng.normal(0, 0.005)
        elif sensor == "heading" and sensor in previous:
            ta = previous[sensor]
            dphi = np.interp(t, tt, truth["x4"]) - np.interp(ta, tt, truth["x4"])
            y = ((1 + true["heading.scale"]) * dphi + true["heading.bias"] *
                 (t - ta) + rng.normal(0, 0.002))
            y = (y + np.pi) % (2 * np.pi) - np.pi
        elif sensor in beacons:
            bx, by = beacons[sensor]
            r = np.hypot(np.interp(t, tt, truth["x1"]) - bx,
                         np.interp(t, tt, truth["x2"]) - by)
            y = ((1 + true[sensor + ".scale"]) * r + true[sensor + ".bias"] +
                 rng.normal(0, 0.5))
        previous[sensor] = t
        writer.writerow([t_text, sensor, repr(y)])
    return truth, true


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("case")
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--build", default="build")
    args = parser.parse_args()
    work = tempfile.mkdtemp()
    rmse, predicted, wheel_z = [], [], []
    for seed in range(1, args.runs + 1):
        log = os.path.join(work, "log.csv")
        est = os.path.join(work, "est.csv")
        truth, true = redraw(args.case, np.random.default_rng(seed), log)
        run = subprocess.run(
            [os.path.join(args.build, "fgs_smooth"),
             "--setup=" + os.path.join(args.case, "setup.yaml"),
             "--log=" + log, "--out=" + est],
            capture_output=True, text=True, check=True)
        m = re.search(r"wheel:scale: (\S+) \+- (\S+)", run.stdout)
        wheel_z.append((float(m.group(1)) - true["wheel.scale"]) /
                       float(m.group(2)))
        e = np.genfromtxt(est, delimiter=",", names=True)
        i = np.searchsorted(truth["t"], e["t"] - 1e-9)
        rmse.append(np.sqrt(np.mean((e["x1"] - truth["x1"][i])**2 +
                                    (e["x2"] - truth["x2"][i])**2)))
        predicted.append(np.sqrt(np.mean(e["P11"] + e["P22"])))
        print("seed %2d: position rmse %.3f m (predicted %.3f), wheel scale "
              "z %+.2f" % (seed, rmse[-1], predicted[-1], wheel_z[-1]))
    rmse, predicted = np.array(rmse), np.array(predicted)
    print("runs %d: rmse median %.3f m, above 0.6 m %d; mean square rmse / "
          "predicted %.2f; wheel scale z mean %+.2f std %.2f" %
          (args.runs, np.median(rmse), np.sum(rmse > 0.6),
           np.mean(rmse**2) / np.mean(predicted**2), np.mean(wheel_z),
           np.std(wheel_z)))


if __name__ == "__main__":
    main()
