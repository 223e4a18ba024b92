"""The spectral noise velocity texture V and its samplers [Selino 2011, §3.2, App. A].

V is the sub-grid part of the synthesised wind on a branch segment,
U = u + alpha sqrt(k) V  [Selino 2011, §3.2]. It is an m x m x 3 tileable texture whose
2D power spectrum follows the Simiu & Scanlan wind spectrum

    P_v(f) = u_mean / (1 + kappa f / u_mean)^(5/3)          [Selino 2011, eq. 3.9]

inside the band [min_freq, max_freq] and is zero outside it. f = |(f_x, f_y)| is the
radial frequency in Hz of the 2D frequency grid whose sample rate is `fps`, so the
texture, read one texel per frame, moves through the spectrum in real time.

Construction (the idea of the thesis's Appendix A, not its listing):

1. A Hermitian-symmetric complex Gaussian field G in the frequency domain, one per
   velocity component. We take G = DFT(w) of real white noise w ~ N(0, 1): that is
   exactly a complex Gaussian field with G(-f) = conj(G(f)), real entries at f = 0 and
   at the Nyquist rows, and E|G(f)|^2 = m^2 everywhere.
2. Filter: H(f) = fps * sqrt(P_v(f)) inside the band, 0 outside. With this gain the
   raw field x = IDFT(G H) has variance sum_f P_v(f) df^2 ~ integral of P_v over the
   band annulus (df = fps / m), i.e. P_v is the 2D spectral density of x in
   (m/s) per Hz^2 units, and `radial_spectral_density` estimates exactly it.
3. Inverse FFT; the imaginary part is round-off, because G H is Hermitian.
4. Normalise each component to zero mean and unit RMS. Then alpha sqrt(k) V is a
   velocity in m/s, and alpha = sqrt(2/3) gives each component the isotropic
   variance 2k/3. The raw RMS per component is kept, so the raw field is
   `velocity * raw_rms`.
"""

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import integrate

from treewind.kernels import libm
from treewind.kernels.noise import sample_along_trajectories, sample_band_field
from treewind.kernels.threads import threads_for


@dataclass(frozen=True)
class NoiseParameters:
    """Parameters of the noise texture (the config's `noise` section, or `treewind noise`'s
    options, validated there). Units in brackets."""

    size: int  #: m, texels per edge [-]
    fps: float  #: sample rate of the frequency grid [Hz]
    min_freq: float  #: lower band edge: the FLIP grid carries lower frequencies [Hz]
    max_freq: float  #: upper band edge: the branch model is not asked higher [Hz]
    mean_wind: float  #: u_mean in eq. 3.9 [m/s]
    kappa: float  #: length scale kappa in eq. 3.9, so kappa f / u_mean is unitless [m]
    seed: int  #: seed of the white noise


@dataclass(frozen=True)
class NoiseTexture:
    """The texture and where it came from.

    velocity: (m, m, 3) float32, dimensionless, unit RMS and zero mean per component
    raw_rms:  (3,) float64, m/s, RMS of each component before normalisation
    """

    velocity: np.ndarray
    raw_rms: np.ndarray
    params: NoiseParameters

    def attributes(self) -> dict:
        """Parameters and normalisation as flat metadata for file headers."""
        meta = {f"treewind:{key}": value for key, value in asdict(self.params).items()}
        meta["treewind:normalisation"] = "unit RMS per component"
        for axis, rms in zip("xyz", self.raw_rms, strict=True):
            meta[f"treewind:raw_rms.{axis}"] = float(rms)
        return meta


def radial_frequency(size: int, fps: float) -> np.ndarray:
    """|f| of the unshifted 2D DFT grid: (size, size) float64, Hz."""
    f1d = np.fft.fftfreq(size, d=1.0 / fps)
    return np.hypot(f1d[:, None], f1d[None, :])


