"""Sampling V along trajectories [Selino 2011, App. A]: one texel per frame, wrapping,
bilinear."""

import numpy as np
import pytest

from treewind.parameters import default_noise_parameters
from treewind.physics.noise import NoiseSampler, build_noise_texture


@pytest.fixture(scope="module")
def texture():
    return build_noise_texture(default_noise_parameters(size=64, seed=1))


def test_exact_at_texel_centres(texture):
    sampler = NoiseSampler(texture, count=5, seed=0)
    sampler.start[:] = [[0, 0], [3, 7], [63, 63], [10, 0], [0, 10]]
    sampler.direction[:] = [[1, 0]] * 5
    for frame in (0, 1, 5, 64, 130):
        got = sampler.sample(frame)
        for s, (x, y) in enumerate(sampler.start.astype(int)):
            expected = texture.velocity[(x + frame) % 64, y]
            np.testing.assert_array_equal(got[s], expected)


def test_bilinear_between_texels(texture):
    sampler = NoiseSampler(texture, count=1, seed=0)
    sampler.start[:] = [[5.0, 9.0]]
    sampler.direction[:] = [[np.sqrt(0.5), np.sqrt(0.5)]]
    d = 0.5 / np.sqrt(0.5)  # half a texel along both axes
    v = texture.velocity.astype(np.float64)
    expected = 0.25 * (v[5, 9] + v[6, 9] + v[5, 10] + v[6, 10])
    np.testing.assert_allclose(sampler.sample(d)[0], expected, rtol=1e-6, atol=1e-6)


def test_continuous_across_the_wrap(texture):
    """Approaching the border from inside tends to texel 0, as past it (the texture
    tiles, so there is no jump)."""
    sampler = NoiseSampler(texture, count=2, seed=0)
    sampler.start[:] = [[0.0, 20.0], [20.0, 0.0]]
    sampler.direction[:] = [[-1.0, 0.0], [0.0, -1.0]]
    eps = 1e-6
    before = sampler.sample(-eps)  # just inside the border going backwards... wraps
    at = sampler.sample(0.0)
    after = sampler.sample(eps)
    # float32 texture: a change of eps texels moves the value by ~eps * gradient.
    np.testing.assert_allclose(before, at, atol=1e-4)
    np.testing.assert_allclose(after, at, atol=1e-4)
    # and the value one texel short of the full period equals texel 63
    full = NoiseSampler(texture, count=1, seed=0)
    full.start[:] = [[0.0, 20.0]]
    full.direction[:] = [[1.0, 0.0]]
    np.testing.assert_array_equal(full.sample(63.0)[0], texture.velocity[63, 20])
    np.testing.assert_allclose(full.sample(64.0 - eps)[0], texture.velocity[0, 20], atol=1e-4)


def _reference_bilinear(texture, points):
    """Plain-numpy periodic bilinear interpolation, written independently of the kernel."""
    m = texture.shape[0]
    v = texture.astype(np.float64)
    x, y = points[:, 0], points[:, 1]
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    i0, j0 = x0.astype(int) % m, y0.astype(int) % m
    i1, j1 = (i0 + 1) % m, (j0 + 1) % m
    return (
        (1 - fx) * (1 - fy) * v[i0, j0]
        + fx * (1 - fy) * v[i1, j0]
        + (1 - fx) * fy * v[i0, j1]
        + fx * fy * v[i1, j1]
    )


@pytest.mark.parametrize("frame", [0.0, 0.25, 10.5, -3.75, 1000.125])
def test_sub_frame_times_interpolate(texture, frame):
    """At a fractional frame the sampler is at start + frame * direction, read bilinearly."""
    sampler = NoiseSampler(texture, count=200, seed=2, texels_per_frame=1.0)
    points = sampler.start + frame * sampler.direction
    np.testing.assert_allclose(
        sampler.sample(frame), _reference_bilinear(texture.velocity, points), rtol=1e-5, atol=1e-5
    )  # float32 output of float64 arithmetic


def test_texels_per_frame_scales_the_speed(texture):
    slow = NoiseSampler(texture, count=50, seed=4, texels_per_frame=0.5)
    fast = NoiseSampler(texture, count=50, seed=4, texels_per_frame=1.0)
    np.testing.assert_array_equal(slow.sample(8.0), fast.sample(4.0))


def test_trajectories_are_seeded():
    tex = build_noise_texture(default_noise_parameters(size=32, seed=0))
    a, b = NoiseSampler(tex, 10, seed=5), NoiseSampler(tex, 10, seed=5)
    np.testing.assert_array_equal(a.sample(3.3), b.sample(3.3))
    np.testing.assert_allclose(np.linalg.norm(a.direction, axis=1), 1.0, rtol=1e-12)
    assert (a.start >= 0).all() and (a.start < 32).all()


# --- coherent sampling and the sub-grid share (issue 19) ---------------------------------


@pytest.fixture(scope="module")
def band_field():
    from treewind.physics.noise import build_band_field

    return build_band_field(default_noise_parameters(size=256, seed=2))


