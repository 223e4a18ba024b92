"""Mann's uniform-shear spectral tensor: a frozen, anisotropic, divergence-free box of
surface-layer turbulence (issue 33, step 1: the generator; not yet fed to a run).

The model [Mann 1994, J. Fluid Mech. 273:141; Mann 1998, Prob. Eng. Mech. 13:269;
IEC 61400-1 Annex C; VALIDATION.md, "Turbulent wind"]:

- isotropic von Karman turbulence, E(k) = alpha eps^(2/3) L^(5/3) (kL)^4 /
  (1 + (kL)^2)^(17/6), stretched by the mean shear for an eddy lifetime
  beta(k) = Gamma (kL)^(-2/3) / sqrt(2F1(1/3, 17/6; 4/3; -(kL)^-2)) (in units of the
  inverse shear): a wave vector k = (k1, k2, k3) started as k0 = (k1, k2, k3 + beta k1);
- with C1 = beta k1^2 (k0^2 - 2 k30^2 + beta k1 k30) / (k^2 (k1^2 + k2^2)),
  C2 = k2 k0^2 (k1^2 + k2^2)^(-3/2) atan(beta k1 sqrt(k1^2 + k2^2) / (k0^2 - k30 k1 beta)),
  zeta1 = C1 - k2 C2 / k1, zeta2 = k2 C1 / k1 + C2 (zeta1 = -beta, zeta2 = 0 at k1 = 0),
  the velocity's Fourier amplitude is C(k) n(k), n complex white noise, with

      C = sqrt(E(k0) / (4 pi k0^4)) [[ k2 zeta1,           k30 - k1 zeta1,  -k2 ],
                                     [ k2 zeta2 - k30,     -k1 zeta2,        k1 ],
                                     [ k2 k0^2 / k^2,      -k1 k0^2 / k^2,   0  ]]

  so that C C^T is Mann's tensor Phi_ij and k . C n = 0 (divergence-free).

The box: x along the mean wind, y across, z up, periodic in all three (as every FFT
box is). White noise w (unit variance a cell, seeded) gives n = FFT(w), so the field is
real; u = IFFT(i sqrt(N (2 pi)^3 / V) C n), N cells of volume V, has the tensor's
variance summed over the box's wave numbers. Across the wind and up a box is only a
few L wide, and near the zero wave numbers the tensor changes within a cell: there
(|k1| L < 3, two cells from k2 = k3 = 0) C is replaced by a root of Phi seen through
the box's sinc^2 window [Mann 1998, eqs. 46-47]. The box is then scaled so that
sigma_u is the asked one (IEC 61400-1's practice: alpha eps^(2/3) only sets the
level). IEC's parameters: L = 0.8 Lambda_1, Lambda_1 = 0.7 z (z <= 60 m), Gamma = 3.9.

Against hipersim 0.1.22 (DTU Wind Energy) on the box VALIDATION.md names (2048 x 32 x
32 cells of 0.5 m, L = 5.6 m; 2 cores, AMD EPYC): 1.0 s against 3.1 s, 212 against
438 MB peak, sigma_v/sigma_u 0.75 +- 0.03 against 0.78 +- 0.10 and sigma_w/sigma_u
0.61 +- 0.02 against 0.55 +- 0.03 over three seeds, with numpy and scipy only
(hipersim adds xarray, netCDF4 and h5netcdf).
"""

from dataclasses import dataclass

import numpy as np
from scipy.special import hyp2f1

#: Gamma of IEC 61400-1 Annex C
IEC_GAMMA = 3.9


@dataclass(frozen=True)
class MannBox:
    """A box of Mann turbulence: `velocity` (3, n1, n2, n3) float32 m/s, components
    (u, v, w) along (x, y, z), cell (dx, dy, dz) m, periodic in every direction."""

    velocity: np.ndarray
    spacing: tuple[float, float, float]
    #: (3,) (m/s)^2: each component's variance taken out above a grid's cutoff (made
    #: with `grid_cell`; zeros otherwise), at the box's scaling
    cut_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.velocity.shape[1:])


def iec_length_scale(height: float) -> float:
    """m: Mann's L for a hub or reference height (m), 0.8 Lambda_1 with Lambda_1 =
    0.7 min(z, 60 m) [IEC 61400-1 Annex C]."""
    return 0.8 * 0.7 * min(height, 60.0)


