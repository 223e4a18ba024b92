"""`treewind analyze` (tortuosity, sheltering, loads) and `treewind slices` (previews of
a run's EXR slices)."""

import sys
from pathlib import Path

import click
import numpy as np

from treewind.cli.base import InputError, cli, reports_input_errors
from treewind.errors import short


@cli.command()
@click.argument("sources", metavar="SOURCE...", nargs=-1, required=True)
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder for stats and plots (default: SOURCE/analysis for one run,"
              " ./analysis otherwise).")  # fmt: skip
@click.option("--start", type=float, help="Start of the window in s (default: skip 100"
              " frames or half the run, whichever is shorter).")  # fmt: skip
@click.option("--end", type=float, help="End of the window in s (default: the end).")
@click.option("--select", default="tips", show_default=True,
              help="Segments whose tips are tracked: tips, all, order:N or above:H"
              " (tip above H m at rest).")  # fmt: skip
@click.option("--tree", "trees", type=int, multiple=True, help="Only this tree (repeatable).")
@click.option("--units", default="m", show_default=True, type=click.Choice(["m", "cm", "mm"]),
              help="Units of the positions in CSV tracks.")  # fmt: skip
@click.option("--band", nargs=2, type=float, default=(1.6, 7.0), show_default=True,
              metavar="LOW HIGH", help="Frequency band in Hz of the tips' band speed (the"
              " RMS of their velocity in it; default the thesis's noise band).")  # fmt: skip
@click.option("--step", type=float, default=None, metavar="M",
              help="Resample every path at this one step, in m, before its turning-angle"
              " metrics (sinuosity, E-max, direction autocorrelation), so that runs"
              " compare at one scale (default: each path's median raw step; sinuosity"
              " goes as 1/sqrt(step)).")  # fmt: skip
@click.option("--plots/--no-plots", default=True, show_default=True,
              help="Also write the PNG plots (about 3 s); --no-plots: stats.json and"
              " stats.csv only.")  # fmt: skip
@reports_input_errors
def analyze(sources, out_dir, start, end, select, trees, units, band, step, plots):
    """Tortuosity of motion paths, sheltering and wind loads, with plots.

    Each SOURCE is a run folder written by 'treewind simulate', a CSV of recorded
    tracks (columns track, t, x, y, z) or a C3D motion-capture file. Writes stats.json,
    stats.csv and PNG plots (motion paths, metric histograms, tip-motion spectrum, base
    moments); with two or more sources also compare.csv, each against the first, with
    the difference of medians and its bootstrap 95% interval.

    Frames of a run's window that are missing from its cache/ or damaged (a file that
    cannot be read) are skipped with a warning naming them, and listed in stats.json
    under frames_skipped; a damaged topology.npz, CSV or C3D file is refused, naming
    the file and the row or key.

    \b
      treewind analyze out/demo
      treewind analyze out/with_tke out/without_tke -o out/compare
      treewind analyze out/demo mocap.c3d --start 2
      treewind analyze out/with_tke out/without_tke --step 0.002
    """
    from treewind.analysis.report import analyze as run_analysis

    if out_dir is None:
        first = Path(sources[0])
        out_dir = first / "analysis" if len(sources) == 1 and first.is_dir() else Path("analysis")
    low, high = band
    if not (np.isfinite(low) and np.isfinite(high) and 0 <= low < high):
        raise InputError(
            f"--band {low:g} {high:g}: give two finite frequencies in Hz, 0 <= LOW < HIGH."
        )
    for name, value in (("--start", start), ("--end", end)):
        if value is not None and not np.isfinite(value):
            raise InputError(f"{name} {value:g}: give a finite time in s.")
    if step is not None and not (np.isfinite(step) and step > 0):
        raise InputError(f"--step {step:g}: give a finite resampling step in m, above 0.")

    def warn(line: str) -> None:
        click.echo(f"warning: {line}", err=True)

    report = run_analysis(
        list(sources), out_dir, start, end, select, list(trees) or None, units, (low, high), warn,
        step, plots,
    )  # fmt: skip
    for label, entry in report.items():
        if label == "comparisons":
            continue
        m = entry["metrics"]["all"]
        line = (
            f"{label}: {entry['paths']} paths ({m['straightness']['n']} moving more than 1 mm),"
            f" {entry['window_s'][0]:.2f}-{entry['window_s'][1]:.2f} s;"
            f" straightness {m['straightness']['median']:.3f},"
            f" tortuosity {m['tortuosity']['median']:.2f},"
            f" fractal dimension {m['fractal_dimension']['median']:.3f},"
            f" E-max a {m['emax_a']['median']:.3f}"
        )
        if "stand" in entry:
            st = entry["stand"]
            line += (
                "; crown sheltering (leeward/windward tip motion)"
                f" {st['crown_sheltering_median']:.2f}"
            )
            if np.isfinite(st["sheltering_index"]):
                line += f", stand sheltering index {st['sheltering_index']:.2f}"
        click.echo(line)
    for name, rows in report.get("comparisons", {}).items():
        click.echo(f"{name}:")
        for r in rows:
            click.echo(
                f"  {r['metric']:<27} {r['a']:10.4g} {r['b']:10.4g}  diff {r['difference']:+.4g}"
                f"  [{r['ci_low']:+.4g}, {r['ci_high']:+.4g}]"
            )
    click.echo(f"wrote stats.json, stats.csv{' and plots' if plots else ''} to {out_dir}")


