#!/usr/bin/python3
"""plot_fgs.py: plots for judging an fgs smoother's output.

Reads the files fgs writes and reads (docs/formats.md) and draws, each only
when its inputs are given:

  trajectory.png  estimated path, truth, position-like measurements (gnss
                  points; range_bearing converted to positions from the
                  sensor's position), sensors/beacons as markers, and 2-sigma
                  covariance ellipses every K states      (--estimates)
  errors.png      per-state errors against the truth with +-2 sigma bands:
                  position, velocity (cv) or speed and turn rate (ct), and
                  heading (ct; the course of the velocity for cv); angle
                  errors wrapped                  (--estimates --truth)
  nees.png        NEES over time with the chi-square 95 % band of one state:
                  over the truth's state columns (the full state when the
                  truth has every column), and of the position alone
                                                  (--estimates --truth)
  biases.png      every bias and scale estimate over time with +-2 sigma
                  bands, and the true value if --true_values gives it
                                                  (--biases)
  window.png      filtered (--estimates) and lagged (--lagged) estimates side
                  by side: position error (position if no truth) with
                  +-2 sigma bands                 (--estimates --lagged)
  residuals.png   normalised residuals (y - h(x)) / sigma of each sensor whose
                  model is evaluated here (gnss_position, range, bearing,
                  range_bearing, speed, yaw_rate) against the N(0,1) density;
                  the state interpolated linearly to the row time; a bias or
                  scale applied (y = (1 + k) h + b) only when --biases gives it
                                                  (--estimates --setup --log)

Figure sizes in inches (pixels = inches x --dpi): trajectory 8x6, errors
10x8, nees 10x5, biases 10x7, window 12x7, residuals 10x7.

Needs only numpy and matplotlib (Debian's /usr/bin/python3); uses PyYAML and
scipy when they are installed, and otherwise a small YAML reader and the
chi-square quantile from a Wilson-Hilferty start refined by Newton steps on
the exact CDF. Bad input gives a
one-line error "plot_fgs.py: error: FILE:LINE: what" and exit status 1.
"""

import argparse
import csv
import math
import os
import sys
import tempfile

import numpy as np

PROG = "plot_fgs.py"

# Figure sizes (inches). The test (tests/plot_tool_test.cc) checks them.
FIGSIZE = {
    "trajectory": (8, 6),
    "errors": (10, 8),
    "nees": (10, 5),
    "biases": (10, 7),
    "window": (12, 7),
    "residuals": (10, 7),
}

STATE_DIM = {"cv": 4, "ct": 5}
ANGLE_COLUMNS = {"cv": (), "ct": (3,)}  # 0-based state indices of angles
STATE_NAMES = {
    "cv": ["p1", "p2", "v1", "v2"],
    "ct": ["p1", "p2", "v", "phi", "omega"],
}
STATE_UNITS = {
    "cv": ["m", "m", "m/s", "m/s"],
    "ct": ["m", "m", "m/s", "rad", "rad/s"],
}
MEASUREMENT_DIM = {
    "gnss_position": 2, "range": 1, "bearing": 1, "range_bearing": 2,
    "speed": 1, "yaw_rate": 1, "distance": 1, "heading_change": 1,
}
POSITIONED_TYPES = ("range", "bearing", "range_bearing")


class InputError(Exception):
    """A bad input: the message names the file and line."""


def fail(message):
    sys.stderr.write("%s: error: %s\n" % (PROG, message))
    sys.exit(1)


def warn(message):
    sys.stderr.write("%s: warning: %s\n" % (PROG, message))


# --------------------------------------------------------------------------
# Numbers
# --------------------------------------------------------------------------

