"""`make validate`: run the validation cases and regenerate validation/report.md.

Each case computes one of treewind's figures, compares it with its reference (a value or
a band from the source named in the table) and draws a plot. The cases and the test
suite take the same measures from the package (`treewind.physics.noise.band_spectrum`,
`treewind.analysis.signals`, the reference cantilever of `treewind.trees.reference`), so
the report and the tests measure the same thing.

    python validation/run.py            # the fast cases (about 8 minutes)
    python validation/run.py --slow     # and the slow ones (canopy, coupled runs: hours)
    python validation/run.py --slow --reuse   # keep complete runs of out/validation/
    python validation/run.py --only canopy_les,demo_wake   # just these cases

Each case's rows are kept in validation/results/<case>.json with when, on which machine
and at which commit they were made, and validation/report.md is made again from every
case's latest results after any run: a fast run keeps the slow cases' rows, `--only`
updates its own. The report is written, never hand-edited: validation/report.md and
validation/*.png.
"""

import argparse
import datetime
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from treewind.machine import describe as describe_machine

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: each case's latest rows, one JSON file a case (`record_case`)
RESULTS = HERE / "results"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, name: str) -> str:
    from treewind.io.atomic import atomic_path

    with atomic_path(HERE / name) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    _pyplot().close(fig)
    return name


def row(quantity, value, reference, source, passed, plot=None, fmt="{:.4g}"):
    return {
        "quantity": quantity,
        "value": fmt.format(value) if isinstance(value, float | np.floating) else str(value),
        "reference": reference,
        "source": source,
        "pass": None if passed is None else bool(passed),  # None: not applicable
        "plot": plot,
    }


# --- fast cases -----------------------------------------------------------------------


def noise_spectrum():
    from treewind.parameters import default_noise_parameters
    from treewind.physics.noise import (
        band_spectrum,
        band_variance,
        build_noise_texture,
        secant_slope,
        synthesize_complex_field,
    )

    params = default_noise_parameters(size=512, fps=24.0, min_freq=1.6, max_freq=7.0, seed=0)
    tex = build_noise_texture(params)
    f, density = band_spectrum(params, tex)
    slope = np.polyfit(np.log(f), np.log(density), 1)[0]
    expected = secant_slope(params)
    variance = synthesize_complex_field(params).real.var(axis=(1, 2)).mean()
    ratio = variance / band_variance(params)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.loglog(f, density, "o-", label="texture (radial 2D density)")
    ax.loglog(f, density[0] * (f / f[0]) ** expected, "--", label=f"secant slope {expected:.3f}")
    ax.set_xlabel("f (Hz)")
    ax.set_ylabel("density")
    ax.legend()
    plot = _save(fig, "noise_spectrum.png")
    return [
        row("noise spectral slope, 1.6-7 Hz", slope, f"{expected:.3f} +- 0.05 (secant of P_v)",
            "Selino 2011 eq. 3.9 (Simiu & Scanlan)", abs(slope - expected) <= 0.05, plot),
        row("noise band variance / integral of P_v", ratio, "1 +- 0.10",
            "Selino 2011 eq. 3.9", abs(ratio - 1) <= 0.10, plot),
    ]  # fmt: skip


def k_epsilon_decay():
    from treewind.kernels.turbulence import advance_k_eps
    from treewind.parameters import default_tke_parameters
    from treewind.physics.turbulence import PRODUCTION_THRESHOLD

    p = default_tke_parameters()
    N = p.decay_exponent
    k0, eps0 = 0.5, 0.05
    t0 = N * k0 / eps0
    dt = 0.05 * t0
    # decay without production (Q = 0), floors far below: 2000 steps of the kernel
    tke, path = np.array([[k0, eps0]]), [np.array([k0, eps0])]
    for _ in range(2000):
        advance_k_eps(tke, np.zeros(1), dt, p.c_mu, p.c_eps1, p.c_eps2, 1e-300, 1e-300,
                      PRODUCTION_THRESHOLD)  # fmt: skip
        path.append(tke[0].copy())
    path = np.array(path)
    t = dt * np.arange(len(path))
    window = (t >= 10 * t0) & (t <= 100 * t0)
    n = -np.polyfit(np.log1p(t[window] / t0), np.log(path[window, 0]), 1)[0]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.loglog(1 + t / t0, path[:, 0], label="treewind")
    ax.loglog(1 + t / t0, k0 * (1 + t / t0) ** -N, "--", label="k0 (1 + t/t0)^-n")
    ax.set_xlabel("1 + t / t0")
    ax.set_ylabel("k (m²/s²)")
    ax.legend()
    plot = _save(fig, "k_epsilon_decay.png")
    return [row("k-epsilon decay exponent n (10-100 t0)", n, "1.087 +- 0.01 (1/(C_eps2-1))",
                "Selino 2011 eqs. 3.6-3.8; Pope 2000", abs(n - 1.087) <= 0.01, plot)]  # fmt: skip