def wind_spectrum(frequency, mean_wind: float, kappa: float):
    """P_v(f) = u_mean / (1 + kappa f / u_mean)^(5/3) [Selino 2011, eq. 3.9]."""
    return mean_wind / libm.power(1.0 + kappa * np.asarray(frequency) / mean_wind, 5.0 / 3.0)


def band_mask(params: NoiseParameters) -> np.ndarray:
    """True where min_freq <= |f| <= max_freq, excluding f = 0: (m, m) bool."""
    f = radial_frequency(params.size, params.fps)
    return (f >= params.min_freq) & (f <= params.max_freq) & (f > 0)


def band_variance(params: NoiseParameters) -> float:
    """Integral of P_v over the band annulus, int 2 pi f P_v(f) df, (m/s) Hz^2 units.

    The variance the raw (unnormalised) field should have.
    """
    value, _ = integrate.quad(
        lambda f: 2.0 * np.pi * f * wind_spectrum(f, params.mean_wind, params.kappa),
        params.min_freq,
        params.max_freq,
    )
    return float(value)


def synthesize_complex_field(params: NoiseParameters) -> np.ndarray:
    """Steps 1-3 of the module docstring, before taking the real part.

    Returns (3, m, m) complex128: one raw field per velocity component, whose imaginary
    part is round-off because the filtered spectrum is Hermitian-symmetric.
    """
    if not band_mask(params).any():
        raise ValueError(f"the band of {params} holds no frequency of the grid")
    m = params.size
    rng = np.random.default_rng(params.seed)
    white = rng.standard_normal((3, m, m))
    gaussian_spectrum = np.fft.fft2(white)  # Hermitian-symmetric complex Gaussian field
    f = radial_frequency(m, params.fps)
    gain = np.where(
        band_mask(params),
        params.fps * np.sqrt(wind_spectrum(f, params.mean_wind, params.kappa)),
        0.0,
    )
    return np.fft.ifft2(gaussian_spectrum * gain[None, :, :])


def build_noise_texture(params: NoiseParameters) -> NoiseTexture:
    """The tileable m x m x 3 noise velocity texture (module docstring, steps 1-4)."""
    raw = synthesize_complex_field(params).real
    raw -= raw.mean(axis=(1, 2), keepdims=True)  # zero already when f = 0 is excluded
    raw_rms = np.sqrt(np.mean(raw**2, axis=(1, 2)))
    velocity = (raw / raw_rms[:, None, None]).transpose(1, 2, 0).astype(np.float32)
    return NoiseTexture(velocity=np.ascontiguousarray(velocity), raw_rms=raw_rms, params=params)