def wrap(a):
    """Wraps angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


def normal_quantile(p):
    """The standard normal quantile (Acklam's rational approximation, then
    one Halley step on math.erf: about 1e-15 relative)."""
    if not 0.0 < p < 1.0:
        raise ValueError("probability must be in (0, 1)")
    a = [-3.969683028665376e+01, 2.209460984245205e+02,
         -2.759285104469687e+02, 1.383577518672690e+02,
         -3.066479806614716e+01, 2.506628277459239e+00]
    b = [-5.447609879822406e+01, 1.615858368580409e+02,
         -1.556989798598866e+02, 6.680131188771972e+01,
         -1.328068155288572e+01]
    c = [-7.784894002430293e-03, -3.223964580411365e-01,
         -2.400758277161838e+00, -2.549732539343734e+00,
         4.374664141464968e+00, 2.938163982698783e+00]
    d = [7.784695709041462e-03, 3.224671290700398e-01,
         2.445134137142996e+00, 3.754408661907416e+00]
    low = 0.02425
    if p < low:
        q = math.sqrt(-2.0 * math.log(p))
        x = ((((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q
              + c[5]) / ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1))
    elif p <= 1.0 - low:
        q = p - 0.5
        r = q * q
        x = ((((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r
              + a[5]) * q /
             (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r
              + 1))
    else:
        q = math.sqrt(-2.0 * math.log(1.0 - p))
        x = -((((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q
               + c[5]) / ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q
                          + 1))
    e = 0.5 * math.erfc(-x / math.sqrt(2.0)) - p
    u = e * math.sqrt(2.0 * math.pi) * math.exp(x * x / 2.0)
    return x - u / (1.0 + x * u / 2.0)


def chi2_quantile_wilson_hilferty(p, dof):
    """Wilson-Hilferty: (X/k)^(1/3) is close to N(1 - 2/(9k), 2/(9k))."""
    h = 2.0 / (9.0 * dof)
    return dof * max(0.0, 1.0 - h + normal_quantile(p) * math.sqrt(h)) ** 3


def _gamma_p(a, x):
    """The regularised lower incomplete gamma function P(a, x) (series
    below a + 1, Lentz's continued fraction for Q above)."""
    if x <= 0.0:
        return 0.0
    log_front = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1.0:
        term = total = 1.0 / a
        n = a
        for _ in range(100000):
            n += 1.0
            term *= x / n
            total += term
            if abs(term) < abs(total) * 1e-16:
                break
        return min(1.0, total * math.exp(log_front))
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    for i in range(1, 100000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    return max(0.0, 1.0 - math.exp(log_front) * h)


def chi2_quantile_refined(p, dof):
    """The chi-square quantile: Wilson-Hilferty as the start, then a
    safeguarded Newton iteration on the exact CDF (to ~1e-12 relative; the
    approximation alone is off by half at dof 2, p = 0.025)."""
    a = dof / 2.0
    x = max(chi2_quantile_wilson_hilferty(p, dof), 1e-12 * dof)
    lo, hi = 0.0, float("inf")
    for _ in range(200):
        f = _gamma_p(a, x / 2.0) - p
        if f < 0:
            lo = x
        else:
            hi = x
        log_pdf = ((a - 1.0) * math.log(x) - x / 2.0 - a * math.log(2.0)
                   - math.lgamma(a))
        pdf = math.exp(log_pdf)
        step = f / pdf if pdf > 0 else float("inf")
        new = x - step
        if not (lo < new < hi) or not math.isfinite(new):
            new = (lo + hi) / 2.0 if math.isfinite(hi) else 2.0 * x + 1.0
        if abs(new - x) <= 1e-13 * max(x, 1e-300):
            return new
        x = new
    return x


def effective_sample_size(series):
    """n / tau, tau the integrated autocorrelation time by Geyer's initial
    monotone sequence (as fgs_evaluate, problems/metrics.cc)."""
    x = np.asarray(series, dtype=float)
    n = len(x)
    if n == 0:
        return 0.0
    x = x - x.mean()
    size = 1
    while size < 2 * n:
        size *= 2
    f = np.fft.rfft(x, size)
    gamma = np.fft.irfft(f * np.conj(f), size)[:n] / n
    if not gamma[0] > 0:
        return float(n)
    total, previous = 0.0, np.inf
    for k in range(0, n - 1, 2):
        g = gamma[k] + gamma[k + 1]
        if not g > 0:
            break
        g = min(g, previous)
        total += g
        previous = g
    tau = (-gamma[0] + 2.0 * total) / gamma[0]
    if not tau > 1.0:
        return float(n)
    return max(1.0, n / tau)


def chi2_quantile(p, dof):
    try:
        from scipy.stats import chi2  # optional
        return float(chi2.ppf(p, dof))
    except ImportError:
        return chi2_quantile_refined(p, dof)


def interp_columns(t_new, t, values, angle_columns=()):
    """Linear interpolation of each column of values (rows at times t) to
    t_new; NaN outside [t[0], t[-1]]. Angle columns are unwrapped first and
    wrapped after."""
    values = np.asarray(values, dtype=float)
    out = np.full((len(t_new), values.shape[1]), np.nan)
    for j in range(values.shape[1]):
        col = values[:, j]
        ok = np.isfinite(col)
        if ok.sum() == 0:
            continue
        tj, cj = t[ok], col[ok]
        if j in angle_columns:
            cj = np.unwrap(cj)
        if len(tj) == 1:
            v = np.where(np.isclose(t_new, tj[0], rtol=0, atol=1e-9), cj[0],
                         np.nan)
        else:
            v = np.interp(t_new, tj, cj, left=np.nan, right=np.nan)
        if j in angle_columns:
            v = wrap(v)
        out[:, j] = v
    return out


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------

def parse_float(text, path, line, what):
    try:
        v = float(text)
    except ValueError:
        raise InputError("%s:%d: %s '%s' is not a number"
                         % (path, line, what, text))
    if not math.isfinite(v):
        raise InputError("%s:%d: %s '%s' is not finite"
                         % (path, line, what, text))
    return v


def read_rows(path):
    """The CSV's rows as (line number, cells), blank lines skipped."""
    try:
        with open(path, newline="") as f:
            rows = []
            for i, cells in enumerate(csv.reader(f), start=1):
                cells = [c.strip() for c in cells]
                if not cells or all(c == "" for c in cells):
                    continue
                rows.append((i, cells))
            return rows
    except OSError as e:
        raise InputError("%s: cannot read: %s" % (path, e.strerror))
    except (csv.Error, UnicodeDecodeError) as e:
        raise InputError("%s: not a CSV file: %s" % (path, e))


def check_times(path, lines, t):
    for k in range(1, len(t)):
        if not t[k] > t[k - 1]:
            raise InputError("%s:%d: time %.17g does not increase (previous "
                             "%.17g)" % (path, lines[k], t[k], t[k - 1]))


class StateTable:
    """Estimates or truth: t, the state columns given (0-based indices),
    their values, and covariances when the file has them."""

    def __init__(self, path, t, columns, x, P, lines):
        self.path = path
        self.t = t
        self.columns = columns  # state indices present, in file order
        self.x = x              # len(t) x len(columns)
        self.P = P              # len(t) x n x n, or None
        self.lines = lines

    def column(self, index):
        """Values of state column index, or None when the file lacks it."""
        if index not in self.columns:
            return None
        return self.x[:, self.columns.index(index)]


def read_state_table(path, estimates):
    """Reads a truth (t,x1..xn or a subset; estimates=False) or estimates
    (t,x1..xn[,P11,P12,...,Pnn]; estimates=True)."""
    rows = read_rows(path)
    if not rows:
        raise InputError("%s: empty file" % path)
    hline, header = rows[0]
    if header[0] != "t":
        raise InputError("%s:%d: the header must start with 't', not '%s'"
                         % (path, hline, header[0]))
    columns = []
    k = 1
    while k < len(header) and header[k].startswith("x"):
        try:
            idx = int(header[k][1:]) - 1
        except ValueError:
            raise InputError("%s:%d: bad column name '%s'"
                             % (path, hline, header[k]))
        if idx < 0 or idx in columns or (columns and idx < columns[-1]):
            raise InputError("%s:%d: column '%s' out of order or repeated"
                             % (path, hline, header[k]))
        columns.append(idx)
        k += 1
    if not columns:
        raise InputError("%s:%d: no state columns x1.." % (path, hline))
    n = len(columns)
    pnames = header[k:]
    if estimates:
        if columns != list(range(n)):
            raise InputError("%s:%d: estimates need every column x1..x%d"
                             % (path, hline, n))
        expected = ["P%d%d" % (i + 1, j + 1)
                    for i in range(n) for j in range(i, n)]
        if pnames and pnames != expected:
            raise InputError("%s:%d: expected the covariance columns %s"
                             % (path, hline, ",".join(expected)))
    elif pnames:
        raise InputError("%s:%d: unexpected column '%s'"
                         % (path, hline, pnames[0]))
    width = len(header)
    data, lines = [], []
    for line, cells in rows[1:]:
        if len(cells) != width:
            raise InputError("%s:%d: expected %d values, got %d"
                             % (path, line, width, len(cells)))
        data.append([parse_float(c, path, line, header[i])
                     for i, c in enumerate(cells)])
        lines.append(line)
    if not data:
        raise InputError("%s: no rows after the header" % path)
    data = np.array(data)
    t = data[:, 0]
    check_times(path, lines, t)
    x = data[:, 1:1 + n]
    P = None
    if estimates and pnames:
        P = np.zeros((len(t), n, n))
        c = 1 + n
        for i in range(n):
            for j in range(i, n):
                P[:, i, j] = data[:, c]
                P[:, j, i] = data[:, c]
                c += 1
    return StateTable(path, t, columns, x, P, lines)


class LogRow:
    __slots__ = ("t", "sensor", "y", "line")

    def __init__(self, t, sensor, y, line):
        self.t, self.sensor, self.y, self.line = t, sensor, y, line


def read_log(path):
    rows = read_rows(path)
    out = []
    for k, (line, cells) in enumerate(rows):
        if k == 0 and cells[0] == "t":
            continue  # header
        while cells and cells[-1] == "":
            cells = cells[:-1]
        if len(cells) < 3:
            raise InputError("%s:%d: expected t,sensor,y1[,y2]" % (path, line))
        t = parse_float(cells[0], path, line, "t")
        y = [parse_float(c, path, line, "y%d" % (i + 1))
             for i, c in enumerate(cells[2:])]
        out.append(LogRow(t, cells[1], np.array(y), line))
    out.sort(key=lambda r: r.t)  # stable, as fgs sorts
    return out


class ParameterSeries:
    """One bias or scale (sensor 'NAME' or 'NAME:scale') over time."""

    def __init__(self, name):
        self.name = name
        self.t = []
        self.value = []
        self.cov = []

    def finish(self):
        self.t = np.array(self.t)
        self.value = np.array(self.value)
        self.cov = np.array(self.cov)

    def at(self, t):
        """The value interpolated to times t (constant: the one value)."""
        if len(self.t) == 1:
            return np.tile(self.value[0], (len(t), 1))
        return interp_columns(t, self.t, self.value)


def read_biases(path):
    """The CSV of fgs_smooth --biases_out: t,sensor,s1..sm, then the upper
    triangle P11,P12,...,Pmm; a row of smaller dimension d leaves the
    columns beyond d empty."""
    rows = read_rows(path)
    if not rows:
        raise InputError("%s: empty file" % path)
    hline, header = rows[0]
    if header[:2] != ["t", "sensor"]:
        raise InputError("%s:%d: the header must start with t,sensor"
                         % (path, hline))
    m = 0
    while 2 + m < len(header) and header[2 + m] == "s%d" % (m + 1):
        m += 1
    expected = ["P%d%d" % (i + 1, j + 1) for i in range(m)
                for j in range(i, m)]
    if m == 0 or header[2 + m:] != expected:
        raise InputError("%s:%d: expected the columns t,sensor,s1..sm,%s"
                         % (path, hline, ",".join(expected) or "P11.."))
    width = len(header)
    series = {}
    for line, cells in rows[1:]:
        if len(cells) != width:
            raise InputError("%s:%d: expected %d values, got %d"
                             % (path, line, width, len(cells)))
        t = parse_float(cells[0], path, line, "t")
        name = cells[1]
        svals = cells[2:2 + m]
        d = 0
        while d < m and svals[d] != "":
            d += 1
        if d == 0 or any(v != "" for v in svals[d:]):
            raise InputError("%s:%d: the values s1..s%d must be given first, "
                             "then left empty" % (path, line, m))
        value = [parse_float(svals[i], path, line, "s%d" % (i + 1))
                 for i in range(d)]
        cov = np.zeros((d, d))
        c = 2 + m
        for i in range(m):
            for j in range(i, m):
                cell = cells[c]
                c += 1
                if i < d and j < d:
                    v = parse_float(cell, path, line, header[c - 1])
                    cov[i, j] = cov[j, i] = v
        s = series.setdefault(name, ParameterSeries(name))
        if s.value and len(s.value[0]) != d:
            raise InputError("%s:%d: %s has %d values here, %d before"
                             % (path, line, name, d, len(s.value[0])))
        if s.t and not t > s.t[-1]:
            raise InputError("%s:%d: time of %s does not increase"
                             % (path, line, name))
        s.t.append(t)
        s.value.append(value)
        s.cov.append(cov)
    for s in series.values():
        s.finish()
    return series


def read_true_values(path):
    """Lines 'SENSOR.bias v1 [v2]' or 'SENSOR.scale k' ('#' comments), or
    fgs_simulate's own lines 'true bias SENSOR: v1 [v2]' / 'true scale
    SENSOR: k'. Returns {'SENSOR': [..], 'SENSOR:scale': [k]}."""
    out = {}
    try:
        with open(path) as f:
            lines = f.readlines()
    except OSError as e:
        raise InputError("%s: cannot read: %s" % (path, e.strerror))
    for i, text in enumerate(lines, start=1):
        text = text.split("#", 1)[0].strip()
        if not text:
            continue
        parts = text.split()
        if parts[0] == "true" and len(parts) >= 4 and \
                parts[1] in ("bias", "scale") and parts[2].endswith(":"):
            name, kind, vals = parts[2][:-1], parts[1], parts[3:]
        elif parts[0] in ("simulated",):
            continue  # fgs_simulate's first line
        else:
            key = parts[0]
            if key.endswith(".bias"):
                name, kind = key[:-5], "bias"
            elif key.endswith(".scale"):
                name, kind = key[:-6], "scale"
            else:
                raise InputError("%s:%d: expected 'SENSOR.bias v1 [v2]' or "
                                 "'SENSOR.scale k'" % (path, i))
            vals = parts[1:]
        if not name or not vals or (kind == "scale" and len(vals) != 1):
            raise InputError("%s:%d: expected 'SENSOR.bias v1 [v2]' or "
                             "'SENSOR.scale k'" % (path, i))
        key = name if kind == "bias" else name + ":scale"
        out[key] = [parse_float(v, path, i, "value") for v in vals]
    return out


# ---- YAML ----------------------------------------------------------------

class MiniYamlError(Exception):
    pass


def _mini_yaml_scalar(text):
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    low = text.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("null", "~", ""):
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _mini_yaml_flow(text):
    """Parses a flow value: [..], {..} (nested) or a scalar."""
    pos = [0]

    def skip():
        while pos[0] < len(text) and text[pos[0]].isspace():
            pos[0] += 1

    def value(stop):
        skip()
        if pos[0] < len(text) and text[pos[0]] == "[":
            pos[0] += 1
            items = []
            skip()
            if pos[0] < len(text) and text[pos[0]] == "]":
                pos[0] += 1
                return items
            while True:
                items.append(value(",]"))
                skip()
                if pos[0] >= len(text):
                    raise MiniYamlError("unclosed [")
                ch = text[pos[0]]
                pos[0] += 1
                if ch == "]":
                    return items
        if pos[0] < len(text) and text[pos[0]] == "{":
            pos[0] += 1
            items = {}
            skip()
            if pos[0] < len(text) and text[pos[0]] == "}":
                pos[0] += 1
                return items
            while True:
                skip()
                start = pos[0]
                while pos[0] < len(text) and text[pos[0]] not in ":}":
                    pos[0] += 1
                if pos[0] >= len(text) or text[pos[0]] != ":":
                    raise MiniYamlError("expected key: value in {}")
                key = text[start:pos[0]].strip()
                pos[0] += 1
                items[key] = value(",}")
                skip()
                if pos[0] >= len(text):
                    raise MiniYamlError("unclosed {")
                ch = text[pos[0]]
                pos[0] += 1
                if ch == "}":
                    return items
        start = pos[0]
        quote = None
        while pos[0] < len(text):
            ch = text[pos[0]]
            if quote:
                if ch == quote:
                    quote = None
            elif ch in "'\"":
                quote = ch
            elif ch in stop:
                break
            pos[0] += 1
        return _mini_yaml_scalar(text[start:pos[0]])

    result = value("")
    skip()
    if pos[0] != len(text):
        raise MiniYamlError("unexpected '%s'" % text[pos[0]:])
    return result


def _strip_comment(line):
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i]
    return line


def mini_yaml_load(text):
    """Enough YAML for a setup: block mappings and sequences by indentation,
    flow lists and maps, plain and quoted scalars, comments."""
    lines = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).rstrip()
        if line.strip() in ("", "---"):
            continue
        lines.append((len(line) - len(line.lstrip(" ")), line.strip(),
                      number))
    pos = [0]

    def block(indent):
        if pos[0] >= len(lines):
            return None
        ind, content, number = lines[pos[0]]
        if content.startswith("- ") or content == "-":
            seq = []
            while pos[0] < len(lines) and lines[pos[0]][0] == indent and \
                    (lines[pos[0]][1].startswith("- ") or
                     lines[pos[0]][1] == "-"):
                item = lines[pos[0]][1][1:].strip()
                pos[0] += 1
                if item:
                    seq.append(_mini_yaml_flow(item))
                else:
                    seq.append(child(indent))
            return seq
        mapping = {}
        while pos[0] < len(lines) and lines[pos[0]][0] == indent:
            ind, content, number = lines[pos[0]]
            if ":" not in content:
                raise MiniYamlError("line %d: expected key: value" % number)
            key, rest = content.split(":", 1)
            key = key.strip().strip("'\"")
            rest = rest.strip()
            pos[0] += 1
            if rest:
                try:
                    mapping[key] = _mini_yaml_flow(rest)
                except MiniYamlError as e:
                    raise MiniYamlError("line %d: %s" % (number, e))
            else:
                mapping[key] = child(indent)
        return mapping

    def child(indent):
        if pos[0] < len(lines) and lines[pos[0]][0] > indent:
            return block(lines[pos[0]][0])
        if pos[0] < len(lines) and lines[pos[0]][0] == indent and \
                lines[pos[0]][1].startswith("-"):
            return block(indent)  # a sequence at the key's indentation
        return None

    if not lines:
        return None
    result = block(lines[0][0])
    if pos[0] != len(lines):
        raise MiniYamlError("line %d: unexpected indentation"
                            % lines[pos[0]][2])
    return result