def cantilever():
    from treewind.analysis.signals import zero_crossing_frequency
    from treewind.parameters import default_branch_parameters
    from treewind.physics.branches import BranchDynamics, build_forest
    from treewind.state import Stand
    from treewind.trees.reference import F1
    from treewind.trees.reference import cantilever as reference_cantilever

    def dynamics(zeta=0.0):
        """The reference cantilever's chain, leafless, damping ratio zeta."""
        stand = Stand(trees=[reference_cantilever()], position=np.zeros((1, 3)),
                      rotation=np.zeros(1))  # fmt: skip
        params = default_branch_parameters(damping_ratio=zeta, leaf_mass_per_area=0.0)
        return BranchDynamics(build_forest(stand, params), params.model)

    def tip_history(dyn, steps, h):
        """(steps, 3) m: the tip after each of `steps` unloaded steps of h seconds."""
        zero = np.zeros((dyn.forest.segment_count, 3))
        out = np.empty((steps, 3))
        for s in range(steps):
            dyn.step(zero, zero, h)
            out[s] = dyn.tip()[-1]
        return out

    dyn = dynamics()
    dyn.joint_velocity[:, 0] = 1e-4
    h = 1 / 200
    tip = tip_history(dyn, int(12 / F1 / h), h)
    f1 = zero_crossing_frequency(tip[:, 1], h)
    zeta = 0.05
    dyn = dynamics(zeta=zeta)
    dyn.joint_velocity[:, 0] = 1e-4
    decay = tip_history(dyn, int(10 / F1 / h), h)[:, 1]
    y = decay[int(1.5 / F1 / h) :]
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > 0)) + 1
    delta = np.log(y[peaks][0] / y[peaks][-1]) / (len(peaks) - 1)
    measured = delta / np.sqrt(4 * np.pi**2 + delta**2)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.plot(np.arange(len(decay)) * h, decay * 1e3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("tip displacement (mm)")
    ax.set_title(f"free decay, zeta = {zeta}")
    plot = _save(fig, "cantilever.png")
    return [
        row("cantilever first frequency / Euler-Bernoulli", f1 / F1, "1 +- 0.01",
            "Euler-Bernoulli beam, 1.8751^2", abs(f1 / F1 - 1) <= 0.01, plot),
        row("cantilever damping ratio (log decrement)", measured, f"{zeta} +- 5%",
            "the configured ratio", abs(measured / zeta - 1) <= 0.05, plot),
    ]  # fmt: skip


def demo_tree_frequency():
    from treewind.config import load_config
    from treewind.parameters import branch_parameters
    from treewind.physics.branches import build_forest
    from treewind.scene import build_stand
    from treewind.trees.measures import height

    config = load_config(ROOT / "configs" / "demo.yaml")
    stand = build_stand(config)
    b = config.branches
    forest = build_forest(stand, branch_parameters(b))
    lowest = float(forest.first_frequency[0])
    tall = float(height(stand.trees[0]))
    from treewind.physics.branches import BranchDynamics

    h = 1 / 240
    zero = np.zeros((forest.segment_count, 3))
    # 1. whole-tree sway: kick the trunk's joints, follow the trunk top for 10 s
    dyn = BranchDynamics(forest, b.model)
    trunk = np.flatnonzero(stand.trees[0].segment_order == 0)
    dyn.joint_velocity[trunk, 0] = 1e-3
    steps = 2400
    y = np.empty(steps)
    for s in range(steps):
        dyn.step(zero, dyn.base.copy(), h)
        y[s] = dyn.base[trunk[-1], 1]
    y -= y.mean()
    spectrum = np.abs(np.fft.rfft(y * np.hanning(steps)))
    freq = np.fft.rfftfreq(steps, h)
    band = (freq >= 0.2) & (freq <= 6.0)
    f_sway = float(freq[band][np.argmax(spectrum[band])])
    # 2. the lowest mode: release the crown from its deflection under a sideways load
    #    (2 s ramp, 2 s hold) and follow the mass-weighted projection on that shape
    dyn = BranchDynamics(forest, b.model)
    rest = dyn.base.copy()
    load = np.zeros_like(zero)
    load[:, 0] = forest.mass
    for s in range(int(4 / h)):
        dyn.step(load * min(1.0, s * h / 2), dyn.base.copy(), h)
    shape = dyn.base - rest
    weight = forest.mass[:, None] * shape
    modal = np.empty(int(8 / h))
    for s in range(modal.size):
        dyn.step(zero, dyn.base.copy(), h)
        modal[s] = np.sum(weight * (dyn.base - rest)) / np.sum(weight * shape)
    up = np.flatnonzero((modal[:-1] < 0) & (modal[1:] >= 0))
    f_release = float(1.0 / np.mean(np.diff(up)) / h)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.semilogy(freq[1:], spectrum[1:], label="trunk top after a trunk kick")
    ax.axvspan(0.42, 0.79, color="0.85", label="Jackson et al. 2021, quartiles of its size")
    ax.axvline(lowest, ls="--", label=f"lowest mode (inverse iteration) {lowest:.2f} Hz")
    ax.set_xlim(0, 6)
    ax.set_xlabel("f (Hz)")
    ax.set_ylabel("trunk-top displacement spectrum")
    ax.legend(fontsize=8)
    plot = _save(fig, "demo_tree_sway.png")
    # the field band of its size class [VALIDATION.md, Trees: open-grown broadleaves of
    # 11.8 m / DBH 0.265 m]; the earlier 0.09-0.27 Hz was for 12-56 m trees (issue 32)
    band_text = "0.42-0.79 Hz (quartiles; open-grown broadleaves 11.8 m, DBH 0.265 m)"
    return [
        row(f"demo aspen ({tall:.1f} m): trunk sway frequency (free vibration), Hz", f_sway,
            band_text, "Jackson et al. 2021 data synthesis", 0.42 <= f_sway <= 0.79, plot),
        row("demo aspen: lowest mode, inverse iteration (sets the damping) / free release",
            lowest / f_release, "1 +- 0.03", "the model's own free vibration",
            abs(lowest / f_release - 1) <= 0.03, plot),
    ]  # fmt: skip


def surface_layer():
    from surface_layer import surface_layer as run

    z, u, k, u_log, k_log, ustar = run(duration=60.0)
    above = z >= 2.0  # from two cells up (1 m cells)
    du = float(np.max(np.abs(u[above] / u_log[above] - 1)))
    dk = float(np.max(np.abs(k[above] / k_log[above] - 1)))
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(7.5, 3.8), sharey=True)
    left.semilogy(u, z, "o", label="treewind, 50-60 s")
    left.semilogy(u_log, z, "k--", label="log law")
    left.set_xlabel("u (m/s)")
    left.set_ylabel("z (m)")
    left.legend(fontsize=8)
    right.plot(k / ustar**2, z, "o")
    right.axvline(1 / np.sqrt(0.09), color="k", ls="--", label="u*^2 / sqrt(C_mu)")
    right.set_xlabel("k / u*^2")
    right.legend(fontsize=8)
    plot = _save(fig, "surface_layer.png")
    src = "Richards & Hoxey 1993 (the k-epsilon equilibrium of the neutral surface layer)"
    return [
        row("empty box, 60 s: largest |u / u_log - 1| from two cells up", du, "<= 0.10", src,
            du <= 0.10, plot),
        row("empty box, 60 s: largest |k / (u*^2/sqrt(C_mu)) - 1| from two cells up", dk,
            "<= 0.10", src, dk <= 0.10, plot),
    ]  # fmt: skip


