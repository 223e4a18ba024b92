"""Path metrics of branch-tip motion [issue 8, §2]: how tortuous a motion path is.

Definitions follow the movement-ecology literature as the trajr package collects it
(McLean & Skowron Volponi 2018); the code is ours. A path is (n, d) positions, m, at
times t (n,) s. Length metrics use the full 3D path; turning-angle metrics are planar
and are computed on the path projected onto the plane normal to the mean wind, after
resampling to a constant step length (they are defined for constant steps).

- straightness D/L and tortuosity L/D: chord over path length, and its inverse;
- sinuosity (Bovet & Benhamou 1988): S = 1.18 sigma / sqrt(q), sigma the s.d. of the
  turning angles (rad), q the step length;
- corrected sinuosity (Benhamou 2004, eq. 8): S = 2 [p ((1 + c) / (1 - c) + b^2)]^(-1/2)
  with p the mean step length, c the mean cosine of the turning angles and b the
  coefficient of variation of the step lengths (0 after resampling);
- E-max (Cheung, Zhang, Stricker & Srinivasan 2007): Emax-a = beta / (1 - beta),
  beta the mean cosine of the turning angles (dimensionless); Emax-b = Emax-a x mean
  step length (m);
- fractal dimension by the divider method: the path length L(s) measured with dividers
  of size s over a range of s; D = 1 - slope of log L against log s;
- directional change (Kitamura & Imafuku 2015): turning angle / time between the
  steps, deg/s, mean and s.d. over the raw path (not resampled; planar);
- direction autocorrelation: C(lag) = mean cos of the angle between step directions
  lag steps apart (resampled, planar); its first local minimum (lag in m) marks the
  path's characteristic wavelength (NaN when C has none);
- band speed: the RMS of the path's velocity in a frequency band (`band_speed`; the
  noise band by default), m/s.
"""

import numpy as np
from numba import njit


def path_length(path: np.ndarray) -> float:
    """Sum of step lengths, m."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def straightness(path: np.ndarray) -> float:
    """D / L in [0, 1] (1: a straight line); NaN for a path that does not move."""
    length = path_length(path)
    if length <= 0.0:
        return float("nan")
    return float(np.linalg.norm(path[-1] - path[0]) / length)


def resample(path: np.ndarray, step: float) -> np.ndarray:
    """Points at constant arc-length spacing `step` along the polyline (its first point,
    then every `step` m; the remainder under one step is dropped). (k, d)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] < step:
        return path[:1].copy()
    targets = np.arange(0.0, arc[-1] + 1e-12 * arc[-1], step)
    return np.column_stack([np.interp(targets, arc, path[:, c]) for c in range(path.shape[1])])