def eddy_lifetime(kL: np.ndarray, gamma: float) -> np.ndarray:
    """beta(k): Mann's eddy lifetime Gamma (kL)^(-2/3) / sqrt(2F1(1/3, 17/6; 4/3;
    -(kL)^-2)), in units of the inverse shear; kL (any shape) > 0."""
    kL = np.maximum(kL, 1e-3)  # the longest eddies live at most this long: their
    # lifetime grows as (kL)^-1 and the box holds none longer than its size
    return (
        gamma * kL ** (-2.0 / 3.0) / np.sqrt(hyp2f1(1.0 / 3.0, 17.0 / 6.0, 4.0 / 3.0, -(kL**-2.0)))
    )


def _tensor_root(k1, k2, k3, length, gamma):
    """Mann's C (3, 3, ...) at the wave numbers k1, k2, k3 (rad/m, broadcast), for
    alpha eps^(2/3) = 1; 0 at k = 0."""
    k1, k2, k3 = np.broadcast_arrays(k1, k2, k3)
    ksq = k1**2 + k2**2 + k3**2
    zero = ksq == 0.0
    ksq = np.where(zero, 1.0, ksq)
    beta = eddy_lifetime(np.sqrt(ksq) * length, gamma)
    k30 = k3 + beta * k1
    k0sq = k1**2 + k2**2 + k30**2
    horizontal = k1**2 + k2**2
    on_axis = horizontal == 0.0  # k along z: no shear acts on it
    horizontal = np.where(on_axis, 1.0, horizontal)
    c1 = beta * k1**2 * (k0sq - 2.0 * k30**2 + beta * k1 * k30) / (ksq * horizontal)
    c2 = (k2 * k0sq * horizontal**-1.5) * np.arctan2(
        beta * k1 * np.sqrt(horizontal), k0sq - k30 * k1 * beta
    )
    no_k1 = k1 == 0.0
    safe_k1 = np.where(no_k1, 1.0, k1)
    zeta1 = np.where(no_k1, -beta, c1 - k2 / safe_k1 * c2)
    zeta2 = np.where(no_k1, 0.0, k2 / safe_k1 * c1 + c2)
    zeta1 = np.where(on_axis, 0.0, zeta1)
    zeta2 = np.where(on_axis, 0.0, zeta2)
    kL0 = np.sqrt(k0sq) * length
    energy = length ** (5.0 / 3.0) * kL0**4 / (1.0 + kL0**2) ** (17.0 / 6.0)
    k0sq = np.where(zero, 1.0, k0sq)
    scale = np.where(zero, 0.0, np.sqrt(energy / (4.0 * np.pi * k0sq**2)))
    stretch = k0sq / ksq
    return scale * np.array(
        [
            [k2 * zeta1, k30 - k1 * zeta1, -k2],
            [k2 * zeta2 - k30, -k1 * zeta2, k1],
            [k2 * stretch, -k1 * stretch, np.zeros_like(k1)],
        ]
    )


#: cells from the zero wave number across the wind and up, and k1 L below which (Mann
#: 1998's recommendation), whose tensor is the window's mean
AVERAGED_CELLS = 2
AVERAGED_K1 = 3.0
#: points per direction of the window's average, over +-1 cell
CELL_SAMPLES = 7


def _cell_mean_root(k1, k2, k3, dk2, dk3, offsets, length, gamma):
    """A root B (3, 3, len(k2), len(k3)) with B B^T Mann's Phi seen through the box's
    window across the wind and up: Phi averaged over k2 - q2, k3 - q3 with the weight
    sinc^2(q2 L2 / 2) sinc^2(q3 L3 / 2), |q| up to one cell [Mann 1998, eqs. 46-47:
    a box only a few L across samples the tensor where it changes within a cell; at the
    cell's centre the variance across the wind and up comes out wrong, w's 1.1x u's in
    a 16 m box at L = 5.6 m]. The mean is no longer of rank 2, so the field is
    divergence-free only away from these cells. offsets: in cells, in [-1, 1]."""
    weight = np.sinc(offsets) ** 2  # sinc(x) = sin(pi x) / (pi x): q L / 2 = pi offset
    q2 = (offsets * dk2)[:, None, None, None]  # (S, 1, 1, 1)
    q3 = (offsets * dk3)[None, :, None, None]  # (1, S, 1, 1)
    c = _tensor_root(k1, k2[None, None, :, None] - q2, k3[None, None, None, :] - q3, length,
                     gamma)  # fmt: skip  # (3, 3, S, S, n2, n3)
    w = (weight[:, None] * weight[None, :]) / np.sum(weight) ** 2
    mean = np.einsum("st,ikstab,jkstab->abij", w, c, c)
    values, vectors = np.linalg.eigh(mean)
    root = vectors * np.sqrt(np.maximum(values, 0.0))[..., None, :]  # V sqrt(L): B B^T
    return np.moveaxis(root, (2, 3), (0, 1))