def windbreak():
    from shelterbelt_wake import wake

    x, u = wake(0.3)
    i = int(np.argmin(u))
    recovery = float(np.interp(30.0, x, u))
    x6, u6 = wake(0.6)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    ax.plot(x, u, label="optical porosity 0.3")
    ax.plot(x6, u6, label="optical porosity 0.6")
    ax.axhspan(0.29, 0.71, xmin=0, xmax=1, color="0.9", zorder=0, label="Loeffler 1992 minima")
    ax.set_xlabel("distance behind the belt (H)")
    ax.set_ylabel("u / u0 at 0.5 H")
    ax.legend()
    plot = _save(fig, "windbreak.png")
    src = "Loeffler et al. 1992; Brandle & Finch"
    return [
        row("windbreak wake minimum u/u0 (porosity 0.3)", u[i], "0.2-0.75 (measured 0.29-0.71)",
            src, 0.2 <= u[i] <= 0.75, plot),
        row("position of the minimum, H", x[i], "2-8 H (measured 2-6 H)", src,
            2 <= x[i] <= 8, plot),
        row("recovery u/u0 at 30 H", recovery, ">= 0.9", src, recovery >= 0.9, plot),
        row("porosity 0.6: minimum", float(u6.min()), f"> {u[i]:.3f} (more porous, less shelter)",
            "Heisler & DeWalle 1988", u6.min() > u[i], plot),
    ]  # fmt: skip


def canopy_les():
    """Issue 33's canopy rows: the canopy case in a turbulent inflow with the LES closure
    (validation/canopy_flow.py, `turbulent=True`), 8 m across."""
    from canopy_flow import attenuation_coefficient, canopy_profile, reference_band

    low, high = reference_band()
    z, u, _, turbulence = canopy_profile(steps=700, turbulent=True, width=8.0)
    a = attenuation_coefficient(z, u)
    src = "Raupach, Finnigan & Brunet 1996"
    return [
        row("canopy in a turbulent inflow (LES): top sigma_u / u* (resolved + sub-grid 2e/3)",
            turbulence["sigma_u"], "1.6-2.4", src, 1.6 <= turbulence["sigma_u"] <= 2.4),
        row("canopy in a turbulent inflow (LES): top k / u*^2 (resolved + sub-grid)",
            turbulence["k"], "2-6", src, 2.0 <= turbulence["k"] <= 6.0),
        row("canopy in a turbulent inflow (LES): attenuation coefficient a", a,
            f"{low:.2f}-{high:.2f}", "Harman & Finnigan 2007", low <= a <= high),
    ]  # fmt: skip


def canopy_profile():
    from canopy_flow import (
        BETA_BAND,
        DRAG_COEFFICIENT,
        LAI,
        attenuation_coefficient,
        canopy_profile,
        reference_band,
    )

    low, high = reference_band()
    z, u, _, turbulence = canopy_profile()
    a = attenuation_coefficient(z, u)
    z6, u6, _, _ = canopy_profile(restoring_time=6.0)
    a6 = attenuation_coefficient(z6, u6)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    ax.semilogx(u, z, "o-", label=f"default (no restoring force): a = {a:.2f}")
    ax.semilogx(u6, z6, "s-", label=f"thesis's restoring force, 6 s: a = {a6:.2f}")
    zz = np.linspace(0.5, 1.0, 20)
    mid = DRAG_COEFFICIENT * LAI / (2 * 0.3**2)
    ax.semilogx(
        np.exp(mid * (zz - 1)), zz, "k--", label=f"Harman & Finnigan, beta 0.3: a = {mid:.2f}"
    )
    ax.axhline(1.0, color="0.7", lw=0.8)
    ax.set_xlabel("u / u_h")
    ax.set_ylabel("z / h")
    ax.legend(fontsize=8)
    plot = _save(fig, "canopy_profile.png")
    band = f"{low:.2f}-{high:.2f} (c_d LAI / (2 beta^2), beta {BETA_BAND[0]}-{BETA_BAND[1]})"
    src = "Harman & Finnigan 2007; Cionco 1965"
    raupach = "Raupach, Finnigan & Brunet 1996"
    k_top, sigma_u = turbulence["k"], turbulence["sigma_u"]
    return [
        row("canopy attenuation coefficient a (upper canopy, the default closure)", a, band, src,
            low <= a <= high, plot),
        row("canopy top: k / u*^2", k_top, "2-6", raupach, 2 <= k_top <= 6, plot),
        row("canopy top: sigma_u / u* (resolved + isotropic sub-grid 2k/3)", sigma_u,
            "near 2 (1.6-2.4)", raupach, 1.6 <= sigma_u <= 2.4, plot),
        row("canopy attenuation a with the thesis's restoring force (an option, off by"
            " default)", a6, band, src, None, plot),
    ]  # fmt: skip


# --- slow cases -----------------------------------------------------------------------


#: --reuse: take complete runs of the same resolved config from out/validation/
REUSE = {"enabled": False, "reused": []}


def _config(name: str, changes: dict | None = None):
    """configs/<name>.yaml with `changes` {dotted key: value} applied (a list index is a
    number: 'trees.0.seed')."""
    import yaml

    from treewind.config import load_config, parse_config

    path = ROOT / "configs" / f"{name}.yaml"
    if not changes:
        return load_config(path)
    data = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        *parents, last = key.split(".")
        node = data
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        node[int(last) if isinstance(node, list) else last] = value
    return parse_config(yaml.safe_dump(data), source=str(path), base_dir=path.parent)


def _simulated(name: str, changes: dict | None = None, label: str | None = None) -> Path:
    """Run configs/<name>.yaml (with `changes`, `_config`) into out/validation/<label or
    name>; with --reuse, keep a complete run of the same resolved config there (same
    config, same frames, as long as the code did not change since: the option is for
    re-running the analysis)."""
    import json

    from treewind.config import dump_resolved
    from treewind.simulation import Simulation

    config = _config(name, changes)
    run_dir = ROOT / "out" / "validation" / (label or name)
    resolved = run_dir / "config.resolved.yaml"
    info = run_dir / "run.json"
    if (
        REUSE["enabled"]
        and info.is_file()
        and json.loads(info.read_text()).get("status") == "complete"
        and resolved.is_file()
        and resolved.read_text() == dump_resolved(config)
    ):
        stamp = json.loads(info.read_text()).get("updated")
        print(f"  reusing the complete run {run_dir} ({stamp})", flush=True)
        REUSE["reused"].append(f"{label or name} (simulated {stamp})")
        return run_dir
    if run_dir.exists():
        import shutil

        shutil.rmtree(run_dir)
    Simulation(config, run_dir).run()
    return run_dir