def test_coherent_sampling_is_frozen_turbulence_carried_by_the_wind(band_field):
    """Taylor's hypothesis: a segment a distance d downwind of another reads, d / U
    later, exactly what the first read (the field is carried at U); two segments at one
    place read the same V."""
    from treewind.physics.noise import CoherentNoiseSampler

    speed, fps = 4.0, 24.0
    sampler = CoherentNoiseSampler(band_field, 3, 0.0, speed / fps, seed=3)
    wind = np.array([[speed, 0.0, 0.0]])
    position = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.7, 2.0, 3.0]])
    first = sampler.sample(position, 0.0, wind)
    np.testing.assert_array_equal(first[0], first[1])
    later = sampler.sample(position, 0.7 / speed, wind)
    np.testing.assert_allclose(later[2], first[0], rtol=1e-6, atol=1e-6)
    # ending the wind step moves the drift on by the same amount
    sampler.advance(wind, 0.7 / speed)
    np.testing.assert_allclose(sampler.sample(position, 0.0, wind)[2], first[0], atol=1e-6)


def test_coherent_sampling_shares_gusts_nearby_not_far_away(band_field):
    """Texel U/fps = 0.17 m and a 1.6-7 Hz band (wavelengths 0.6-2.5 m): twigs 5 cm
    apart across the wind or up read almost the same V (correlation > 0.9: the field
    is three-dimensional, no direction reads one texel), twigs 5 m apart unrelated
    (|correlation| < 0.1), over 2000 places."""
    from treewind.physics.noise import CoherentNoiseSampler

    rng = np.random.default_rng(0)
    base = rng.uniform(0, 60, (2000, 3))
    still = np.zeros((1, 3))
    sampler = CoherentNoiseSampler(band_field, 2000, 0.0, 4.0 / 24.0, seed=1)
    here = sampler.sample(base, 0.0, still)[:, 0]
    for step in ([0.0, 0.05, 0.0], [0.0, 0.0, 0.05], [0.0, 0.05, -0.05]):
        near = sampler.sample(base + step, 0.0, still)[:, 0]
        assert np.corrcoef(here, near)[0, 1] > 0.9, step
    far = sampler.sample(base + [0.0, 5.0, 0.0], 0.0, still)[:, 0]
    assert abs(np.corrcoef(here, far)[0, 1]) < 0.1


def test_a_segment_reads_only_the_band_in_time():
    """Issue 33: a segment carried through by the wind reads the band and nothing below
    it. The thesis's 2D texture read along a line (the coherent sampler's until issue
    33) sees the annulus's 1D marginal: 46% of its variance below a 3-7 Hz band. The
    band field holds its band in the along-wind wave number: over 60 s at 24 fps, less
    than 1% of the variance below 2.9 Hz (Welch's Hann window leaks ~1e-3 across a
    bin)."""
    from scipy.signal import welch

    from treewind.physics.noise import CoherentNoiseSampler, build_band_field

    field = build_band_field(default_noise_parameters(size=512, min_freq=3.0, max_freq=7.0,
                                                      fps=24.0, seed=4))  # fmt: skip
    sampler = CoherentNoiseSampler(field, 1, 0.0, 8.0 / 24.0, seed=1)
    convection = np.array([[8.0, 0.0, 0.0]])
    series = []
    for _ in range(24 * 60):
        series.append(sampler.sample(np.array([[1.0, 2.0, 5.0]]), 0.0, convection)[0, 0])
        sampler.advance(convection, 1.0 / 24.0)
    f, power = welch(np.array(series), fs=24.0, nperseg=512)
    assert power[f < 2.9].sum() / power.sum() < 0.01


def test_subgrid_share_is_the_inertial_range_above_the_cutoff():
    """k_sgs = integral from pi/h to infinity of C_K eps^(2/3) kappa^(-5/3) (Pope 2000,
    §6.5, C_K = 1.5), capped at k."""
    from scipy import integrate

    from treewind.physics.noise import subgrid_tke

    eps, h = 0.02, 0.5
    expected, _ = integrate.quad(lambda q: 1.5 * eps ** (2 / 3) * q ** (-5 / 3), np.pi / h, np.inf)
    got = subgrid_tke(np.array([10.0, 1e-4]), np.array([eps, eps]), h)
    assert got[0] == pytest.approx(expected, rel=1e-6)
    assert got[1] == 1e-4  # a weak k is all sub-grid


def test_the_run_carries_the_coherent_noise_with_one_convection(tmp_path):
    """Taylor's hypothesis with one convection velocity (issue 33): every segment's
    drift through the texture is the same, the event's wind integrated, however
    different the resolved winds at the segments (a log profile: the crown's top
    in twice the wind of its base). With each segment's own wind, neighbouring twigs
    parted in the texture as (u_a - u_b) t and stopped sharing gusts."""
    from treewind.config import parse_config
    from treewind.simulation import Simulation

    config = parse_config(
        """
time: {fps: 24, frames: 6}
wind:
  model: prescribed
  profile: {roughness_length: 0.05, reference_height: 10.0}
  event: [{t: 0.0, speed: 6.0}]
noise: {size: 64}
trees:
  - {source: weberpenn, species: quaking_aspen, params: {Levels: 2, 1Branches: 8}, seed: 1}
"""
    )
    sim = Simulation(config, tmp_path / "run")
    for frame in range(1, 7):
        sim.advance_frame(frame)
    drift = sim.sampler.drift
    np.testing.assert_array_equal(drift, np.broadcast_to(drift[:1], drift.shape))
    np.testing.assert_allclose(drift[0], [6.0 * 6 / 24, 0.0, 0.0], rtol=1e-12)