@cli.command()
@click.argument("run_dir", metavar="RUN_DIR", type=click.Path(file_okay=False))
@click.option("--png", "png", is_flag=True, help="Render each slice as a PNG (the default).")
@click.option("--name", "names", multiple=True, help="Only the slices of this name (repeatable).")
@click.option("--every", default=1, show_default=True, type=click.IntRange(min=1),
              help="Only every N-th file of each slice.")  # fmt: skip
@reports_input_errors
def slices(run_dir, png, names, every):
    """Quick-look PNGs of a run's EXR wind slices.

    Each RUN_DIR/exr/NAME.NNNN.exr becomes RUN_DIR/exr_png/NAME.NNNN.png: wind speed and
    tke side by side with colour bars, axes in metres. Every file's header is checked
    before the first PNG is written (a file that is not a treewind slice is refused,
    named); pixels that are NaN or infinite are left blank, with a warning.

    \b
      treewind slices out/demo
      treewind slices out/demo --name canopy --every 4
    """
    from treewind.io.slices import check_slice, nonfinite_pixels, read_slice

    run = Path(run_dir)
    if not run.is_dir():
        raise InputError(
            f"{run}: no EXR slices, as there is no such folder (give a run folder that"
            " 'treewind simulate' wrote)."
        )
    folder = run / "exr"
    files = sorted(folder.glob("*.exr")) if folder.is_dir() else []
    found = sorted({f.name.split(".")[0] for f in files})
    if names:
        files = [f for f in files if f.name.split(".")[0] in names]
    if not files:
        wanted = f" named {', '.join(names)}" if names else ""
        there = f" (it has {', '.join(short(n, 40) for n in found[:10])})" if found else ""
        raise InputError(
            f"{run}: no EXR slices{wanted} in {folder}{there}; a run writes them when its"
            " config has output.exr.slices."
        )
    by_name: dict[str, list[Path]] = {}
    for f in files:
        by_name.setdefault(f.name.split(".")[0], []).append(f)
    chosen = [f for group in by_name.values() for f in group[::every]]
    out = run / "exr_png"
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file, not a folder; the PNGs are written in that folder.")
    for f in chosen:  # every header before the first PNG: a bad file stops nothing midway
        check_slice(f)
    from tqdm import tqdm

    from treewind.analysis.plots import plot_slice  # matplotlib: seconds to import

    for f in tqdm(chosen, unit="slice", disable=not sys.stderr.isatty()):
        channels, attributes = read_slice(f)
        blank_velocity, blank_k = nonfinite_pixels(channels)
        if blank_velocity or blank_k:
            click.echo(
                f"warning: {f}: {blank_velocity} pixel(s) of the velocity and {blank_k} of k"
                " are NaN or infinite; they are left blank in the PNG.",
                err=True,
            )
        plot_slice(channels, attributes, out / (f.stem + ".png"))
    click.echo(f"wrote {len(chosen)} PNG(s) to {out}")