def windbreak_trees():
    """configs/windbreak.yaml: the wake of the aspen row at half its height, between
    two trees, averaged over the last 8 s, against the shelterbelt measurements."""
    from treewind.config import load_config
    from treewind.io.slices import read_slice
    from treewind.scene import build_stand
    from treewind.trees.measures import height

    config = load_config(ROOT / "configs" / "windbreak.yaml")
    run_dir = _simulated("windbreak")
    stand = build_stand(config)
    tall = max(float(height(t)) for t in stand.trees)
    x_row = float(stand.position[:, 0].mean())
    profiles = []
    for path in sorted((run_dir / "exr").glob("xz_center.*.exr")):
        channels, meta = read_slice(path)
        if meta["treewind:time"] < config.time.duration - 8.0:
            continue
        ux = channels["u.x"][::-1]  # rows bottom-up
        cell = meta["treewind:cell"]
        z = meta["treewind:origin"][2] + cell * np.arange(ux.shape[0])
        x = meta["treewind:origin"][0] + cell * np.arange(ux.shape[1])
        profiles.append([np.interp(0.5 * tall, z, ux[:, j]) for j in range(x.size)])
    event = config.wind.event[0].speed
    p = config.wind.profile
    u0 = (
        event
        * np.log(0.5 * tall / p.roughness_length)
        / np.log(p.reference_height / p.roughness_length)
    )
    u = np.mean(profiles, axis=0) / u0
    xi = (x - x_row) / tall
    behind = xi > 0
    i = int(np.argmin(np.where(behind, u, np.inf)))
    end = float(u[behind][-4:].mean())
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    ax.plot(xi, u, label=f"aspen row, {len(profiles)} slices of the last 8 s")
    ax.axhspan(0.29, 0.71, color="0.9", zorder=0, label="Loeffler 1992 minima (dense belts)")
    ax.axvspan(2, 6, color="0.8", alpha=0.4, zorder=0, label="their position, 2-6 H")
    ax.set_xlabel("distance behind the row (H)")
    ax.set_ylabel("u / u0 at 0.5 H")
    ax.legend(fontsize=8)
    plot = _save(fig, "windbreak_trees.png")
    src = "Loeffler et al. 1992 (belts of porosity 0-31%)"
    title = f"aspen row (windbreak.yaml, {len(stand.trees)} trees {tall:.1f} m tall, 2 m apart)"
    reach = float(xi[behind][-1])
    return [
        row(f"{title}: wake minimum u/u0", u[i], "0.29-0.71", src, 0.29 <= u[i] <= 0.71, plot),
        row("aspen row: position of the minimum, H", xi[i], "2-6 H", src, 2 <= xi[i] <= 6, plot),
        row(f"aspen row: u/u0 at the end of the box ({reach:.0f} H)", end, ">= 0.9 by 30 H",
            "Brandle & Finch", end >= 0.9 if reach >= 30 else None, plot),
    ]  # fmt: skip


#: tree seeds of the Fig. 4.3 comparison (configs/aspen_light_wind*.yaml use seed 1)
FIG_4_3_SEEDS = (1, 2, 3)
#: m: the one resampling step of every tip path in Fig. 4.3's comparison: below the
#: paths without turbulence (the steady light wind moves the tips 0.12 mm in the window,
#: median; 0.07 mm q1), so that every path has steps at it (at 4 mm none had: no
#: sinuosity)
FIG_4_3_STEP = 1e-5
#: what "exceeds" means there: the median over the tips at least this much higher with
#: turbulence, and the bootstrap 95% interval of the difference above zero, every seed
FIG_4_3_MARGIN = 1.2


def tortuosity_with_and_without():
    """Thesis Fig. 4.3: the tips' paths with and without the synthesised turbulence,
    for several trees (seeds), measured by `treewind analyze`: the tortuosity L/D (the
    first release's row), the corrected sinuosity (Benhamou 2004) and the RMS tip
    speed in the noise band, with the comparison's bootstrap interval; every path of
    both runs resampled at one step, FIG_4_3_STEP (issue 33: `analyze --step`, so the
    step-dependent measures compare like with like)."""
    from treewind.analysis.report import analyze

    out = ROOT / "out" / "validation"
    rows, ratios = [], {"tortuosity": [], "sinuosity_corrected": [], "band_speed": []}
    intervals = {m: [] for m in ratios}
    for seed in FIG_4_3_SEEDS:
        runs = []
        for name in ("aspen_light_wind_no_turbulence", "aspen_light_wind"):
            changes = None if seed == 1 else {"trees.0.seed": seed}
            label = name if seed == 1 else f"{name}_seed{seed}"
            runs.append(str(_simulated(name, changes, label)))
        config = _config("aspen_light_wind")
        from treewind.config import noise_band

        band = noise_band(config) or (1.6, 7.0)
        report = analyze(runs, out / f"analysis_seed{seed}", start=100 / 24, band=band,
                         step=FIG_4_3_STEP)  # fmt: skip
        (comparison,) = report["comparisons"].values()
        for r in comparison:
            if r["metric"] in ratios:
                ratios[r["metric"]].append(r["b"] / r["a"])
                intervals[r["metric"]].append((r["ci_low"], r["ci_high"]))
    names = {
        "tortuosity": "tip-path tortuosity L/D",
        "sinuosity_corrected": "tip-path sinuosity (Benhamou 2004)",
        "band_speed": f"tips' RMS speed in the noise band {band[0]:.2f}-{band[1]:.0f} Hz",
    }
    for metric, name in names.items():
        worst = min(ratios[metric])
        text = ", ".join(
            f"{r:.2f} [{lo:.3g}, {hi:.3g}]"
            for r, (lo, hi) in zip(ratios[metric], intervals[metric], strict=True)
        )
        held = all(lo > 0 for lo, _ in intervals[metric]) and worst >= FIG_4_3_MARGIN
        rows.append(row(
            f"{name}, with / without turbulence, trees {FIG_4_3_SEEDS} (ratio [95% interval of"
            f" the difference]: {text})", worst,
            f">= {FIG_4_3_MARGIN} for every tree, interval above 0", "Selino 2011 Fig. 4.3",
            held,
        ))  # fmt: skip
    return rows


