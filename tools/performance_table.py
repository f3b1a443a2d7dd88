#!/usr/bin/env python3
"""Writes docs/performance.md's scaling table from a run of the benchmarks.

Runs build/bench/scaling_bench (SmoothLog against its baseline in the same
run, for cv + gnss, cv + gnss + radar and ct at 10^3 to 10^6 states, with
and without covariances) and times fgs_smooth as a whole process on a
10^5-state cv + gnss + radar log that fgs_simulate writes. Prints the
table, with the commands, the machine and its load; with --docs FILE it
also replaces the text between the markers

    <!-- scaling_table: begin -->
    <!-- scaling_table: end -->

in FILE.

usage: tools/performance_table.py [--build build] [--docs docs/performance.md]
                                  [--max_log10 6] [--json out.json]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

WORKLOADS = {0: "cv + gnss", 1: "cv + gnss + radar", 2: "ct (yaw rate + bias, speed, gnss)"}
BASELINES = {0: "Kalman/RTS", 1: "Kalman/RTS (its gnss rows)", 2: "EKF + RTS"}

# The whole-process log: scaling_bench's workload 1.
RADAR_SETUP = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                           "bench", "setups", "cv_gnss_radar.yaml")

BEGIN = "<!-- scaling_table: begin -->"
END = "<!-- scaling_table: end -->"


def fail(message):
    sys.stderr.write("performance_table: error: %s\n" % message)
    sys.exit(1)


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def human(seconds):
    if seconds >= 1.0:
        return "%.2f s" % seconds
    if seconds >= 1e-3:
        return "%.1f ms" % (seconds * 1e3)
    return "%.0f us" % (seconds * 1e6)


def run_bench(build, max_log10, json_out):
    program = os.path.join(build, "bench", "scaling_bench")
    if not os.access(program, os.X_OK):
        fail("%s not found: make -C %s scaling_bench" % (program, build))
    sizes = "|".join(str(e) for e in range(3, max_log10 + 1))
    command = [program, "--benchmark_filter=log10_states:(%s)/" % sizes,
               "--benchmark_format=json", "--benchmark_out=" + json_out]
    done = subprocess.run(command, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        fail("scaling_bench failed: " + done.stderr.strip().splitlines()[-1]
             if done.stderr.strip() else "scaling_bench failed")
    with open(json_out) as f:
        return json.load(f)["benchmarks"], " ".join(command[:2])


WHOLE_PROCESS_RUNS = 3


def median(values):
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def whole_process(build):
    """fgs_smooth on 10^5 cv + gnss + radar states, WHOLE_PROCESS_RUNS times:
    each run's (wall, user, system, peak RSS), in run order."""
    tmp = tempfile.mkdtemp(prefix="fgs_perf_")
    setup = RADAR_SETUP
    log = os.path.join(tmp, "log.csv")
    simulate = [os.path.join(build, "fgs_simulate"), "--setup=" + setup,
                "--duration=99999", "--seed=7", "--log=" + log,
                "--truth=" + os.path.join(tmp, "truth.csv")]
    if subprocess.run(simulate, stdout=subprocess.DEVNULL).returncode != 0:
        fail("fgs_simulate failed")
    smooth = [os.path.join(build, "fgs_smooth"), "--setup=" + setup,
              "--log=" + log, "--out=" + os.path.join(tmp, "est.csv"),
              "--quiet"]
    # /usr/bin/time gives this child's own peak (RUSAGE_CHILDREN's is the
    # largest of every child so far: the benchmark's).
    times = os.path.join(tmp, "time.txt")
    runs = []
    for _ in range(WHOLE_PROCESS_RUNS):
        start = time.perf_counter()
        done = subprocess.run(["/usr/bin/time", "-f", "%U %S %M", "-o", times]
                              + smooth, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            fail("fgs_smooth failed: " + done.stderr.strip())
        with open(times) as f:
            user, system, max_kb = f.read().split()[-3:]
        runs.append((wall, float(user), float(system), float(max_kb) / 1024.0))
    for name in os.listdir(tmp):
        os.remove(os.path.join(tmp, name))
    os.rmdir(tmp)
    return runs


def table(benchmarks):
    rows = ["| workload | states | covariances | SmoothLog CPU | baseline | "
            "baseline CPU | ratio | iterations | converged | peak RSS | "
            "per state |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    per_state = {}
    for b in benchmarks:
        if b.get("run_type") != "iteration" or "error_occurred" in b:
            if b.get("error_occurred"):
                rows.append("| %s | | | failed: %s | | | | | | | |" %
                            (b["name"], b.get("error_message", "")))
            continue
        args = dict(part.split(":") for part in b["name"].split("/")[1:4])
        w, e, c = int(args["workload"]), int(args["log10_states"]), int(args["covariances"])
        per_state[(w, e, c)] = b["smooth_cpu_s"] / b["states"]
        rows.append("| %s | 10^%d | %s | %s | %s | %s | %.1f | %d | %s | %.0f MB | %.1f KB |" % (
            WORKLOADS[w], e, "yes" if c else "no", human(b["smooth_cpu_s"]),
            BASELINES[w], human(b["baseline_cpu_s"]), b["ratio"],
            b["iterations"], "yes" if b["converged"] else "**no**",
            b["peak_MB"], b["bytes_per_state"] / 1024.0))
    scaling = []
    for w in WORKLOADS:
        for c in (1, 0):
            lo, hi = per_state.get((w, 4, c)), per_state.get((w, 6, c))
            if lo and hi:
                scaling.append("%s, covariances %s: %.2f" % (
                    WORKLOADS[w], "yes" if c else "no", hi / lo))
    return rows, scaling


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--docs", help="the file whose marked table to replace")
    parser.add_argument("--max_log10", type=int, default=6)
    parser.add_argument("--json", default=None,
                        help="keep scaling_bench's JSON output here")
    a = parser.parse_args()
    if a.docs is not None:
        try:
            with open(a.docs) as f:
                text = f.read()
        except OSError as e:
            fail("%s: %s" % (a.docs, e.strerror))
        if BEGIN not in text or END not in text:
            fail("%s: no %s ... %s markers" % (a.docs, BEGIN, END))
    load_before = os.getloadavg()
    if a.json is None:
        handle, json_out = tempfile.mkstemp(prefix="fgs_scaling_", suffix=".json")
        os.close(handle)
    else:
        json_out = a.json
    benchmarks, command = run_bench(a.build, a.max_log10, json_out)
    runs = whole_process(a.build)
    load_after = os.getloadavg()
    if a.json is None:
        os.remove(json_out)
    lines, scaling = table(benchmarks)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    out = [BEGIN,
           "Generated by `tools/performance_table.py --docs docs/performance.md` "
           "(%s) on %s, commit %s: %d cores (`nproc`), %s; load average %.2f "
           "before and %.2f after. CPU times of the benchmark's thread, one "
           "run each (more for the small sizes); the baseline ran in the "
           "same run on the same log." % (
               command, time.strftime("%Y-%m-%d"), commit or "?",
               os.cpu_count(), cpu_model(), load_before[0], load_after[0]),
           ""] + lines + [
           "",
           "Time per state at 10^6 over 10^4: " +
           ("; ".join(scaling) if scaling else "(not measured)") + ".",
           "",
           "Whole process, `fgs_smooth` on 10^5 cv + gnss + radar states "
           "(read, solve, every covariance, write), the median of %d runs: "
           "%.2f s wall, %.2f s user and %.2f s system CPU, peak RSS %.0f MB "
           "(each run's wall: %s s; the system time is mostly the kernel "
           "zeroing fresh pages, and varies from run to run)." % (
               len(runs), median([r[0] for r in runs]),
               median([r[1] for r in runs]), median([r[2] for r in runs]),
               median([r[3] for r in runs]),
               ", ".join("%.2f" % r[0] for r in runs)),
           END]
    block = "\n".join(out)
    print(block)
    if a.docs is not None:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        with open(a.docs + ".tmp", "w") as f:
            f.write(head + block + tail)
        os.replace(a.docs + ".tmp", a.docs)


if __name__ == "__main__":
    main()