def load_yaml(path):
    try:
        with open(path) as f:
            text = f.read()
    except OSError as e:
        raise InputError("%s: cannot read: %s" % (path, e.strerror))
    if os.environ.get("FGS_PLOT_MINI_YAML") != "1":
        try:
            import yaml  # PyYAML, when installed
        except ImportError:
            yaml = None
        if yaml is not None:
            try:
                return yaml.safe_load(text)
            except yaml.YAMLError as e:
                mark = getattr(e, "problem_mark", None)
                line = mark.line + 1 if mark is not None else 0
                raise InputError("%s:%d: not valid YAML: %s"
                                 % (path, line, getattr(e, "problem", e)))
    try:
        return mini_yaml_load(text)
    except MiniYamlError as e:
        raise InputError("%s: not valid YAML (the small reader): %s"
                         % (path, e))


class Sensor:
    def __init__(self, name, type_, position, sigma, has_bias, has_scale):
        self.name = name
        self.type = type_
        self.position = position  # np.array(2), sensors that have one
        self.sigma = sigma        # np.array(dim), or None
        self.has_bias = has_bias
        self.has_scale = has_scale


class Setup:
    def __init__(self, state, sensors):
        self.state = state
        self.sensors = sensors  # name -> Sensor, in file order


def read_setup(path):
    doc = load_yaml(path)
    if not isinstance(doc, dict):
        raise InputError("%s: expected a YAML mapping" % path)
    state = doc.get("state", "cv")
    if state not in STATE_DIM:
        raise InputError("%s: state must be cv or ct, not '%s'"
                         % (path, state))
    sensors = {}
    raw = doc.get("sensors") or {}
    if not isinstance(raw, dict):
        raise InputError("%s: sensors must be a mapping" % path)
    for name, s in raw.items():
        name = str(name)
        if not isinstance(s, dict) or "type" not in s:
            raise InputError("%s: sensor %s needs a type" % (path, name))
        type_ = str(s["type"])
        dim = MEASUREMENT_DIM.get(type_)
        position = None
        if type_ in POSITIONED_TYPES:
            p = s.get("position", [0.0, 0.0])
            try:
                position = np.array([float(v) for v in p])
            except (TypeError, ValueError):
                position = None
            if position is None or position.shape != (2,):
                raise InputError("%s: sensor %s: position must be [x, y]"
                                 % (path, name))
        sigma = None
        try:
            if "std" in s:
                sigma = np.array([float(v) for v in s["std"]])
            elif "R" in s:
                R = np.array(s["R"], dtype=float)
                if R.ndim != 2 or R.shape[0] != R.shape[1]:
                    raise ValueError("R")
                sigma = np.sqrt(np.diag(R))
        except (TypeError, ValueError):
            raise InputError("%s: sensor %s: std or R is not a list of "
                             "numbers" % (path, name))
        if sigma is not None and dim is not None and len(sigma) != dim:
            raise InputError("%s: sensor %s: a %s needs %d noise values, got "
                             "%d" % (path, name, type_, dim, len(sigma)))
        if sigma is not None and not np.all(sigma > 0):
            raise InputError("%s: sensor %s: std must be positive"
                             % (path, name))
        sensors[name] = Sensor(name, type_, position, sigma,
                               "bias" in s, "scale" in s)
    return Setup(state, sensors)