def demo_wake():
    """configs/demo.yaml run for 8 s: the largest k in its slices (the wake of the
    aspen) settles; its value in u*^2 of the inflow against measured wakes."""
    from treewind.config import event_peak_speed
    from treewind.io.slices import read_slice
    from treewind.parameters import profile
    from treewind.physics.closure import friction_velocity

    config = _config("demo", {"time.duration": 8.0})
    run_dir = _simulated("demo", {"time.duration": 8.0}, "demo_8s")
    times, peaks = [], []
    for path in sorted((run_dir / "exr").glob("*.exr")):
        channels, meta = read_slice(path)
        times.append(meta["treewind:time"])
        peaks.append(float(np.max(channels["k"])))
    order = np.argsort(times, kind="stable")
    t, k = np.asarray(times)[order], np.asarray(peaks)[order]
    # both planes share a time: the larger of the two
    t_unique = np.unique(t)
    k_max = np.array([k[t == ti].max() for ti in t_unique])
    ustar = friction_velocity(profile(config.wind.profile), event_peak_speed(config))
    quarter = len(t_unique) // 4
    last, before = k_max[-quarter:].mean(), k_max[-2 * quarter : -quarter].mean()
    change = float(last / before - 1)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.plot(t_unique, k_max / ustar**2, "o-")
    ax.axhspan(3, 6, color="0.9", label="canopy top, Raupach et al. 1996")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("largest k in the slices / u*^2")
    ax.legend(fontsize=8)
    plot = _save(fig, "demo_wake.png")
    return [
        row("demo aspen, 8 s: largest k in the wake, last quarter / the quarter before - 1",
            change, "within +-0.15 (settled)", "issue 19", abs(change) <= 0.15, plot),
        row("demo aspen: the settled largest k / u*^2 of the inflow", float(last / ustar**2),
            "3-6 at a canopy top's shear layer (the first release: 105 and rising)",
            "Raupach, Finnigan & Brunet 1996", None, plot),
    ]  # fmt: skip


def stand_sheltering():
    from treewind.analysis.report import analyze

    run_dir = _simulated("stand18")
    report = analyze([str(run_dir)], run_dir / "analysis", start=2.0)
    stand = report["stand18"]["stand"]
    ratio, speed, wind = stand_tip_speeds(run_dir)
    return [
        row("stand: leeward/windward crown-half tip motion (median)",
            stand["crown_sheltering_median"], "< 1", "Selino 2011 Fig. 4.2",
            stand["crown_sheltering_median"] < 1),
        row(f"stand: 99.9th percentile tip speed (0.25 s means) / local mean wind"
            f" ({speed:.2f} / {wind:.2f} m/s at that tip)", ratio, "< 1",
            "a branch tip cannot outrun the wind that drives it (issue 18)", ratio < 1),
    ]  # fmt: skip


def stand_tip_speeds(run_dir: Path, start: float = 1.0, window: float = 0.25):
    """Every tip's speed averaged over `window` s (the displacement over the window over
    its length), from `start` s on, against the tip's local mean wind speed (the time
    mean of the resolved wind at the tip segment, `tip_wind` of the cache). Returns
    (largest ratio at the 99.9th percentile of the ratios, that tip's speed, its wind)."""
    from treewind.io.cache import open_run

    run = open_run(run_dir)
    fps = float(run.topology["fps"])
    frames = [n for n in run.frame_numbers if n / fps >= start]
    tips = np.stack([run[n]["tip_position"] for n in frames]).astype(np.float64)
    wind = np.stack([run[n]["tip_wind"] for n in frames]).astype(np.float64)
    lag = max(1, int(round(window * fps)))
    speed = np.linalg.norm(tips[lag:] - tips[:-lag], axis=2) / (lag / fps)  # (w, k)
    local = np.linalg.norm(wind.mean(axis=0), axis=1)  # (k,)
    ratios = speed / local[None, :]
    ratio = float(np.percentile(ratios, 99.9))
    w, k = np.unravel_index(np.argmin(np.abs(ratios - ratio)), ratios.shape)
    return ratio, float(speed[w, k]), float(local[k])


def tree_mechanics():
    """Issue 32's mechanics from the drawn wood (`branches.stiffness: drawn`, its species'
    wood, the root plate, gravity, per-joint damping): the trunk's static stiffness per
    preset and the LiDAR tree against the Euler-Bernoulli rod of its drawn taper, the
    demo aspen's free release against field frequencies and damping."""
    from treewind.analysis.mechanics import (
        beam_top_deflection,
        free_release,
        model_top_deflection,
        trunk_height,
    )
    from treewind.parameters import default_branch_parameters, default_drag_parameters
    from treewind.physics.branches import tree_mechanics as mechanics_of
    from treewind.scene import default_leaves, default_wood
    from treewind.trees.load import TreeSpec, build_tree
    from treewind.trees.measures import diameter_at_breast_height, height
    from treewind.units import GRAVITY

    drawn = dict(stiffness="drawn", damping="structural", damping_ratio=0.03,
                 gravity=GRAVITY, anchorage="spring")  # fmt: skip
    params = default_branch_parameters(**drawn)
    # the wood alone (no weight: the buckling guard's stiffening is its own row)
    wood_only = default_branch_parameters(**{**drawn, "gravity": 0.0})
    trees = [(f"{name} (seed {seed})", TreeSpec(kind="weberpenn", species=name,
              leaves=default_leaves(), material=default_wood(), species_wood=True,
              refine_trunk=True), seed)
             for name, seed in (("quaking_aspen", 1), ("black_tupelo", 0), ("ca_black_oak", 0),
                                ("weeping_willow", 0))]  # fmt: skip
    qsm = ROOT.parent / "shared" / "ref" / "qsm" / "QSM.csv"
    if qsm.is_file():
        trees.append(("LiDAR sapling (QSM.csv)", TreeSpec(kind="qsm", file=qsm,
                      leaves=default_leaves(), material=default_wood()), 0))  # fmt: skip
    # f0 of open-grown broadleaves of each preset's size class [Jackson et al. 2021;
    # VALIDATION.md]: min, p25, p75, max (Hz); the LiDAR sapling: the small trees' range
    bands = {"quaking_aspen": (0.30, 0.42, 0.79, 0.93), "black_tupelo": (0.13, 0.16, 0.31, 0.45),
             "ca_black_oak": (1.02, None, None, 1.37), "weeping_willow": (0.18, 0.42, 0.70, 0.91),
             "LiDAR": (0.3, None, None, 1.5)}  # fmt: skip
    rows = []
    aspen = None
    for label, spec, seed in trees:
        tree = build_tree(spec, seed)
        aspen = aspen or tree
        mech = mechanics_of(tree, params)
        wood = mechanics_of(tree, wood_only)
        a = 2 / 3 * trunk_height(tree)
        beam = beam_top_deflection(tree, 100.0, a, wood.root_stiffness)
        model = model_top_deflection(tree, wood.stiffness, 100.0, a)
        size = f"H {height(tree):.1f} m, DBH {diameter_at_breast_height(tree):.3f} m"
        source = "Euler-Bernoulli rod of the drawn taper + root plate M/k_r (Nicoll 2006)"
        quantity = f"{label}: trunk top under 100 N at 2/3 height, model / beam ({size})"
        ratio = model / beam
        rows.append(row(quantity, ratio, "1 +- 0.05", source, abs(ratio - 1) <= 0.05))
        trunk = tree.segment_order == 0
        factor = float((mech.stiffness[trunk] / wood.stiffness[trunk]).max())
        rows.append(row(f"{label}: the buckling guard's largest factor on a trunk joint"
                        f" ({mech.stiffened} joints stiffened in all)", factor,
                        "1 (the drawn trunk carries its crown)", "the weight's Hessian,"
                        " kernels/buckling.py", factor <= 1.0 + 1e-9))  # fmt: skip
        low, p25, p75, high = bands[label.split(" ")[0]]
        span = "min-max"
        if tree is aspen:  # the demo aspen: inside the quartiles
            low, high, span = p25, p75, "quartiles"
        sway = mech.sway_frequency
        rows.append(row(f"{label}: trunk mode, Rayleigh-Ritz (the mode holding most of the"
                        f" trunk top's static deflection; {mech.sway_mass:.0%} of the mass)"
                        " (Hz)", sway, f"{low}-{high} ({span})", "Jackson et al. 2021 data"
                        " synthesis, its size class", low <= sway <= high))  # fmt: skip
    still = free_release(aspen, params, default_drag_parameters(), seconds=12.0)
    windy = free_release(aspen, params, default_drag_parameters(), wind_speed=5.0,
                         push_speed=9.0, seconds=12.0)  # fmt: skip
    rows += [
        row("demo aspen: trunk sway frequency after a free release (Hz)", still.frequency,
            "0.42-0.79 (quartiles; 0.30-0.93 min-max)", "Jackson et al. 2021, open-grown"
            " broadleaves 11.8 m / 0.265 m", 0.42 <= still.frequency <= 0.79),
        row("demo aspen: damping ratio of the release in still air", still.damping_ratio,
            "0.05 leafless - 0.12 in leaf", "Jackson et al. 2019; Moore & Maguire 2004",
            0.05 <= still.damping_ratio <= 0.2),
        row("demo aspen: damping ratio of the release in a 5 m/s wind", windy.damping_ratio,
            "0.08 to near-critical", "Moore & Maguire 2005", 0.08 <= windy.damping_ratio <= 1.0),
    ]  # fmt: skip
    return rows


