"""The command group every `treewind` command joins, and the error handling they share:
bad input ends with a one-paragraph message on stderr and exit status 2."""

import functools
from pathlib import Path

import click

from treewind import __version__
from treewind.errors import TreewindInputError, short
from treewind.kernels import threads


class InputError(click.ClickException):
    """Shown as 'Error: <message>' with exit status 2 (the status of usage errors)."""

    exit_code = 2


def reports_input_errors(command):
    """Turn TreewindInputError and file-system errors into InputError."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except TreewindInputError as exc:
            raise InputError(str(exc)) from None
        except OSError as exc:
            raise InputError(_os_error_message(exc)) from None

    return wrapper


#: characters of a path quoted in a message (longer ones are cut, their length given)
PATH_CHARS = 300


def _os_error_message(exc: OSError) -> str:
    """One line for a file-system error. Writing below a path whose parent is a file
    fails with "File exists" (mkdir) or "Not a directory" (open): name that file. A
    path is quoted as a short excerpt (a 300 kB name fails with "File name too long")."""
    name = short(str(exc.filename), PATH_CHARS) if exc.filename else None
    if isinstance(exc, FileExistsError | NotADirectoryError) and exc.filename:
        in_the_way = _file_in_the_way(exc.filename)
        if in_the_way is not None:
            blocker = short(str(in_the_way), PATH_CHARS)
            return f"cannot write '{name}': '{blocker}' is a file, not a folder."
    where = f" '{name}'" if name else ""
    return f"cannot write or read{where}: {exc.strerror or exc}."


def _file_in_the_way(path) -> Path | None:
    """The nearest ancestor of `path` that exists and is not a folder, or None."""
    for parent in Path(path).parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _one_paragraph(exc: click.UsageError) -> InputError:
    """click's usage error (an option out of its range, an unknown option or command) as
    a refusal like every other: one paragraph naming the option and where the help is,
    instead of click's usage line, hint and message on three."""
    path = exc.ctx.command_path.split()[1:] if exc.ctx is not None else []
    where = " ".join(["treewind", *path])  # the program's name, however it was invoked
    message = exc.format_message().strip()
    if message.endswith((".", "?", "!")):
        return InputError(f"{message} See '{where} --help'.")
    return InputError(f"{message}; see '{where} --help'.")


class TreewindGroup(click.Group):
    """The command group, whose usage errors (of its own options and of every
    command's) are refused in one paragraph (`_one_paragraph`)."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.exceptions.NoArgsIsHelpError:
            raise
        except click.UsageError as exc:
            raise _one_paragraph(exc) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except click.exceptions.NoArgsIsHelpError:
            raise
        except click.UsageError as exc:
            raise _one_paragraph(exc) from None


@click.group(cls=TreewindGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="treewind")
def cli():
    """treewind animates trees in wind.

    A coarse FLIP wind simulation, two-way coupled with the trees on its grid,
    a k-epsilon turbulence budget and a spectral noise texture for the
    sub-grid gusts (after A. Selino, Coherent Turbulence, BYU 2011).

    Commands available in this release:

    \b
      treewind simulate configs/demo.yaml   run a config: npz cache per frame,
                                         EXR wind slices
      treewind slices out/run           quick-look PNGs of a run's EXR slices
      treewind preview out/run          MP4/GIF of the branches over time
      treewind analyze out/run          tortuosity, sheltering, loads, plots
      treewind sweep sweep.yaml         many runs over axes of values, on Dask
      treewind tree quaking_aspen --stats -o aspen.glb   build and inspect one tree
      treewind noise -o texture.exr     the spectral noise velocity texture
      treewind config check run.yaml    validate a run config, print it resolved
      treewind config schema            the JSON Schema of run configs

    Run 'treewind COMMAND --help' for the options of each.

    Threads: numba's (NUMBA_NUM_THREADS, default one per core) go to a kernel only
    where its work pays for them; TREEWIND_THREADS=serial|parallel overrides that. The
    output is the same bits at any thread count.
    """
    try:
        threads.policy()
    except TreewindInputError as exc:
        raise InputError(str(exc)) from None