def particle_grid_filter(k1, k2, k3, h: float):
    """The particle-to-grid transfer's filter on a velocity field, prod_a sinc^2(k_a h /
    2) at wave numbers (1/m; broadcast together): the hat of half-width h of P2G,
    averaged over particles spread uniformly. Within the kept band |k| <= pi / (2 h)
    it is at least 0.53 (the band's corner on the diagonal)."""
    out = 1.0
    for k in (k1, k2, k3):
        out = out * np.sinc(np.asarray(k) * h / (2.0 * np.pi)) ** 2
    return out


#: wave numbers a batch of k1 planes holds in `mann_box` (about 40 float64 temporaries
#: of this size, 20 MB): few enough Python steps that a 4096-plane box is not made one
#: plane at a time (4,096 passes of a few hundred wave numbers took 2.4 of its 3.6 s)
BATCH_WAVE_NUMBERS = 65536


def _planes_per_batch(n2: int, n3: int) -> int:
    """k1 planes of (n2, n3/2 + 1) wave numbers in one batch of `mann_box`."""
    return max(1, BATCH_WAVE_NUMBERS // (n2 * (n3 // 2 + 1)))


def mann_box(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    length: float,
    sigma_u: float,
    seed: int,
    gamma: float = IEC_GAMMA,
    grid_cell: float | None = None,
    walls: bool = False,
) -> MannBox:
    """A seeded Mann box of `shape` (n1, n2, n3) cells of `spacing` (m), Mann's length
    scale `length` (m) and shear distortion `gamma`, scaled to the standard deviation
    `sigma_u` (m/s) of its u. The same arguments give the same bits. Memory: the box
    (3 n1 n2 n3 float32) and the three noise half-spectra (3 n1 n2 (n3/2 + 1)
    complex128), which become the velocity's in place, one x-plane of wave numbers at
    a time.

    grid_cell (m): the cell h of a particle grid that will hold the field (the FLIP
    wind): the box keeps only the wave numbers |k| <= pi / (2 h) (wavelengths of four
    cells and more), those the grid carries; the grid's transfers damp narrower eddies
    within a few metres (at 4 m downwind of the inflow, 8 m-long structures one or two
    cells across had lost half their variance), so the inflow hands that share to the
    sub-grid e instead (`MannBox.cut_variance`), and the kept band is divided by the
    particle-to-grid transfer's filter (`particle_grid_filter`), so that the grid's
    wind holds Mann's spectrum over it rather than the hat's smoothing of it (at t = 0
    a 3.3 m eddy kept half its v power through the hat and the probe's interpolation).
    The scaling to sigma_u is that of the whole field as Mann's tensor gives it, before
    the cut and the filter's compensation.

    walls: the box's floor and top are a ground and a lid (the FLIP wind's slip walls):
    the field is made twice as tall (2 n3 cells) and mirrored, u and v even and w odd
    about z = 0 (the method of images), which makes w = 0 at z = 0 and z = n3 d3 and
    keeps the field divergence-free; the box returned holds the n3 + 1 planes z = 0 ..
    n3 d3. Far from the walls the variance is the tensor's; at them w's goes to zero
    and u's and v's double (the walls' blocking; Hunt & Graham 1978 give 1.5 for
    isotropic turbulence). Without it a periodic box's w crosses the walls, and the
    projection takes that w out of the air as it enters (25-40% of sigma_w 3-9 m up a
    12 m box).
    """
    n1, n2, n3 = (int(n) for n in shape)
    d1, d2, d3 = (float(d) for d in spacing)
    height = n3
    if walls:
        n3 = 2 * n3
    rng = np.random.default_rng(seed)
    spectra = [np.fft.rfftn(rng.standard_normal((n1, n2, n3))) for _ in range(3)]
    k1 = 2.0 * np.pi * np.fft.fftfreq(n1, d1)
    k2 = 2.0 * np.pi * np.fft.fftfreq(n2, d2)[:, None]
    k3 = 2.0 * np.pi * np.fft.rfftfreq(n3, d3)[None, :]
    level = np.sqrt((2.0 * np.pi) ** 3 / (d1 * d2 * d3))  # sqrt(N (2 pi)^3 / V)
    # the wave numbers near the box's own across the wind and up, where Phi changes
    # within a cell: Phi seen through the box's window (`_cell_mean_root`)
    near2 = np.flatnonzero(np.abs(np.fft.fftfreq(n2) * n2) <= AVERAGED_CELLS)
    near3 = np.flatnonzero(np.fft.rfftfreq(n3) * n3 <= AVERAGED_CELLS)
    dk2, dk3 = 2.0 * np.pi / (n2 * d2), 2.0 * np.pi / (n3 * d3)
    offsets = np.linspace(-1.0, 1.0, CELL_SAMPLES)
    planes = _planes_per_batch(n2, n3)
    for first in range(0, n1, planes):  # a batch of k1 planes at a time: the tensor is
        # (3, 3, planes, n2, n3/2+1); every operation is per wave number, so the batch's
        # size changes no bit
        batch = slice(first, min(first + planes, n1))
        # i C: C is odd in k, so i C n is Hermitian (a real field)
        root = _tensor_root(k1[batch, None, None], k2[None], k3[None], length, gamma) * 1j
        for b, a in enumerate(range(batch.start, batch.stop)):
            if abs(k1[a]) < AVERAGED_K1 / length:
                near = _cell_mean_root(k1[a], k2[near2, 0], k3[0, near3], dk2, dk3, offsets,
                                       length, gamma)  # fmt: skip
                # even in k: B n is Hermitian
                root[:, :, b, near2[:, None], near3[None, :]] = near
        n = [spectra[j][batch].copy() for j in range(3)]  # these planes' noise
        for i in range(3):
            spectra[i][batch] = level * (root[i, 0] * n[0] + root[i, 1] * n[1] + root[i, 2] * n[2])
    # the Nyquist planes of even sizes are their own mirror: no Hermitian partner holds
    # their C's sign, so they are left empty (their share of the variance is ~(kL)^-2/3)
    for i in range(3):
        spectra[i][0, 0, 0] = 0.0  # the window lends the mean some variance: the mean
        # wind is the profile's, not the box's
        if n1 % 2 == 0:
            spectra[i][n1 // 2] = 0.0
        if n2 % 2 == 0:
            spectra[i][:, n2 // 2] = 0.0
        if n3 % 2 == 0:
            spectra[i][:, :, n3 // 2] = 0.0
    # Parseval: each component's variance, whole and above the grid's cutoff
    twice = np.full(n3 // 2 + 1, 2.0)  # the half-spectrum's modes stand for two
    twice[0] = 1.0
    if n3 % 2 == 0:
        twice[-1] = 1.0
    whole, cut = np.zeros(3), np.zeros(3)
    if grid_cell is not None:
        for first in range(0, n1, planes):  # batch by batch: no (n1, n2, n3/2+1)
            # temporaries; the sums go plane by plane, in the planes' order
            batch = slice(first, min(first + planes, n1))
            ka = k1[batch, None, None]
            beyond = ka**2 + k2**2 + k3**2 > (np.pi / (2.0 * grid_cell)) ** 2
            # the particle-to-grid hat's filter, taken out of what is kept
            gain = 1.0 / particle_grid_filter(ka, k2, k3, grid_cell)
            for i in range(3):
                power = twice * np.abs(spectra[i][batch]) ** 2
                for b in range(power.shape[0]):
                    whole[i] += power[b].sum()
                    cut[i] += power[b][beyond[b]].sum()
                spectra[i][batch][beyond] = 0.0
                spectra[i][batch] *= gain
        whole, cut = whole / (n1 * n2 * n3) ** 2, cut / (n1 * n2 * n3) ** 2
    velocity = np.empty((3, n1, n2, n3), dtype=np.float32)
    for i in range(3):
        velocity[i] = np.fft.irfftn(spectra[i], s=(n1, n2, n3), axes=(0, 1, 2))
        spectra[i] = None  # free each half-spectrum once it is transformed
    if grid_cell is None:
        std = float(np.std(velocity[0], dtype=np.float64))
    else:
        std = float(np.sqrt(whole[0]))
    scale = sigma_u / std if std > 0.0 else 1.0
    velocity *= np.float32(scale)
    if walls:  # the images: planes k and n3 - k (mod n3), k = 0 .. height
        image = (n3 - np.arange(height + 1)) % n3
        mirrored = np.empty((3, n1, n2, height + 1), dtype=np.float32)
        for i, sign in enumerate((1.0, 1.0, -1.0)):
            pairs = velocity[i, :, :, : height + 1] + np.float32(sign) * velocity[i][:, :, image]
            mirrored[i] = pairs * np.float32(np.sqrt(0.5))  # each plane and its image
        mirrored[2, :, :, 0] = 0.0  # exactly: the planes are their own images there
        mirrored[2, :, :, height] = 0.0
        velocity = mirrored
    return MannBox(velocity, (d1, d2, d3), tuple(float(c) for c in cut * scale**2))