# --------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------

def measurement_model(sensor, state, x):
    """h(x) for rows x (N x n), or None when it cannot be evaluated here.
    Returns (h: N x dim, angle components)."""
    p = x[:, 0:2]
    if sensor.type == "gnss_position":
        return p.copy(), ()
    if sensor.type in POSITIONED_TYPES:
        d = p - sensor.position
        r = np.hypot(d[:, 0], d[:, 1])
        b = np.arctan2(d[:, 1], d[:, 0])
        if sensor.type == "range":
            return r[:, None], ()
        if sensor.type == "bearing":
            return b[:, None], (0,)
        return np.column_stack([r, b]), (1,)
    if sensor.type == "speed":
        if state == "cv":
            return np.hypot(x[:, 2], x[:, 3])[:, None], ()
        return x[:, 2:3].copy(), ()
    if sensor.type == "yaw_rate" and state == "ct":
        return x[:, 4:5].copy(), ()
    return None


def ellipse_params(P2, k=2.0):
    """Width, height (full axes) and angle (degrees) of the k-sigma ellipse
    of a 2x2 covariance."""
    w, v = np.linalg.eigh(P2)
    w = np.maximum(w, 0.0)
    angle = math.degrees(math.atan2(v[1, 1], v[0, 1]))
    return 2 * k * math.sqrt(w[1]), 2 * k * math.sqrt(w[0]), angle