@njit(cache=True)
def divider_length(path, size):
    """Length measured by walking dividers of `size` along the path: from the current
    point to the point of the polyline, after it, at distance `size`; plus the last
    partial step. path (n, d) float64 m; returns m."""
    n, d = path.shape
    current = path[0].copy()
    total = 0.0
    i = 0  # the current point lies on segment (i, i + 1)
    while True:
        j = i + 1
        while j < n and np.sqrt(np.sum((path[j] - current) ** 2)) < size:
            j += 1
        if j >= n:
            return total + np.sqrt(np.sum((path[n - 1] - current) ** 2))
        # the point on segment (j - 1, j) at distance `size` from `current`
        a = path[j - 1]
        ab = path[j] - a
        ac = a - current
        qa = np.sum(ab * ab)
        qb = 2.0 * np.sum(ab * ac)
        qc = np.sum(ac * ac) - size * size
        root = 1.0
        if qa > 0.0:
            root = (-qb + np.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
        current = a + min(max(root, 0.0), 1.0) * ab
        total += size
        i = j - 1


def fractal_dimension(path: np.ndarray, sizes: np.ndarray) -> float:
    """Divider-method fractal dimension over divider sizes (m), 1 - slope of log L(s)."""
    path = np.ascontiguousarray(path, dtype=np.float64)
    lengths = np.array([divider_length(path, float(s)) for s in sizes])
    ok = lengths > 0
    if ok.sum() < 2:
        return float("nan")
    slope = np.polyfit(np.log(sizes[ok]), np.log(lengths[ok]), 1)[0]
    return float(1.0 - slope)


def turning_angles(planar: np.ndarray) -> np.ndarray:
    """Signed angles (rad, in (-pi, pi]) between consecutive steps of a 2D path."""
    steps = np.diff(planar, axis=0)
    heading = np.arctan2(steps[:, 1], steps[:, 0])
    return np.angle(np.exp(1j * np.diff(heading)))


def direction_autocorrelation(planar: np.ndarray, max_lag: int) -> np.ndarray:
    """C(lag) for lag = 1..max_lag of a constant-step 2D path, (max_lag,)."""
    steps = np.diff(planar, axis=0)
    unit = steps / np.maximum(np.linalg.norm(steps, axis=1, keepdims=True), 1e-300)
    out = np.full(max_lag, np.nan)
    for lag in range(1, min(max_lag, len(unit) - 1) + 1):
        out[lag - 1] = float(np.mean(np.sum(unit[lag:] * unit[:-lag], axis=1)))
    return out


def project(path: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """(n, 2): the path projected onto the plane normal to the wind direction (3,),
    in an orthonormal basis of that plane (the second axis as near +z as can be)."""
    w = np.asarray(wind, dtype=np.float64)
    w = w / np.linalg.norm(w)
    up = np.array([0.0, 0.0, 1.0])
    if abs(w @ up) > 0.99:
        up = np.array([0.0, 1.0, 0.0])
    v = up - (up @ w) * w
    v /= np.linalg.norm(v)
    u = np.cross(v, w)
    return np.column_stack([path @ u, path @ v])


#: m: paths shorter than this get no shape metrics (NaN). Caches store float32
#: positions (~1 um at 10 m), so a still tip's path is round-off, not motion.
MIN_LENGTH = 1e-3


def path_metrics(
    path: np.ndarray,
    t: np.ndarray,
    wind=(1.0, 0.0, 0.0),
    step: float | None = None,
    min_length: float = MIN_LENGTH,
) -> dict[str, float]:
    """Every metric of the module docstring for one path (n, 3) m at times t (n,) s.

    step: the resampling step, m (default: the median raw step length, so the
    resampled path has about as many points as the raw one). Paths shorter than
    min_length (m) get only their length and chord.
    """
    raw_steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    length = float(raw_steps.sum())
    out = {
        "length": length,
        "chord": float(np.linalg.norm(path[-1] - path[0])),
        "straightness": straightness(path),
    }
    out["tortuosity"] = 1.0 / out["straightness"] if out["straightness"] > 0 else float("nan")
    moving = raw_steps[raw_steps > 0]
    names = ("sinuosity", "sinuosity_corrected", "emax_a", "emax_b", "fractal_dimension")
    names += ("dc_mean", "dc_sd", "autocorrelation_wavelength")
    if length < min_length:  # a still tip: its shape is the storage's round-off
        out["straightness"] = out["tortuosity"] = float("nan")
        out.update({k: float("nan") for k in names})
        return out
    if moving.size < 4:
        out.update({k: float("nan") for k in names})
        return out
    q = float(np.median(moving)) if step is None else float(step)
    planar = project(path, np.asarray(wind))
    even = resample(planar, q)
    if len(even) < 4:
        out.update({k: float("nan") for k in names})
        return out
    angles = turning_angles(even)
    c = float(np.mean(np.cos(angles)))
    out["sinuosity"] = float(1.18 * np.std(angles) / np.sqrt(q))
    # a path that never turns (c = 1) has no sinuosity and an unbounded E-max
    straight = c >= 1.0 - 1e-15
    out["sinuosity_corrected"] = 0.0 if straight else float(2.0 / np.sqrt(q * (1 + c) / (1 - c)))
    out["emax_a"] = float("inf") if straight else c / (1.0 - c)
    out["emax_b"] = out["emax_a"] * q
    sizes = q * np.geomspace(1.0, 8.0, 6)
    out["fractal_dimension"] = fractal_dimension(path, sizes)
    # directional change on the raw planar path: turning angle / time of the two steps
    raw_planar = planar[np.concatenate([[True], raw_steps > 0])]
    raw_t = np.asarray(t)[np.concatenate([[True], raw_steps > 0])]
    turn = np.degrees(np.abs(turning_angles(raw_planar)))
    dt = (raw_t[2:] - raw_t[:-2]) / 2.0
    dc = turn / np.maximum(dt, 1e-12)
    out["dc_mean"], out["dc_sd"] = float(np.mean(dc)), float(np.std(dc))
    auto = direction_autocorrelation(even, max_lag=max(2, min(200, len(even) // 4)))
    inner = np.flatnonzero((auto[1:-1] < auto[:-2]) & (auto[1:-1] < auto[2:]))
    out["autocorrelation_wavelength"] = float((inner[0] + 2) * q) if inner.size else float("nan")
    return out


def band_speed(path: np.ndarray, t: np.ndarray, low: float, high: float) -> float:
    """RMS speed of a path in the frequency band [low, high] Hz, m/s [issue 19: the
    tips' velocity spectrum in the noise band, Selino 2011 Fig. 4.3].

    The velocity (finite differences of path (n, 3) m at times t (n,) s, even steps
    taken as their median) has its mean removed and a Hann window applied; its one-sided
    periodogram, normalised so that it sums to the variance (the window's power
    divided out), is summed over the band (clipped at the Nyquist frequency) and over
    the three components. NaN for fewer than 16 samples or a band above Nyquist.
    """
    if len(t) < 17:
        return float("nan")
    h = float(np.median(np.diff(t)))
    velocity = np.diff(path, axis=0) / h
    velocity = velocity - velocity.mean(axis=0)
    n = len(velocity)
    window = np.hanning(n)
    spectrum = np.abs(np.fft.rfft(velocity * window[:, None], axis=0)) ** 2
    spectrum[1:] *= 2.0  # one-sided: the negative frequencies' share
    if n % 2 == 0:
        spectrum[-1] /= 2.0  # the Nyquist bin has no mirror
    frequency = np.fft.rfftfreq(n, h)
    top = min(high, 0.5 / h)
    band = (frequency >= low) & (frequency <= top)
    if low >= top or not band.any():
        return float("nan")
    variance = spectrum[band].sum() / (n * np.sum(window**2))
    return float(np.sqrt(variance))


def summarise(values: np.ndarray, seed: int = 0, resamples: int = 2000) -> dict[str, float]:
    """Median, quartiles and a bootstrap 95% interval of the median of finite values."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = float("nan")
        return {"n": 0, "median": nan, "q1": nan, "q3": nan, "ci_low": nan, "ci_high": nan}
    rng = np.random.default_rng(seed)
    boot = np.median(rng.choice(v, size=(resamples, v.size), replace=True), axis=1)
    return {
        "n": int(v.size),
        "median": float(np.median(v)),
        "q1": float(np.percentile(v, 25)),
        "q3": float(np.percentile(v, 75)),
        "ci_low": float(np.percentile(boot, 2.5)),
        "ci_high": float(np.percentile(boot, 97.5)),
    }