def radial_spectral_density(
    field: np.ndarray, fps: float, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Radially averaged 2D spectral density of a square real field.

    field: (m, m) float, any unit u; edges: (b + 1,) float64, Hz, bin edges.
    Returns (frequency, density): (b,) mean |f| of each bin in Hz, and (b,) mean of
    |DFT(field)|^2 / (m^2 fps^2) over the bin, in u^2 / Hz^2. With this normalisation
    the density summed over all frequencies times df^2 is the field's mean square
    (Parseval), so for the raw noise field it estimates P_v. Empty bins give NaN.
    """
    m = field.shape[0]
    power = np.abs(np.fft.fft2(field)) ** 2 / (m**2 * fps**2)
    f = radial_frequency(m, fps).ravel()
    which = np.digitize(f, edges) - 1
    inside = (which >= 0) & (which < len(edges) - 1)
    counts = np.bincount(which[inside], minlength=len(edges) - 1).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_f = np.bincount(which[inside], weights=f[inside], minlength=len(edges) - 1)
        mean_p = np.bincount(which[inside], weights=power.ravel()[inside], minlength=len(edges) - 1)
        return mean_f / counts, mean_p / counts


def band_spectrum(
    params: NoiseParameters, texture: NoiseTexture, bins: int = 15
) -> tuple[np.ndarray, np.ndarray]:
    """The texture's radial 2D spectral density over its band, before normalisation.

    `radial_spectral_density` of each raw component (`velocity * raw_rms`) in `bins`
    log-spaced bins from min_freq to max_freq (needs min_freq > 0), averaged over the
    three components. Returns (frequency, density): (bins,) Hz and (bins,) (m/s) per
    Hz^2, the estimate of P_v that the validation and the tests fit the slope of.
    """
    edges = np.geomspace(params.min_freq, params.max_freq, bins + 1)
    density = np.zeros(bins)
    for c in range(3):
        raw = texture.velocity[:, :, c].astype(np.float64) * texture.raw_rms[c]
        f, d = radial_spectral_density(raw, params.fps, edges)
        density += d / 3.0
    return f, density


def secant_slope(params: NoiseParameters) -> float:
    """Log-log slope of P_v between the band edges: -(5/3) ln((1+x2)/(1+x1)) / ln(f2/f1).

    x = kappa f / u_mean [VALIDATION.md, Noise texture]. Needs min_freq > 0.
    """
    x1 = params.kappa * params.min_freq / params.mean_wind
    x2 = params.kappa * params.max_freq / params.mean_wind
    return (
        -(5.0 / 3.0) * math.log((1 + x2) / (1 + x1)) / math.log(params.max_freq / params.min_freq)
    )


class NoiseSampler:
    """Reads V along n straight trajectories through the texture [Selino 2011, App. A].

    Each sampler (one per branch segment) gets a random start point and a random unit
    direction at construction; at frame t (float: sub-frame times interpolate) it is at
    start + t * texels_per_frame * direction, wrapped into the texture.

    start:     (n, 2) float64, texels
    direction: (n, 2) float64, unit vectors
    """

    def __init__(
        self,
        texture: NoiseTexture | np.ndarray,
        count: int,
        seed: int | np.random.SeedSequence = 0,
        texels_per_frame: float = 1.0,
    ):
        velocity = texture.velocity if isinstance(texture, NoiseTexture) else texture
        if velocity.ndim != 3 or velocity.shape[0] != velocity.shape[1] or velocity.shape[2] != 3:
            raise ValueError(f"texture must be (m, m, 3), got {velocity.shape}")
        self.texture = np.ascontiguousarray(velocity, dtype=np.float32)
        self.texels_per_frame = float(texels_per_frame)
        rng = np.random.default_rng(seed)
        m = self.texture.shape[0]
        self.start = rng.uniform(0.0, m, size=(count, 2))
        angle = rng.uniform(0.0, 2.0 * np.pi, size=count)
        self.direction = np.stack([libm.cos(angle), libm.sin(angle)], axis=1)

    @property
    def count(self) -> int:
        return self.start.shape[0]

    def sample(self, frame: float, out: np.ndarray | None = None) -> np.ndarray:
        """V at every sampler at (fractional) frame `frame`: (n, 3) float32."""
        if out is None:
            out = np.empty((self.count, 3), dtype=np.float32)
        distance = float(frame) * self.texels_per_frame
        with threads_for("noise", self.count):
            sample_along_trajectories(self.texture, self.start, self.direction, distance, out)
        return out


def synthesised_wind(mean, tke, alpha: float, noise: np.ndarray):
    """Stage 7: U = u + alpha sqrt(k) V at every segment [Selino 2011, §3.2]; mean (m, 3)
    m/s, tke (m,) m^2/s^2 (the share the noise carries), V (m, 3) the texture's sample
    (`NoiseSampler` or `CoherentNoiseSampler`). (m, 3) m/s."""
    wind = mean.copy()
    if alpha > 0.0:
        gain = alpha * np.sqrt(tke)
        wind += gain[:, None] * noise
    return wind


#: Kolmogorov's constant of the energy spectrum E(kappa) = C_K eps^(2/3) kappa^(-5/3)
#: (Pope 2000, §6.5: C_K = 1.5).
KOLMOGOROV_CONSTANT = 1.5


def subgrid_tke(k: np.ndarray, eps: np.ndarray, cell: float) -> np.ndarray:
    """The part of k in eddies smaller than the grid can hold, (m,) m^2/s^2 [issue 19].

    The grid's cutoff is kappa_c = pi / h (a wave of length 2h, the shortest the MAC
    grid carries; in time, U / (2h) for eddies passing at U). Above it the inertial
    range E = C_K eps^(2/3) kappa^(-5/3) holds k_sgs = integral_{kappa_c}^inf E =
    (3/2) C_K (eps h / pi)^(2/3): the energy wavelet turbulence gives its sub-grid
    bands from the same spectrum (Kim, Thuerey, James & Gross 2008). The rest of k is
    in eddies the grid resolves (or damps with nu_t): the noise carries min(k, k_sgs).
    """
    k = np.asarray(k, dtype=np.float64)
    eps = np.maximum(np.asarray(eps, dtype=np.float64), 0.0)
    share = 1.5 * KOLMOGOROV_CONSTANT * libm.power(eps * cell / np.pi, 2.0 / 3.0)
    return np.minimum(k, share)


def grid_cutoff_frequency(speed: float, cell: float) -> float:
    """U / (2h), Hz: the frequency of the shortest wave the grid holds passing at U."""
    return speed / (2.0 * cell)


#: texels of the band field across the wind and up (at 8 m/s and 24 fps: 21 m)
BAND_FIELD_ACROSS = 64


@dataclass(frozen=True)
class BandField:
    """The coherent sampler's noise: a frozen 3D field whose band is in the along-wind
    wave number, so that carried past a point at U_ref it is a time series with the
    band [min_freq, max_freq] and nothing outside it [issue 33].

    velocity: (n1, n2, n3, 3) float32, dimensionless, unit RMS and zero mean per
    component; texels along the wind (n1 = params.size), across it and up (n2 = n3).
    """

    velocity: np.ndarray
    params: NoiseParameters


def build_band_field(params: NoiseParameters, across: int = BAND_FIELD_ACROSS) -> BandField:
    """The band field (`BandField`) of the texture's parameters.

    On the DFT grid of texel frequencies (f_a = fps x cycles per texel, a texel being
    what the wind moves in a frame), the power of a wave vector (f1, f2, f3) is
    P_v(|f1|) [eq. 3.9] inside the band of |f1| and zero outside it, spread across the
    wind as exp(-(f2^2 + f3^2) / f1^2), normalised on each plane of f1 so that the
    one-dimensional spectrum along the wind is P_v itself: read along the wind it holds
    only the band (the thesis's 2D annulus, read along a line, sees its 1D marginal:
    46% of the variance below a 3-7 Hz band). Across the wind a wave of length
    lambda decorrelates within about 0.2 lambda (Gaussian, correlation exp(-2 pi^2 d^2
    / lambda^2)), as a gust's coherence falls over a fraction of its length (Davenport:
    exp(-c f d / U), c ~ 7-12). White noise per component, rfftn, inverse: real, and
    periodic every n1 texels along the wind and `across` across and up."""
    n1, n2 = int(params.size), int(across)
    f1 = np.abs(np.fft.fftfreq(n1)) * params.fps
    f2 = np.abs(np.fft.fftfreq(n2)) * params.fps
    f3 = np.abs(np.fft.rfftfreq(n2)) * params.fps
    inside = (f1 >= params.min_freq) & (f1 <= params.max_freq) & (f1 > 0)
    if not inside.any():
        raise ValueError(f"the band of {params} holds no frequency of the field")
    across_sq = f2[:, None] ** 2 + f3[None, :] ** 2
    rng = np.random.default_rng(params.seed)
    velocity = np.empty((n1, n2, n2, 3), dtype=np.float32)
    twice = np.full(len(f3), 2.0)  # the half-spectrum's modes stand for two
    twice[0] = 1.0
    if n2 % 2 == 0:
        twice[-1] = 1.0
    for c in range(3):
        spectrum = np.fft.rfftn(rng.standard_normal((n1, n2, n2)))
        for a in range(n1):
            if not inside[a]:
                spectrum[a] = 0.0
                continue
            spread = np.exp(-across_sq / f1[a] ** 2)
            spread /= np.sum(twice * spread)
            power = wind_spectrum(f1[a], params.mean_wind, params.kappa) * spread
            spectrum[a] *= np.sqrt(power)
        raw = np.fft.irfftn(spectrum, s=(n1, n2, n2), axes=(0, 1, 2))
        raw -= raw.mean()
        velocity[..., c] = raw / np.sqrt(np.mean(raw**2))
    return BandField(np.ascontiguousarray(velocity), params)


class CoherentNoiseSampler:
    """V at the segments read from the band field (`BandField`) as a frozen field the air
    carries [issues 19, 33]: nearby twigs share a gust, distant ones do not.

    The field is laid over space with texel size `texel` m (U_ref / fps: at the mean
    wind, one texel a frame, so its band [f1, f2] Hz is a band of wavelengths U_ref / f,
    Taylor's frozen turbulence). A segment at x (3,) m reads it at s = B (x - xi) /
    texel + offset, B (3, 3) the rows e1 (the wind's direction), e_cross and e_z, xi the
    drift of the field since t = 0 (the integral of the convection velocity the run
    passes, the state: the event's mean wind, one for every segment,
    `Simulation.convection`). A segment at rest reads exactly the band in time.

    drift: (n, 3) m, xi at the start of the current wind step (one row per segment; a
    convection of shape (1, 3) keeps them equal)
    """

    def __init__(self, field, count: int, direction_deg: float, texel: float, seed=0):
        velocity = field.velocity if isinstance(field, BandField) else field
        self.field = np.ascontiguousarray(velocity, dtype=np.float32)
        self.texel = float(texel)
        a = math.radians(direction_deg)
        e1 = np.array([math.cos(a), math.sin(a), 0.0])
        cross = np.array([-math.sin(a), math.cos(a), 0.0])
        self.basis = np.stack([e1, cross, np.array([0.0, 0.0, 1.0])])  #: (3, 3)
        self.offset = np.random.default_rng(seed).uniform(0.0, 1.0, size=3) * np.array(
            self.field.shape[:3]
        )  #: (3,) texels
        self.drift = np.zeros((count, 3))

    @property
    def count(self) -> int:
        return self.drift.shape[0]

    def coordinates(self, position: np.ndarray, since: float, wind: np.ndarray) -> np.ndarray:
        """(n, 3) texels: where segments at position (n, 3) m read the field, `since`
        s into a wind step whose convection is wind ((1, 3) or (n, 3) m/s)."""
        d = position - (self.drift + since * wind)
        b = self.basis
        # B d, summed in one fixed order (a matrix product would take the host's BLAS)
        s = np.empty((len(d), 3))
        for j in range(3):
            s[:, j] = d[:, 0] * b[j, 0] + d[:, 1] * b[j, 1] + d[:, 2] * b[j, 2]
        return s / self.texel + self.offset

    def sample(self, position, since: float, wind, out: np.ndarray | None = None) -> np.ndarray:
        """V at the segments: (n, 3) float32 (`coordinates` for the arguments)."""
        if out is None:
            out = np.empty((self.count, 3), dtype=np.float32)
        coords = np.ascontiguousarray(self.coordinates(position, since, wind))
        with threads_for("noise", self.count):
            sample_band_field(self.field, coords, out)
        return out

    def advance(self, wind: np.ndarray, dt: float) -> None:
        """The end of a wind step of dt s in the convection wind m/s: the drift moves on."""
        self.drift += dt * wind