def preset_releases():
    """Issue 32's frequency and damping rows for every preset and the LiDAR sapling (the
    FAST `tree_mechanics` case has the demo aspen's): a free release from a 6 m/s push
    into still air, and from 9 m/s into 5 m/s, with the drawn-wood mechanics; the trunk
    top's zero crossings and log decrement."""
    from treewind.analysis.mechanics import free_release
    from treewind.parameters import default_branch_parameters, default_drag_parameters
    from treewind.scene import default_leaves, default_wood
    from treewind.trees.load import TreeSpec, build_tree
    from treewind.units import GRAVITY

    params = default_branch_parameters(stiffness="drawn", damping="structural",
                                       damping_ratio=0.03, gravity=GRAVITY,
                                       anchorage="spring")  # fmt: skip
    cases = [(name, TreeSpec(kind="weberpenn", species=name, leaves=default_leaves(),
              material=default_wood(), species_wood=True, refine_trunk=True), 0)
             for name in ("black_tupelo", "ca_black_oak", "weeping_willow")]  # fmt: skip
    qsm = ROOT.parent / "shared" / "ref" / "qsm" / "QSM.csv"
    if qsm.is_file():
        cases.append(("LiDAR sapling", TreeSpec(kind="qsm", file=qsm, leaves=default_leaves(),
                      material=default_wood()), 0))  # fmt: skip
    # f0 min-max of open-grown broadleaves of each one's size class [Jackson et al. 2021;
    # VALIDATION.md]; the LiDAR sapling: the small trees' values there
    bands = {"black_tupelo": (0.13, 0.45), "ca_black_oak": (1.02, 1.37),
             "weeping_willow": (0.18, 0.91), "LiDAR sapling": (0.3, 1.5)}  # fmt: skip
    rows = []
    for label, spec, seed in cases:
        tree = build_tree(spec, seed)
        still = free_release(tree, params, default_drag_parameters(), seconds=12.0)
        windy = free_release(tree, params, default_drag_parameters(), wind_speed=5.0,
                             push_speed=9.0, seconds=12.0)  # fmt: skip
        low, high = bands[label]
        rows += [
            row(f"{label}: trunk sway frequency after a free release (Hz)", still.frequency,
                f"{low}-{high} (min-max)", "Jackson et al. 2021 data synthesis, its size"
                " class", bool(low <= still.frequency <= high)),
            row(f"{label}: damping ratio of the release in still air", still.damping_ratio,
                "0.05 leafless - 0.12 in leaf", "Jackson et al. 2019; Moore & Maguire 2004",
                bool(0.05 <= still.damping_ratio <= 0.2)),
            row(f"{label}: damping ratio of the release in a 5 m/s wind",
                windy.damping_ratio, "0.08 to near-critical", "Moore & Maguire 2005",
                bool(0.08 <= windy.damping_ratio <= 1.0)),
        ]  # fmt: skip
    return rows


