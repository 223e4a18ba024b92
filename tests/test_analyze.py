"""`treewind analyze` (issue 8): path metrics against their known values, tracks from CSV
and C3D, loads and sheltering of a run, the comparison of two runs, and clear errors."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from treewind.analysis.paths import (
    fractal_dimension,
    path_metrics,
    resample,
    straightness,
    summarise,
)
from treewind.cli import cli

RNG = np.random.default_rng(0)


def test_a_straight_line_has_straightness_1_and_dimension_1():
    s = np.linspace(0.0, 3.0, 301)
    line = np.column_stack([0.2 * s, s, 0.5 * s])
    assert straightness(line) == pytest.approx(1.0, abs=1e-12)
    assert fractal_dimension(line, np.geomspace(0.05, 0.5, 6)) == pytest.approx(1.0, abs=1e-6)


def test_a_semicircle_has_straightness_2_over_pi():
    """Chord 2R over length pi R; tortuosity pi/2 (to the polygon's chord error)."""
    a = np.linspace(0.0, np.pi, 2001)
    arc = np.column_stack([np.zeros_like(a), 2.0 * np.cos(a), 2.0 * np.sin(a)])
    assert straightness(arc) == pytest.approx(2.0 / np.pi, rel=1e-6)
    t = np.arange(len(a)) / 24.0
    m = path_metrics(arc, t, wind=(1.0, 0.0, 0.0))
    assert m["tortuosity"] == pytest.approx(np.pi / 2.0, rel=1e-6)
    # constant curvature: every turning angle equals the step's arc angle
    assert m["emax_a"] > 1e3


def test_resampling_keeps_a_straight_path():
    line = np.column_stack([np.zeros(7), np.linspace(0, 1, 7) ** 2, np.zeros(7)])
    even = resample(line, 0.1)
    np.testing.assert_allclose(even[:, 1], np.arange(len(even)) * 0.1, atol=1e-12)
    np.testing.assert_allclose(even[:, [0, 2]], 0.0)
    assert straightness(even) == pytest.approx(1.0)


def test_correlated_random_walk_emax_a_is_c_over_1_minus_c():
    """Cheung et al. 2007: for a correlated random walk with mean turning cosine c,
    E-max a = c / (1 - c). c = 0.8 -> 4. 20,000 unit steps in the plane normal to the
    wind: the sampling error of the mean cosine (~0.002) moves E-max a by ~5%, so 8%."""
    c = 0.8
    heading = np.cumsum(RNG.normal(0.0, np.sqrt(-2.0 * np.log(c)), 20000))
    planar = np.vstack(
        [[0.0, 0.0], np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]), 0)]
    )
    path = np.column_stack([np.zeros(len(planar)), planar])
    m = path_metrics(path, np.arange(len(path)) / 24.0, wind=(1.0, 0.0, 0.0), step=1.0)
    assert m["emax_a"] == pytest.approx(c / (1 - c), rel=0.08)
    # Benhamou 2004 eq. 8 with b = 0 at unit steps: S = 2 / sqrt((1 + c) / (1 - c)) = 2/3
    assert m["sinuosity_corrected"] == pytest.approx(2.0 / 3.0, rel=0.05)


