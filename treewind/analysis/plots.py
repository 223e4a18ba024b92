"""Figures people look at. Matplotlib with the Agg backend; every figure is written
atomically."""

import os
from pathlib import Path

import numpy as np

from treewind.io.atomic import atomic_path
from treewind.physics.noise import (
    NoiseTexture,
    radial_spectral_density,
    secant_slope,
    wind_spectrum,
)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_noise_spectrum(texture: NoiseTexture, path: str | os.PathLike) -> Path:
    """Radial 2D spectral density of each raw component against P_v, log-log.

    The raw field is `velocity * raw_rms` (see treewind.physics.noise); its density
    should follow P_v(f) [Selino 2011, eq. 3.9] inside the band and vanish outside.
    """
    p = texture.params
    plt = _pyplot()
    nyquist = p.fps / 2.0
    df = p.fps / p.size
    edges = np.geomspace(df / 2, nyquist * np.sqrt(2), 80)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    fb = np.geomspace(max(p.min_freq, df), p.max_freq, 200)
    model = wind_spectrum(fb, p.mean_wind, p.kappa)
    floor = model.min() * 1e-3  # show three decades below the band; the rest is round-off
    outside_max = 0.0
    for i, (axis, colour) in enumerate(
        zip("xyz", ("tab:red", "tab:green", "tab:blue"), strict=True)
    ):
        raw = texture.velocity[:, :, i].astype(np.float64) * texture.raw_rms[i]
        f, density = radial_spectral_density(raw, p.fps, edges)
        keep = np.isfinite(density) & (density > floor)
        outside_max = max(outside_max, float(np.nanmax(np.where(keep, 0.0, density))))
        ax.loglog(f[keep], density[keep], ".", color=colour, ms=4, label=f"texture V.{axis}")
    ax.set_ylim(bottom=floor, top=model.max() * 10)
    ax.set_xlim(edges[0], edges[-1])
    ax.text(
        0.98,
        0.03,
        f"elsewhere: density <= {outside_max:.1e} (round-off)",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize=7,
        color="0.4",
    )
    ax.loglog(fb, model, "k-", lw=1.2, label=r"$P_v(f)=u/(1+\kappa f/u)^{5/3}$ [eq. 3.9]")
    for edge in (p.min_freq, p.max_freq):
        if edge > 0:
            ax.axvline(edge, color="0.6", ls="--", lw=0.8)
    title = f"noise texture {p.size}$^2$, {p.fps:g} fps, band {p.min_freq:g}-{p.max_freq:g} Hz"
    if p.min_freq > 0:
        title += f"\nsecant slope of $P_v$ over the band: {secant_slope(p):.3f}"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("radial frequency |f| (Hz)")
    ax.set_ylabel(r"2D spectral density (m/s Hz$^{-2}$)")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, which="both", alpha=0.25)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def plot_slice(channels: dict, attributes: dict, path: str | os.PathLike) -> Path:
    """Quick look at one EXR slice: wind speed |u| and k side by side, each with its
    colour bar, axes in metres (`treewind.io.slices` for the layout)."""
    plt = _pyplot()
    speed = np.sqrt(sum(channels[f"u.{c}"].astype(np.float64) ** 2 for c in "xyz"))
    k = channels["k"].astype(np.float64)
    rows, cols = speed.shape
    cell = attributes["treewind:cell"]
    origin = np.asarray(attributes["treewind:origin"], dtype=np.float64)
    col_axis = "xyz".index(attributes["treewind:columns"])
    row_axis = "xyz".index(attributes["treewind:rows"])
    left, bottom = origin[col_axis] - cell / 2, origin[row_axis] - cell / 2
    extent = (left, left + cols * cell, bottom, bottom + rows * cell)
    aspect = rows / cols
    fig, axes = plt.subplots(1, 2, figsize=(11, max(2.5, 5.2 * aspect) + 0.8), dpi=110)
    for ax, field, label, cmap in (
        (axes[0], speed, "|u| (m/s)", "viridis"),
        (axes[1], k, "k (m²/s²)", "magma"),
    ):
        image = ax.imshow(field, extent=extent, origin="upper", cmap=cmap, interpolation="nearest")
        ax.set_xlabel(f"{attributes['treewind:columns']} (m)")
        ax.set_ylabel(f"{attributes['treewind:rows']} (m)")
        fig.colorbar(image, ax=ax, label=label, shrink=0.85)
    fig.suptitle(
        f"{Path(path).stem}: {attributes['treewind:axis']} = {attributes['treewind:at']:g} m,"
        f" t = {attributes['treewind:time']:.2f} s (frame {attributes['treewind:frame']})"
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def plot_paths(tracks, lengths: np.ndarray, path: str | os.PathLike) -> Path:
    """Motion paths coloured by path length, from the side (along the wind against z)
    and from above (the thesis's Fig. 4.2 style: all paths as one LineCollection each,
    rasterised so that thousands of paths stay a light file)."""
    from matplotlib.collections import LineCollection

    plt = _pyplot()
    wind = np.asarray(tracks.wind, dtype=np.float64)
    across = np.array([-wind[1], wind[0], 0.0])
    p = tracks.position  # (T, k, 3)
    views = (
        ("seen from the side", p @ wind, p[..., 2], "along the wind (m)", "z (m)"),
        ("seen from above", p @ wind, p @ across, "along the wind (m)", "across the wind (m)"),
    )
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), dpi=120)
    norm = plt.Normalize(float(np.nanmin(lengths)), float(np.nanmax(lengths)) + 1e-12)
    for ax, (title, h, v, xlabel, ylabel) in zip(axes, views, strict=True):
        segments = np.stack([h.T, v.T], axis=-1)  # (k, T, 2)
        lines = LineCollection(segments, cmap="plasma", norm=norm, linewidths=0.6)
        lines.set_array(lengths)
        lines.set_rasterized(True)
        ax.add_collection(lines)
        ax.autoscale()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    fig.colorbar(lines, ax=axes, label="path length (m)", shrink=0.85)
    fig.suptitle(f"{Path(tracks.source).name}: {tracks.count} paths over {np.ptp(tracks.t):.1f} s")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def plot_metric_histograms(values: dict[str, dict], metrics, path: str | os.PathLike) -> Path:
    """Histograms of each metric over the paths, one colour per source."""
    plt = _pyplot()
    cols = 4
    rows = int(np.ceil(len(metrics) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), dpi=110)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        data = [v[metric][np.isfinite(v[metric])] for v in values.values()]
        finite = np.concatenate([d for d in data if d.size]) if any(d.size for d in data) else []
        if len(finite):
            bins = np.histogram_bin_edges(finite, bins=25)
            for name, d in zip(values, data, strict=True):
                ax.hist(d, bins=bins, alpha=0.55, label=Path(name).name)
        ax.set_title(metric, fontsize=9)
    for ax in axes.ravel()[len(metrics) :]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def plot_tip_spectrum(sources: dict, path: str | os.PathLike) -> Path:
    """Power spectral density of tip displacement (Welch, mean over the paths and the
    three axes), one line per source, log-log."""
    from scipy.signal import welch

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    for name, tracks in sources.items():
        fs = 1.0 / float(np.median(np.diff(tracks.t)))
        x = tracks.position - tracks.position.mean(axis=0)
        f, pxx = welch(x, fs=fs, axis=0, nperseg=min(len(tracks.t), 128), detrend="linear")
        ax.loglog(f[1:], pxx[1:].mean(axis=(1, 2)), label=Path(name).name)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("tip displacement PSD (m²/Hz)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def plot_base_moments(t: np.ndarray, moment: np.ndarray, path: str | os.PathLike) -> Path:
    """Base bending moment |M| (N m) against time, one line per tree; moment (T, trees)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=120)
    for tree in range(moment.shape[1]):
        ax.plot(t, moment[:, tree], lw=0.8, label=f"tree {tree}" if moment.shape[1] <= 10 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("base bending moment (N m)")
    if moment.shape[1] <= 10:
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)