def demo_drawn_wood_moves():
    """Issue 32's "it moves": configs/demo.yaml (coupled FLIP) at 8 m/s for 20 s with the
    drawn-wood mechanics, the trunk top's mean lean over the last 10 s against the static
    solve of the joints (validated against Euler-Bernoulli in `tree_mechanics`) under the
    same mean drag at the same mean points; without gravity (the row) and with it (the
    self-weight's P-Delta, reported)."""
    from treewind.analysis.mechanics import static_top_deflection, trunk_segments
    from treewind.io.cache import open_run
    from treewind.parameters import branch_parameters
    from treewind.physics.branches import tree_mechanics
    from treewind.scene import build_stand

    drawn = {"time.duration": 20.0, "wind.event": [{"t": 0.0, "speed": 8.0}],
             "branches.stiffness": "drawn", "branches.species_wood": True,
             "branches.damping": "structural", "branches.damping_ratio": 0.03,
             "branches.anchorage.model": "spring", "output.gltf.enabled": False,
             "output.usd.enabled": False}  # fmt: skip
    rows, static_free = [], None
    for gravity in (False, True):
        changes = {**drawn, "branches.gravity": gravity}
        label = f"demo_drawn_8ms{'_gravity' if gravity else ''}"
        run_dir = _simulated("demo", changes, label)
        config = _config("demo", changes)
        tree = build_stand(config).trees[0]
        mech = tree_mechanics(tree, branch_parameters(config.branches))
        run = open_run(run_dir)
        top = trunk_segments(tree)[-1]
        late = run.frame_numbers[len(run.frame_numbers) // 2 :]
        rest = run.topology["segment_rest_tip"][top]
        lean = float(np.mean([run[f]["segment_tip"][top, 0] - rest[0] for f in late]))
        drag = np.mean([run[f]["segment_drag"] for f in late], axis=0).astype(np.float64)
        mid = np.mean(
            [0.5 * (run[f]["segment_base"] + run[f]["segment_tip"]) for f in late], axis=0
        ).astype(np.float64) - np.asarray(config.trees[0].position)
        static = float(static_top_deflection(tree, mech.stiffness, drag, mid)[0])
        if not gravity:
            static_free = static
            rows.append(row("demo aspen at 8 m/s (drawn wood, no gravity): trunk-top mean lean"
                            f" / static solve for the same loads ({lean * 1e3:.0f} mm)",
                            lean / static, "1 +- 0.10", "issue 32; static joints within 2.5%"
                            " of Euler-Bernoulli", abs(lean / static - 1) <= 0.10))  # fmt: skip
        else:
            rows.append(row("demo aspen at 8 m/s (drawn wood, with gravity): mean lean / the"
                            f" gravity-free static solve ({lean * 1e3:.0f} mm; P-Delta)",
                            lean / static_free, "> 1 (self-weight adds to the lean)",
                            "beam-column amplification", None))  # fmt: skip
    return rows


def turbulent_empty_box():
    """Issue 33's "Empty box, turbulent inflow, 60 s" (validation/turbulent_box.py)."""
    from scipy.signal import coherence, welch
    from turbulent_box import LATERAL, iec_coherence, kaimal_u, turbulent_box

    r = turbulent_box(duration=60.0)
    ustar, grid, box, e = r["ustar"], r["grid"], r["box"], r["e"]
    resolved = (grid - grid.mean(axis=0)).std(axis=0)  # (Z, 3)
    total = np.sqrt(resolved**2 + (2.0 / 3.0) * e.mean(axis=0)[:, None])
    inflow = (box - box.mean(axis=0)).std(axis=0)
    src = "Panofsky & Dutton 1984 (VALIDATION.md: 2.3-2.55 / 1.9-2.1 / 1.25)"
    rows = []
    for c, (name, target) in enumerate((("u", 2.4), ("v", 1.9), ("w", 1.25))):
        value = float(np.median(total[:, c]) / ustar)
        rows.append(row(f"empty box, turbulent inflow, 60 s, 4-12 m at the demo tree:"
                        f" sigma_{name}/u* (resolved + sub-grid, median over heights)", value,
                        f"{target} +- 20%", src, abs(value / target - 1.0) <= 0.2))  # fmt: skip
    for c, name in enumerate("uvw"):
        kept = float(np.median(resolved[:, c] / inflow[:, c]))
        rows.append(row(f"empty box, turbulent inflow: resolved sigma_{name} at the tree /"
                        " the inflow box's there (median over heights)", kept, ">= 0.8",
                        "issue 33", kept >= 0.8))  # fmt: skip
    mean_error = float(np.max(np.abs(grid[:, :, 0].mean(axis=0) / r["log"] - 1.0)))
    rows.append(row("empty box, turbulent inflow: largest |mean u / log law - 1|, 4-12 m",
                    mean_error, "<= 0.10", "issue 33", mean_error <= 0.10))  # fmt: skip
    uniform = np.arange(r["time"][0], r["time"][-1], 1.0 / 24.0)
    u10 = np.interp(uniform, r["time"], grid[:, 3, 0])
    f, spectrum = welch(u10, fs=24.0, nperseg=24 * 16, detrend="constant")
    band = (f >= 0.1) & (f <= 2.0)
    ratio = spectrum[band] / kaimal_u(f[band], 10.0, 8.0, ustar)
    worst = float(ratio.min())
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.loglog(f[1:], spectrum[1:], label="treewind, u at 10 m (resolved)")
    ax.loglog(f[1:], kaimal_u(f[1:], 10.0, 8.0, ustar), "k--", label="Kaimal et al. 1972")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("S_u ((m/s)^2/Hz)")
    ax.legend(fontsize=8)
    plot = _save(fig, "turbulent_box_spectrum.png")
    rows.append(row("empty box, turbulent inflow: u spectrum at 10 m / Kaimal's, smallest"
                    " ratio over 0.1-2 Hz", worst, ">= 0.5 (within a factor 2)",
                    "Kaimal et al. 1972", worst >= 0.5 and ratio.max() <= 2.0, plot))  # fmt: skip
    # the coherence of u at 10 m across the wind (magnitude, IEC's is real), 0.1-1 Hz
    lateral = np.column_stack(
        [np.interp(uniform, r["time"], r["lateral"][:, i]) for i in range(len(LATERAL))]
    )
    for i, distance in enumerate(LATERAL[1:], start=1):
        f, coh = coherence(lateral[:, 0], lateral[:, i], fs=24.0, nperseg=24 * 8)
        inside = (f >= 0.1) & (f <= 1.0)
        error = float(
            np.mean(np.abs(np.sqrt(coh[inside]) - iec_coherence(f[inside], distance, 8.0)))
        )
        rows.append(row(f"empty box, turbulent inflow: u's coherence {distance:g} m across at"
                        " 10 m, mean |treewind - IEC| over 0.1-1 Hz", error, "<= 0.15",
                        "IEC 61400-1 (Kaimal model coherence)", error <= 0.15))  # fmt: skip
    return rows


def demo_gusts_stem_motion():
    """Issue 33's "Stem motion of the demo tree at 8 m/s": configs/demo_gusts.yaml (the
    coupled FLIP wind in the turbulent inflow, drawn-wood mechanics), 20 s, the first
    4 s left out: the trunk top's displacement spectrum and the base moment's
    [Jackson et al. 2021; VALIDATION.md "Measured stem motion"]."""
    from treewind.analysis.stem import stem_spectra

    run_dir = _simulated("demo_gusts", {"output.gltf.enabled": False,
                                        "output.usd.enabled": False})  # fmt: skip
    s = stem_spectra(run_dir)[0]
    f0, peak = s.first_frequency, s.peak()
    below = s.variance_below(2.0 * f0)
    slope = s.slope(1.5 * peak, 4.0 * f0)
    moment = s.slope(1.5 * s.peak("moment"), 4.0 * f0, "moment")
    src = "Jackson et al. 2021 (1-hour records of 160 trees)"
    return [
        row(f"demo_gusts (coupled, 8 m/s): trunk-top sway s.d. (mm; f0 {f0:.2f} Hz)",
            s.sway_std * 1e3, "> 2 mm (the steady RANS wind of the last release)",
            "issue 33", s.sway_std > 0.002),
        row("demo_gusts: trunk-top displacement variance below 2 f0", below, ">= 0.80", src,
            below >= 0.8),
        row(f"demo_gusts: displacement spectrum's log-log slope, 1.5x its {peak:.2f} Hz peak"
            " to 4 f0", slope, "-3.1 to -2.3", src, -3.1 <= slope <= -2.3),
        row("demo_gusts: base moment spectrum's slope, 1.5x its peak to 4 f0", moment,
            "-3.3 +- 1", src, abs(moment + 3.3) <= 1.0),
    ]  # fmt: skip


FAST = (
    noise_spectrum,
    k_epsilon_decay,
    cantilever,
    tree_mechanics,
    demo_tree_frequency,
    surface_layer,
    windbreak,
)
SLOW = (
    canopy_profile,
    windbreak_trees,
    tortuosity_with_and_without,
    demo_wake,
    stand_sheltering,
    demo_drawn_wood_moves,
    preset_releases,
    turbulent_empty_box,
    demo_gusts_stem_motion,
    canopy_les,
)


# --- the report: each case's latest rows ---------------------------------------------


def _commit() -> str:
    """The checkout's commit (short), '+' when it has changes; '' outside git."""
    try:

        def git(*args):
            out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
            out.check_returncode()
            return out.stdout.strip()

        head = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError):
        return ""
    return head + ("+" if dirty else "")