def test_a_brownian_planar_path_has_dimension_near_2():
    """Divider sizes 4-32 steps: the divider method's finite-walk bias keeps the estimate
    a little under 2 (1.88 here); 0.15 allows for it."""
    planar = np.vstack([[0.0, 0.0], np.cumsum(RNG.normal(size=(20000, 2)), axis=0)])
    path = np.column_stack([np.zeros(len(planar)), planar])
    q = np.median(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert fractal_dimension(path, q * np.geomspace(4, 32, 6)) == pytest.approx(2.0, abs=0.15)


def test_summary_interval_brackets_the_median():
    s = summarise(RNG.normal(size=500))
    assert s["ci_low"] < s["median"] < s["ci_high"] and s["q1"] < s["median"] < s["q3"]
    assert summarise(np.array([np.nan]))["n"] == 0


# --- runs and commands -------------------------------------------------------------------


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The two-tree run of test_gltf_anim with and without synthesised turbulence."""
    from test_gltf_anim import CONFIG

    from treewind.config import parse_config
    from treewind.simulation import Simulation

    base = tmp_path_factory.mktemp("analyze")
    out = {}
    for name, extra in (("with", ""), ("without", "\nturbulence: {{enabled: false}}")):
        text = (CONFIG + extra).replace("frames: 10", "frames: 48")
        out[name] = base / name
        config = parse_config(text.format(out=out[name], gltf="{enabled: false}"))
        Simulation(config, out[name]).run()
    return out


def test_analyze_one_run_writes_stats_and_plots(two_runs, tmp_path):
    result = CliRunner().invoke(cli, ["analyze", str(two_runs["with"]), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    names = {p.name for p in tmp_path.iterdir()}
    assert {"stats.json", "stats.csv", "with_paths.png", "with_base_moment.png"} <= names
    assert {"metrics_histograms.png", "tip_spectrum.png"} <= names
    stats = json.loads((tmp_path / "stats.json").read_text())["with"]
    assert stats["window_s"][0] == pytest.approx(1.0)  # half the 48 frames skipped
    trees = stats["trees"]
    assert len(trees) == 2
    for row in trees:
        assert row["base_moment_peak_Nm"] >= row["base_moment_mean_Nm"] > 0
        assert row["gust_factor"] >= 1.0
    assert 0 < stats["metrics"]["all"]["straightness"]["median"] <= 1
    lines = (tmp_path / "stats.csv").read_text().splitlines()
    assert len(lines) == 1 + 3  # header, all, two trees
    high = CliRunner().invoke(cli, ["analyze", str(two_runs["with"]), "--select", "above:3",
                                    "-o", str(tmp_path / "h"), "--no-plots"])  # fmt: skip
    assert high.exit_code == 0, high.output
    high_paths = json.loads((tmp_path / "h" / "stats.json").read_text())["with"]["paths"]
    assert 0 < high_paths < stats["paths"] * 20
    # --no-plots: the same numbers, no PNG
    bare = CliRunner().invoke(
        cli, ["analyze", str(two_runs["with"]), "-o", str(tmp_path / "bare"), "--no-plots"]
    )
    assert bare.exit_code == 0 and "and plots" not in bare.output, bare.output
    assert {p.name for p in (tmp_path / "bare").iterdir()} == {"stats.json", "stats.csv"}
    for name in ("stats.json", "stats.csv"):
        assert (tmp_path / "bare" / name).read_text() == (tmp_path / name).read_text()
    assert not list((tmp_path / "h").glob("*.png"))


def test_analyze_compares_two_runs(two_runs, tmp_path):
    result = CliRunner().invoke(
        cli, ["analyze", str(two_runs["without"]), str(two_runs["with"]), "-o", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert "with - without" in result.output
    rows = (tmp_path / "compare.csv").read_text().splitlines()
    assert rows[0].startswith("comparison,metric,a,b,difference")
    from treewind.analysis.stats import METRICS

    assert len(rows) == 1 + len(METRICS)  # one row a metric


@pytest.mark.filterwarnings("ignore:No analog data:UserWarning")  # the c3d writer's
def test_tracks_from_csv_and_c3d(tmp_path):
    t = np.arange(40) / 24.0
    lines = ["track,t,x,y,z"]
    for k in range(3):
        for ti in t:
            lines.append(f"tip{k},{ti},{100 * ti},{10 * np.sin(7 * ti + k)},{50 + k}")
    (tmp_path / "tracks.csv").write_text("\n".join(lines))
    result = CliRunner().invoke(
        cli, ["analyze", str(tmp_path / "tracks.csv"), "--units", "cm", "-o", str(tmp_path / "a")]
    )
    assert result.exit_code == 0, result.output
    assert "tracks.csv: 3 paths (3 moving" in result.output
    c3d = pytest.importorskip("c3d")
    writer = c3d.Writer(point_rate=24.0)
    for i in range(30):
        points = np.zeros((2, 5), dtype=np.float32)
        points[:, 0] = [10.0 * i, 5.0 * i]
        points[:, 1] = [3.0 * np.sin(i), 0.0]
        points[:, 2] = [1000.0, 900.0]
        writer.add_frames([(points, np.zeros((0, 0), dtype=np.float32))])
    writer.set_point_labels(["tipA", "tipB"])
    with (tmp_path / "mocap.c3d").open("wb") as f:
        writer.write(f)
    result = CliRunner().invoke(
        cli, ["analyze", str(tmp_path / "mocap.c3d"), "-o", str(tmp_path / "b")]
    )
    assert result.exit_code == 0, result.output
    assert "mocap.c3d: 2 paths (2 moving" in result.output


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["analyze", "{tmp}"], "not a treewind run"),
        (["analyze", "{tmp}/missing.csv"], "no such"),
        (["analyze", "{tmp}/bad.c3d"], "not a readable C3D"),
        (["analyze", "{run}", "--start", "50"], "the window"),
        (["analyze", "{run}", "--select", "twigs"], "allowed values are tips"),
    ],
)
def test_bad_input_gets_a_clear_error(two_runs, tmp_path, args, fragment):
    (tmp_path / "bad.c3d").write_bytes(b"not a c3d file at all")
    args = [a.format(tmp=tmp_path, run=two_runs["with"]) for a in args]
    result = CliRunner().invoke(cli, args + ["-o", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert fragment in result.output
    assert "Traceback" not in result.output


def test_band_speed_is_the_rms_velocity_inside_the_band():
    """A tip swaying at 3 Hz with amplitude A has the RMS speed 2 pi f A / sqrt 2 in the
    1.6-7 Hz band (Parseval; the Hann window's leakage stays inside the band), and a
    0.5 Hz sway puts almost none there."""
    from treewind.analysis.paths import band_speed

    fps, amplitude = 24.0, 0.02
    t = np.arange(480) / fps
    fast = np.zeros((t.size, 3))
    fast[:, 1] = amplitude * np.sin(2 * np.pi * 3.0 * t)
    expected = 2 * np.pi * 3.0 * amplitude / np.sqrt(2)
    # finite differences at 24 fps see sin(pi f h) / (pi f h) of the speed: 0.961 at 3 Hz
    discrete = expected * np.sin(np.pi * 3.0 / fps) / (np.pi * 3.0 / fps)
    assert band_speed(fast, t, 1.6, 7.0) == pytest.approx(discrete, rel=0.01)
    slow = np.zeros((t.size, 3))
    slow[:, 0] = amplitude * np.sin(2 * np.pi * 0.5 * t)
    assert band_speed(slow, t, 1.6, 7.0) < 0.01 * band_speed(fast, t, 1.6, 7.0)


def test_one_step_makes_paths_sampled_differently_comparable(tmp_path):
    """The same wavy tip path (across the wind) recorded at 96 and at 24 points a second:
    each path's own median step gives sinuosities a third apart (S = 1.18 sigma /
    sqrt(q) with sigma ~ q on a smooth path: S ~ sqrt(q), and the steps differ 4x),
    while `--step` resamples both at one step and they agree within 10% (what the
    interpolation of the coarse record loses; measured 0.3%) [issue 33, item 5]."""
    import json

    def record(rate, name):
        t = np.arange(0.0, 4.0, 1.0 / rate)
        lines = ["track,t,x,y,z"]
        for ti in t:
            lines.append(f"tip,{ti},0.0,{0.02 * np.sin(5 * ti)},{5 + 0.03 * np.sin(3.1 * ti)}")
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join(lines))
        return str(path)

    fine, coarse = record(96, "fine"), record(24, "coarse")
    medians = {}
    for label, extra in (("own", []), ("common", ["--step", "0.004"])):
        out = tmp_path / label
        result = CliRunner().invoke(cli, ["analyze", fine, coarse, "--start", "0", "-o",
                                          str(out), *extra])  # fmt: skip
        assert result.exit_code == 0, result.output
        stats = json.loads((out / "stats.json").read_text())
        medians[label] = [stats[k]["metrics"]["all"]["sinuosity"]["median"]
                          for k in ("fine.csv", "coarse.csv")]  # fmt: skip
    own, common = medians["own"], medians["common"]
    assert own[0] / own[1] < 0.75  # measured 0.67
    assert common[0] / common[1] == pytest.approx(1.0, rel=0.1)
    refused = CliRunner().invoke(cli, ["analyze", fine, "--step", "0", "-o", str(tmp_path / "x")])
    assert refused.exit_code != 0 and "--step 0" in refused.output


def test_stem_spectrum_measures_slope_and_variance_share():
    """`analysis.stem`'s measures on a spectrum of known form, P = f^-3 above 0.2 Hz
    (flat below): the least-squares log-log slope is -3 to round-off, and the share of
    variance below f is the integral's (trapezoid weights of the grid: 1e-3)."""
    from treewind.analysis.stem import StemSpectrum

    f = np.linspace(0.0, 12.0, 1201)
    p = np.where(f > 0.2, np.maximum(f, 1e-9) ** -3.0, 0.2**-3.0)
    s = StemSpectrum(f, p, p, 0.6, 1.0)
    assert s.slope(0.3, 2.4) == pytest.approx(-3.0, abs=1e-9)
    exact_below = 0.2 * 0.2**-3 + 0.5 * (0.2**-2 - 1.0)  # int_0^1 of P
    exact_total = 0.2 * 0.2**-3 + 0.5 * (0.2**-2 - 12.0**-2)
    assert s.variance_below(1.0) == pytest.approx(exact_below / exact_total, abs=1e-3)
    assert s.peak() == pytest.approx(0.01)  # flat below 0.2 Hz: the first bin after 0