def derived_quantities(state, x, P):
    """Per state: list of (label, unit, values, sigma or None, is_angle) for
    the error plot's velocity/heading panels (speed and course for cv with
    first-order sigmas)."""
    out = {}
    if state == "cv":
        v1, v2 = x[:, 2], x[:, 3]
        s = np.hypot(v1, v2)
        course = np.arctan2(v2, v1)
        ss = sc = None
        if P is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                Js = np.stack([v1 / s, v2 / s], axis=1)
                Jc = np.stack([-v2 / s ** 2, v1 / s ** 2], axis=1)
            Pv = P[:, 2:4, 2:4]
            ss = np.sqrt(np.einsum("ni,nij,nj->n", Js, Pv, Js))
            sc = np.sqrt(np.einsum("ni,nij,nj->n", Jc, Pv, Jc))
        out["speed"] = (s, ss)
        out["course"] = (course, sc)
    return out


# --------------------------------------------------------------------------
# Plotting
# --------------------------------------------------------------------------

class Plotter:
    def __init__(self, args, plt):
        self.args = args
        self.plt = plt
        self.written = []
        self.figures = []

    def figure(self, name, **kwargs):
        fig = self.plt.figure(figsize=FIGSIZE[name], dpi=self.args.dpi,
                              **kwargs)
        return fig

    def finish(self, fig, name):
        fig.tight_layout()
        if self.args.out_dir is not None:
            path = os.path.join(self.args.out_dir, name + ".png")
            fd, tmp = tempfile.mkstemp(prefix="." + name + ".",
                                       suffix=".png.tmp",
                                       dir=self.args.out_dir)
            os.close(fd)
            try:
                fig.savefig(tmp, format="png", dpi=self.args.dpi)
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(tmp, 0o666 & ~umask)  # mkstemp made it 0600
                os.replace(tmp, path)
            except BaseException:
                try:
                    os.remove(tmp)
                except OSError:
                    pass
                raise
            w, h = FIGSIZE[name]
            self.written.append(path)
            if not self.args.quiet:
                print("wrote %s (%dx%d px)" % (path, round(w * self.args.dpi),
                                               round(h * self.args.dpi)))
        if self.args.show:
            self.figures.append(fig)
        else:
            self.plt.close(fig)


def band(ax, t, center, sigma, color, label=None, alpha=0.2):
    ax.fill_between(t, center - 2 * sigma, center + 2 * sigma, color=color,
                    alpha=alpha, linewidth=0, label=label)


def inside_fraction(e, sigma):
    ok = np.isfinite(e) & np.isfinite(sigma)
    if ok.sum() == 0:
        return float("nan")
    return float(np.mean(np.abs(e[ok]) <= 2 * sigma[ok]))


def rms(e):
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")


def parameter_at(series, name, t):
    s = series.get(name) if series else None
    return None if s is None else s.at(t)


def position_measurements(setup, log, biases, est_t):
    """Position-like points per sensor name: gnss_position (bias-corrected
    when --biases gives the bias) and range_bearing converted to positions
    from the sensor's position. Returns {name: (N x 2, corrected?)}."""
    out = {}
    by_sensor = {}
    for r in log:
        by_sensor.setdefault(r.sensor, []).append(r)
    for name, rows in by_sensor.items():
        sensor = setup.sensors.get(name)
        if sensor is None or sensor.type not in ("gnss_position",
                                                 "range_bearing"):
            continue
        rows = [r for r in rows if len(r.y) == 2]
        if not rows:
            continue
        t = np.array([r.t for r in rows])
        y = np.array([r.y for r in rows])
        bias = parameter_at(biases, name, t)
        scale = parameter_at(biases, name + ":scale", t)
        corrected = bias is not None or scale is not None
        if bias is not None and bias.shape[1] == 2:
            y = y - np.nan_to_num(bias)
        if sensor.type == "gnss_position":
            out[name] = (y, corrected)
        else:
            r = y[:, 0]
            if scale is not None:
                r = r / (1.0 + np.nan_to_num(scale[:, 0]))
            b = y[:, 1]
            out[name] = (sensor.position + np.column_stack(
                [r * np.cos(b), r * np.sin(b)]), corrected)
    return out