def record_case(name: str, rows: list[dict], seconds: float, results: Path = RESULTS) -> dict:
    """Keep a case's rows (results/<name>.json, replacing its earlier ones) with the
    time, machine and commit they were made at; the record."""
    from treewind.io.atomic import atomic_path

    record = {
        "case": name,
        "rows": rows,
        "seconds": seconds,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": _commit(),
        "machine": ", ".join(f"{k} {v}" for k, v in describe_machine().items()),
        "reused": list(REUSE["reused"]),
    }
    results.mkdir(parents=True, exist_ok=True)
    with atomic_path(results / f"{name}.json") as tmp:
        tmp.write_text(json.dumps(record, indent=1) + "\n")
    return record


def render_report(names: list[str], results: Path = RESULTS) -> str:
    """validation/report.md from the latest record of each case of `names` (in that
    order; a case never run is listed as such)."""
    records, missing = [], []
    for name in names:
        path = results / f"{name}.json"
        if path.is_file():
            records.append(json.loads(path.read_text()))
        else:
            missing.append(name)
    lines = [
        "# treewind validation report",
        "",
        "Made again by `make validate`, `make validate-slow` and `validation/run.py --only`"
        " from each case's latest results (validation/results/); do not edit by hand. Each"
        " case's date, commit and machine are listed under the table.",
        "",
        "| case | quantity | treewind | reference | source | pass |",
        "|---|---|---|---|---|---|",
    ]
    for record in records:
        for r in record["rows"]:
            verdict = "n/a" if r["pass"] is None else "pass" if r["pass"] else "**FAIL**"
            lines.append(f"| {record['case']} | {r['quantity']} | {r['value']} |"
                         f" {r['reference']} | {r['source']} | {verdict} |")  # fmt: skip
    lines += ["", "## Plots", ""]
    plots = (r["plot"] for record in records for r in record["rows"] if r["plot"])
    for plot in dict.fromkeys(plots):
        lines += [f"![{plot}]({plot})", ""]
    lines += ["## When each case was run", ""]
    for record in records:
        reused = f"; reused runs: {', '.join(record['reused'])}" if record["reused"] else ""
        lines.append(f"- {record['case']}: {record['date']}, commit {record['commit'] or '?'},"
                     f" {record['seconds']:.1f} s on {record['machine']}{reused}")  # fmt: skip
    if missing:
        lines += ["", "Not run yet: " + ", ".join(missing) + "."]
    return "\n".join(lines) + "\n"


def write_report(names: list[str], results: Path = RESULTS, out: Path | None = None) -> Path:
    from treewind.io.atomic import atomic_path

    out = HERE / "report.md" if out is None else out
    with atomic_path(out) as tmp:
        tmp.write_text(render_report(names, results))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slow", action="store_true", help="also run the slow cases")
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="reuse complete runs of the same config in out/validation (analysis changes only)",
    )
    parser.add_argument(
        "--only",
        help="comma-separated case names: run just those, print their rows and update"
        " their rows of the report",
    )
    args = parser.parse_args()
    REUSE["enabled"] = args.reuse
    known = {case.__name__: case for case in FAST + SLOW}
    cases = list(FAST + (SLOW if args.slow else ()))
    if args.only:
        wanted = [name.strip() for name in args.only.split(",")]
        unknown = [name for name in wanted if name not in known]
        if unknown:
            parser.error(f"unknown case {unknown[0]!r}; the cases: {', '.join(known)}")
        cases = [known[name] for name in wanted]
    failed = []
    for case in cases:
        t0 = time.perf_counter()
        REUSE["reused"] = []
        rows = case()
        seconds = time.perf_counter() - t0
        record_case(case.__name__, rows, seconds)
        for r in rows:
            verdict = "n/a" if r["pass"] is None else "pass" if r["pass"] else "FAIL"
            print(f"{verdict:4}  {r['quantity']}: {r['value']} ({r['reference']})")
        failed += [r["quantity"] for r in rows if r["pass"] is False]
        print(f"{case.__name__}: {seconds:.1f} s", flush=True)
    report = write_report(list(known))
    print(f"wrote {report}: {len(failed)} of this run's rows fail")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