def plot_trajectory(pl, state, est, truth, setup, log, biases):
    fig = pl.figure("trajectory")
    ax = fig.add_subplot(1, 1, 1)
    if setup is not None and log:
        colors = ["tab:green", "tab:purple", "tab:olive", "tab:cyan",
                  "tab:brown"]
        meas = position_measurements(setup, log, biases, est.t)
        for i, (name, (pts, corrected)) in enumerate(sorted(meas.items())):
            label = "%s (%s%s)" % (name, setup.sensors[name].type,
                                   ", bias removed" if corrected else "")
            ax.plot(pts[:, 0], pts[:, 1], ".", ms=2.5, alpha=0.5,
                    color=colors[i % len(colors)], label=label, zorder=1)
    if truth is not None and truth.column(0) is not None and \
            truth.column(1) is not None:
        ax.plot(truth.column(0), truth.column(1), "-", color="black", lw=1.0,
                label="truth", zorder=3)
    ax.plot(est.x[:, 0], est.x[:, 1], "-", color="tab:blue", lw=1.2,
            label="estimate", zorder=4)
    ax.plot(est.x[0, 0], est.x[0, 1], "o", color="tab:blue", ms=5, zorder=5)
    if est.P is not None:
        from matplotlib.patches import Ellipse
        every = pl.args.every or max(1, int(math.ceil(len(est.t) / 20.0)))
        shown = [(k,) + ellipse_params(est.P[k, 0:2, 0:2])
                 for k in range(0, len(est.t), every)]
        largest = max(w for _, w, _, _ in shown) / 2
        for i, (k, w, h, angle) in enumerate(shown):
            ax.add_patch(Ellipse(
                (est.x[k, 0], est.x[k, 1]), w, h, angle=angle, fill=False,
                color="tab:red", lw=1.0, zorder=6,
                label=("2σ ellipses every %d states (largest semi-axis "
                       "%.3g m)" % (every, largest)) if i == 0 else None))
    if setup is not None:
        first = True
        for name, s in setup.sensors.items():
            if s.position is None:
                continue
            ax.plot(s.position[0], s.position[1], "^", color="tab:orange",
                    ms=9, mec="black", zorder=7,
                    label="sensor / beacon" if first else None)
            ax.annotate(name, s.position, textcoords="offset points",
                        xytext=(5, 5), fontsize=8, zorder=8)
            first = False
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("p1 (m)")
    ax.set_ylabel("p2 (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title("trajectory (%s, %d states)" % (state, len(est.t)))
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    pl.finish(fig, "trajectory")


def truth_at_estimates(state, est, truth):
    """The truth's columns at the estimate times: dict index -> values."""
    out = {}
    values = interp_columns(est.t, truth.t, truth.x,
                            [truth.columns.index(a)
                             for a in ANGLE_COLUMNS[state]
                             if a in truth.columns])
    for j, idx in enumerate(truth.columns):
        out[idx] = values[:, j]
    return out


def plot_errors(pl, state, est, truth):
    fig = pl.figure("errors")
    tt = truth_at_estimates(state, est, truth)
    names, units = STATE_NAMES[state], STATE_UNITS[state]
    sig = (np.sqrt(np.maximum(np.diagonal(est.P, axis1=1, axis2=2), 0))
           if est.P is not None else None)
    derived = derived_quantities(state, est.x, est.P)

    def panel(pos, label, unit, e, sigma):
        ax = fig.add_subplot(3, 2, pos)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("error (%s)" % unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        if e is None:
            ax.text(0.5, 0.5, "not in the truth", ha="center", va="center",
                    transform=ax.transAxes, color="gray")
            ax.set_xticks([])
            ax.set_yticks([])
            return
        if sigma is not None:
            band(ax, est.t, 0.0, sigma, "tab:blue", "±2σ")
        ax.plot(est.t, e, "-", color="black", lw=0.8, label="error")
        ax.axhline(0.0, color="gray", lw=0.5)
        text = "RMSE %.3g %s" % (rms(e), unit)
        if sigma is not None:
            text += ", %.1f %% inside ±2σ" % (100 * inside_fraction(e, sigma))
        ax.set_title("%s: %s" % (label, text), fontsize=9)
        ax.legend(loc="upper right", fontsize=7)

    def state_error(i):
        if i not in tt:
            return None, None
        e = est.x[:, i] - tt[i]
        if i in ANGLE_COLUMNS[state]:
            e = wrap(e)
        return e, (sig[:, i] if sig is not None else None)

    panels = []
    for i in (0, 1):
        panels.append((names[i] + " (position)", units[i]) + state_error(i))
    if state == "cv":
        for i in (2, 3):
            panels.append((names[i] + " (velocity)", units[i])
                          + state_error(i))
        s, ss = derived["speed"]
        c, sc = derived["course"]
        if 2 in tt and 3 in tt:
            es = s - np.hypot(tt[2], tt[3])
            ec = wrap(c - np.arctan2(tt[3], tt[2]))
        else:
            es = ec = None
        panels.append(("speed |v|", "m/s", es, ss))
        panels.append(("heading (course of v, wrapped)", "rad", ec, sc))
    else:
        panels.append(("v (speed)", "m/s") + state_error(2))
        panels.append(("omega (turn rate)", "rad/s") + state_error(4))
        panels.append(("phi (heading, wrapped)", "rad") + state_error(3))
        e0, _ = state_error(0)
        e1, _ = state_error(1)
        if e0 is not None and e1 is not None:
            en = np.hypot(e0, e1)
            sn = None
            if est.P is not None:
                # The 2-sigma bound of |e|: the major semi-axis, 2 sqrt(lmax).
                sn = np.sqrt(np.linalg.eigvalsh(est.P[:, 0:2, 0:2])[:, 1])
            ax = fig.add_subplot(3, 2, 6)
            ax.plot(est.t, en, "-", color="black", lw=0.8, label="|e|")
            if sn is not None:
                ax.plot(est.t, 2 * sn, "--", color="tab:blue", lw=0.8,
                        label="2σ major axis")
            ax.set_title("position error norm: RMSE %.3g m" % rms(en),
                         fontsize=9)
            ax.set_xlabel("t (s)", fontsize=8)
            ax.set_ylabel("|e| (m)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
    for k, (label, unit, e, sigma) in enumerate(panels):
        panel(k + 1, label, unit, e, sigma)
    fig.suptitle("errors against %s (estimate minus truth)"
                 % os.path.basename(truth.path), fontsize=10)
    pl.finish(fig, "errors")


def nees_series(state, est, truth, indices):
    tt = truth_at_estimates(state, est, truth)
    e = np.column_stack([est.x[:, i] - tt[i] for i in indices])
    for j, i in enumerate(indices):
        if i in ANGLE_COLUMNS[state]:
            e[:, j] = wrap(e[:, j])
    P = est.P[:, indices][:, :, indices]
    nees = np.full(len(est.t), np.nan)
    ok = np.all(np.isfinite(e), axis=1)
    for k in np.nonzero(ok)[0]:
        try:
            nees[k] = float(e[k] @ np.linalg.solve(P[k], e[k]))
        except np.linalg.LinAlgError:
            pass
    return nees


def plot_nees(pl, state, est, truth):
    n = STATE_DIM[state]
    full = [i for i in range(n) if i in truth.columns]
    has_pos = 0 in truth.columns and 1 in truth.columns
    groups = []
    if full and (len(full) > 2 or not has_pos):
        what = ("full state" if len(full) == n else
                "truth's columns " + ",".join(STATE_NAMES[state][i]
                                              for i in full))
        groups.append((what, full))
    if has_pos:
        groups.append(("position", [0, 1]))
    fig = pl.figure("nees")
    for g, (what, idx) in enumerate(groups):
        ax = fig.add_subplot(len(groups), 1, g + 1)
        nees = nees_series(state, est, truth, idx)
        ok = np.isfinite(nees)
        dof = len(idx)
        lo, hi = chi2_quantile(0.025, dof), chi2_quantile(0.975, dof)
        m = int(ok.sum())
        ax.axhspan(lo, hi, color="tab:green", alpha=0.15,
                   label="95 %% band of one state [%.3g, %.3g]" % (lo, hi))
        ax.plot(est.t[ok], nees[ok], "-", color="black", lw=0.7,
                label="NEES")
        ax.axhline(dof, color="tab:green", lw=0.8, ls="--",
                   label="expected %d" % dof)
        title = "NEES of the %s (%d dof)" % (what, dof)
        if m:
            mean = float(np.mean(nees[ok]))
            # The rows are correlated in time: the interval of the mean is
            # that of n_eff independent samples (fgs_evaluate's; docs/
            # formats.md, "Evaluation").
            n_eff = effective_sample_size(nees[ok])
            mlo = chi2_quantile(0.025, n_eff * dof) / n_eff
            mhi = chi2_quantile(0.975, n_eff * dof) / n_eff
            inside = float(np.mean((nees[ok] >= lo) & (nees[ok] <= hi)))
            ax.axhline(mean, color="tab:red", lw=0.8, ls=":",
                       label="mean %.3g" % mean)
            title += (": mean %.3g (95 %% interval of the mean for an "
                      "effective sample size of %.0f of %d states "
                      "[%.3g, %.3g]: %s); %.1f %% of states inside the "
                      "band" % (mean, n_eff, m, mlo, mhi,
                                "inside" if mlo <= mean <= mhi
                                else "outside", 100 * inside))
        # Log scale: over-confidence (large NEES) and under-confidence
        # (NEES near 0) read alike.
        ax.set_yscale("log")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("NEES", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=6, ncol=4, framealpha=0.7)
    pl.finish(fig, "nees")


def plot_biases(pl, series, true_values, est):
    items = []
    for name in sorted(series):
        s = series[name]
        for j in range(s.value.shape[1]):
            items.append((s, j))
    fig = pl.figure("biases")
    cols = 1 if len(items) <= 3 else 2
    rows = int(math.ceil(len(items) / float(cols)))
    span = (est.t[0], est.t[-1]) if est is not None else None
    for k, (s, j) in enumerate(items):
        ax = fig.add_subplot(rows, cols, k + 1)
        v = s.value[:, j]
        sd = np.sqrt(np.maximum(s.cov[:, j, j], 0))
        is_scale = s.name.endswith(":scale")
        what = ("scale k of %s" % s.name[:-6]) if is_scale else \
            ("bias of %s" % s.name)
        if s.value.shape[1] > 1:
            what += " [%d]" % (j + 1)
        if len(s.t) == 1:
            t0, t1 = span if span is not None else (s.t[0], s.t[0] + 1.0)
            tt = np.array([t0, t1])
            band(ax, tt, np.full(2, v[0]), np.full(2, sd[0]), "tab:blue",
                 "±2σ")
            ax.plot(tt, [v[0]] * 2, "-", color="tab:blue", label="constant")
            title = "%s: %.4g ± %.2g (1σ)" % (what, v[0], sd[0])
        else:
            band(ax, s.t, v, sd, "tab:blue", "±2σ")
            ax.plot(s.t, v, "-", color="tab:blue", lw=0.9, label="estimate")
            title = "%s: random walk, last %.4g ± %.2g (1σ)" % (what, v[-1],
                                                              sd[-1])
        truev = true_values.get(s.name) if true_values else None
        if truev is not None:
            if j < len(truev):
                ax.axhline(truev[j], color="black", ls="--", lw=1.0,
                           label="true %.4g" % truev[j])
                e = v - truev[j]
                title += ", error %.2g σ" % (e[-1] / sd[-1]) \
                    if sd[-1] > 0 else ""
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("k" if is_scale else "value", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    pl.finish(fig, "biases")


def plot_window(pl, state, filt, lagged, truth):
    fig = pl.figure("window")
    use_truth = truth is not None and 0 in truth.columns and \
        1 in truth.columns
    axes = {}
    for col, (label, est) in enumerate((("filtered", filt),
                                        ("lagged", lagged))):
        tt = truth_at_estimates(state, est, truth) if use_truth else None
        for i in (0, 1):
            share = axes.get(i)
            ax = fig.add_subplot(2, 2, 2 * i + col + 1, sharey=share,
                                 sharex=axes.get("x"))
            axes.setdefault(i, ax)
            axes.setdefault("x", ax)
            sd = (np.sqrt(np.maximum(est.P[:, i, i], 0))
                  if est.P is not None else None)
            name = STATE_NAMES[state][i]
            if use_truth:
                e = est.x[:, i] - tt[i]
                if sd is not None:
                    band(ax, est.t, 0.0, sd, "tab:blue", "±2σ")
                ax.plot(est.t, e, "-", color="black", lw=0.7, label="error")
                ax.axhline(0.0, color="gray", lw=0.5)
                title = "%s: %s error, RMSE %.3g m" % (label, name, rms(e))
                if sd is not None:
                    title += ", %.1f %% inside ±2σ, median 2σ %.3g m" % (
                        100 * inside_fraction(e, sd), 2 * np.median(sd))
                ax.set_ylabel("%s error (m)" % name, fontsize=8)
            else:
                if sd is not None:
                    band(ax, est.t, est.x[:, i], sd, "tab:blue", "±2σ")
                ax.plot(est.t, est.x[:, i], "-", color="tab:blue", lw=0.8,
                        label=label)
                title = "%s: %s" % (label, name)
                if sd is not None:
                    title += ", median 2σ %.3g m" % (2 * np.median(sd))
                ax.set_ylabel("%s (m)" % name, fontsize=8)
            ax.set_title(title, fontsize=8)
            ax.set_xlabel("t (s)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
    fig.suptitle("filtered (%s) vs lagged (%s)"
                 % (os.path.basename(filt.path),
                    os.path.basename(lagged.path)), fontsize=10)
    pl.finish(fig, "window")


def residual_panels(state, est, setup, log, biases):
    """[(title, normalised residuals)] for every sensor and component that
    can be evaluated here."""
    by_sensor = {}
    for r in log:
        by_sensor.setdefault(r.sensor, []).append(r)
    panels = []
    skipped = []
    for name, sensor in setup.sensors.items():
        rows = by_sensor.get(name)
        if not rows:
            continue
        if sensor.sigma is None:
            skipped.append(name + " (no std or R)")
            continue
        dim = MEASUREMENT_DIM.get(sensor.type)
        rows = [r for r in rows if len(r.y) == dim]
        t = np.array([r.t for r in rows])
        x = interp_columns(t, est.t, est.x, ANGLE_COLUMNS[state])
        model = measurement_model(sensor, state, x)
        if model is None:
            skipped.append("%s (%s)" % (name, sensor.type))
            continue
        h, angles = model
        y = np.array([r.y for r in rows])
        bias = parameter_at(biases, name, t)
        scale = parameter_at(biases, name + ":scale", t)
        applied = []
        if scale is not None:
            h = (1.0 + scale[:, 0:1]) * h
            applied.append("scale")
        if bias is not None and bias.shape[1] == h.shape[1]:
            h = h + bias
            applied.append("bias")
        missing = []
        if sensor.has_bias and bias is None:
            missing.append("bias")
        if sensor.has_scale and scale is None:
            missing.append("scale")
        r = y - h
        for j in angles:
            r[:, j] = wrap(r[:, j])
        z = r / sensor.sigma
        for j in range(z.shape[1]):
            zj = z[:, j]
            zj = zj[np.isfinite(zj)]
            label = "%s (%s)" % (name, sensor.type)
            if z.shape[1] > 1:
                label += " [%d]" % (j + 1)
            if applied:
                label += ", %s applied" % "+".join(applied)
            if missing:
                label += ", %s NOT applied" % "+".join(missing)
            panels.append((label, zj))
    return panels, skipped


def plot_residuals(pl, state, est, setup, log, biases):
    panels, skipped = residual_panels(state, est, setup, log, biases)
    if skipped and not pl.args.quiet:
        print("residuals: skipped %s" % ", ".join(skipped))
    if not panels:
        return False
    fig = pl.figure("residuals")
    cols = int(math.ceil(math.sqrt(len(panels))))
    rows = int(math.ceil(len(panels) / float(cols)))
    grid = np.linspace(-5, 5, 401)
    pdf = np.exp(-0.5 * grid ** 2) / math.sqrt(2 * math.pi)
    for k, (label, z) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, k + 1)
        lim = 5.0
        inside = z[np.abs(z) <= lim]
        if len(inside):
            # A density over all rows: rows beyond the limits count in the
            # normalisation, so a heavy tail shows as missing area.
            bins = max(10, min(60, int(1.5 * math.sqrt(len(z)))))
            width = 2 * lim / bins
            ax.hist(inside, bins=bins, range=(-lim, lim), color="tab:blue",
                    alpha=0.6, label="residuals",
                    weights=np.full(len(inside), 1.0 / (len(z) * width)))
        ax.plot(grid, pdf, "-", color="black", lw=1.0, label="N(0,1)")
        out = len(z) - len(inside)
        ax.set_title("%s\nn %d, mean %.2f, std %.2f%s" % (
            label, len(z), np.mean(z) if len(z) else float("nan"),
            np.std(z) if len(z) else float("nan"),
            ", %d beyond ±%g" % (out, lim) if out else ""), fontsize=7)
        ax.set_xlim(-lim, lim)
        ax.set_xlabel("(y - h(x)) / σ", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(loc="upper right", fontsize=6)
    fig.suptitle("normalised residuals (y - h(x)) / σ at the estimates, "
                 "the state interpolated to each row time (a smoother's "
                 "residuals are narrower than N(0,1) where its fit uses "
                 "up many degrees of freedom)", fontsize=8)
    pl.finish(fig, "residuals")
    return True


# --------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------

class OneLineParser(argparse.ArgumentParser):
    """Flag errors as one line, like every fgs program."""

    def error(self, message):
        self.exit(2, "%s: error: %s (see --help)\n" % (PROG, message))


def parse_args(argv):
    p = OneLineParser(
        prog=PROG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__,
        epilog="example:\n  /usr/bin/python3 tools/plot_fgs.py "
               "--setup=data/radar/setup.yaml --log=data/radar/log.csv \\\n"
               "    --estimates=est.csv --truth=data/radar/truth.csv "
               "--biases=biases.csv --out_dir=plots")
    p.add_argument("--setup", help="sensor setup (YAML): the state type, "
                   "sensor types, positions and noise")
    p.add_argument("--estimates", required=True,
                   help="estimates (CSV t,x1..xn,P11,P12,..,Pnn, as "
                   "fgs_smooth --out writes; with --lagged: the filtered "
                   "estimates of fgs_window --out)")
    p.add_argument("--truth", help="truth (CSV t,x1..xn or a subset of the "
                   "columns, e.g. t,x1,x2); interpolated to the estimate "
                   "times")
    p.add_argument("--log", help="measurement log (CSV t,sensor,y1[,y2])")
    p.add_argument("--biases", help="biases and scales (CSV of fgs_smooth "
                   "--biases_out: t,sensor,s1..,P11..; 'NAME:scale' rows are "
                   "scales)")
    p.add_argument("--true_values", help="true biases and scales: lines "
                   "'SENSOR.bias v1 [v2]' and 'SENSOR.scale k' (or "
                   "fgs_simulate's 'true bias SENSOR: v1 [v2]' lines)")
    p.add_argument("--lagged", help="the lagged estimates of a window "
                   "(fgs_window --lagged_out), shown beside --estimates")
    p.add_argument("--every", type=int, default=0, metavar="K",
                   help="a covariance ellipse every K states (default: about "
                   "20 ellipses)")
    p.add_argument("--out_dir", metavar="DIR",
                   help="write the PNGs into DIR (created if missing; "
                   "default: the current directory unless --show)")
    p.add_argument("--show", action="store_true",
                   help="open the figures in a window (writes files only "
                   "with --out_dir)")
    p.add_argument("--dpi", type=float, default=100.0,
                   help="pixels per inch of the PNGs (default 100)")
    p.add_argument("--only", metavar="NAMES",
                   help="write only these plots, comma separated (e.g. "
                   "trajectory,errors; names as the PNGs without .png)")
    p.add_argument("--quiet", action="store_true",
                   help="no 'wrote ...' lines")
    args = p.parse_args(argv)
    if args.every < 0:
        p.error("--every must be >= 1")
    if not (10 <= args.dpi <= 1000):
        p.error("--dpi must be in 10..1000")
    if args.out_dir is None and not args.show:
        args.out_dir = "."
    if args.only is not None:
        args.only = set(x.strip() for x in args.only.split(",") if x.strip())
        unknown = sorted(args.only - set(FIGSIZE))
        if unknown or not args.only:
            p.error("--only: unknown plot %s (plots: %s)" % (
                ",".join(unknown) or "''", ",".join(sorted(FIGSIZE))))
    return args


def main(argv):
    args = parse_args(argv)
    try:
        setup = read_setup(args.setup) if args.setup else None
        est = read_state_table(args.estimates, estimates=True)
        n = len(est.columns)
        if setup is not None:
            state = setup.state
            if STATE_DIM[state] != n:
                raise InputError("%s: %d state columns, but the setup %s "
                                 "has state %s (%d)" % (
                                     args.estimates, n, args.setup, state,
                                     STATE_DIM[state]))
        else:
            state = {4: "cv", 5: "ct"}.get(n)
            if state is None:
                raise InputError("%s: %d state columns; cv has 4, ct 5"
                                 % (args.estimates, n))
        truth = read_state_table(args.truth, False) if args.truth else None
        if truth is not None and max(truth.columns) >= n:
            raise InputError("%s: column x%d, but the state has %d"
                             % (args.truth, max(truth.columns) + 1, n))
        log = read_log(args.log) if args.log else None
        biases = read_biases(args.biases) if args.biases else None
        true_values = (read_true_values(args.true_values)
                       if args.true_values else None)
        lagged = (read_state_table(args.lagged, estimates=True)
                  if args.lagged else None)
        if lagged is not None and len(lagged.columns) != n:
            raise InputError("%s: %d state columns, the estimates %d"
                             % (args.lagged, len(lagged.columns), n))
        if log is not None and setup is not None:
            for r in log:
                s = setup.sensors.get(r.sensor)
                if s is None:
                    raise InputError("%s:%d: sensor '%s' is not in %s"
                                     % (args.log, r.line, r.sensor,
                                        args.setup))
                if s.type in MEASUREMENT_DIM and \
                        len(r.y) != MEASUREMENT_DIM[s.type]:
                    raise InputError("%s:%d: a %s row needs %d values, got "
                                     "%d" % (args.log, r.line, s.type,
                                             MEASUREMENT_DIM[s.type],
                                             len(r.y)))
    except InputError as e:
        fail(str(e))

    if args.out_dir is not None:
        try:
            os.makedirs(args.out_dir, exist_ok=True)
        except OSError as e:
            fail("--out_dir %s: %s" % (args.out_dir, e.strerror))
        if not os.access(args.out_dir, os.W_OK):
            fail("--out_dir %s: cannot write there" % args.out_dir)

    import matplotlib
    if not args.show:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pl = Plotter(args, plt)

    def wanted(name):
        return args.only is None or name in args.only

    try:
        if wanted("trajectory"):
            plot_trajectory(pl, state, est, truth, setup, log, biases)
        if truth is not None and wanted("errors"):
            plot_errors(pl, state, est, truth)
        if truth is not None and wanted("nees"):
            if est.P is not None:
                plot_nees(pl, state, est, truth)
            else:
                warn("no covariances in %s: no nees.png" % args.estimates)
        if biases is not None and wanted("biases"):
            if biases:
                plot_biases(pl, biases, true_values, est)
            else:
                warn("%s has no rows: no biases.png" % args.biases)
        if lagged is not None and wanted("window"):
            plot_window(pl, state, est, lagged, truth)
        if log is not None and wanted("residuals"):
            if setup is None:
                warn("--log without --setup: no residuals.png")
            elif not plot_residuals(pl, state, est, setup, log, biases):
                warn("no sensor in %s has a model evaluated here: no "
                     "residuals.png" % args.log)
    except OSError as e:
        fail("writing a plot: %s" % e)
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
