"""The check every case of the hostile-input corpus makes (issue 22): a `treewind`
command given bad input ends with exit status 2 and one paragraph that names the
problem, never a traceback, a hang or a runaway allocation.

`assert_refused(args, *fragments)` runs the command in this process (click's
CliRunner: no interpreter start-up per case) and asserts:

- exit status 2, and the output is one paragraph starting "Error:" (no blank line
  inside it, no usage lines of click's before it), holding every fragment
  (case-insensitive) and no "Traceback";
- no exception escaped to the runner (a crash is not a refusal);
- the Python heap (numpy's arrays included: numpy reports them to tracemalloc) peaked
  under `megabytes`, and the case took under `seconds` of wall time;
- no Python warning (a numpy RuntimeWarning before the error is noise to a user);
- a message of at most `max_chars` characters (a rejected 300 kB value must not be
  echoed back whole).
"""

import time
import tracemalloc
import warnings

from click.testing import CliRunner

from treewind.cli import cli

#: limits of one refused case: generous for a 2-core CI machine, far below what a
#: runaway allocation or a hang takes (tens of seconds, several GB)
SECONDS, MEGABYTES, MAX_CHARS = 5.0, 200.0, 2000


def run_cli(args, stdin: str | bytes | None = None):
    """(result, seconds, peak MB, warnings) of `treewind ARGS` run in this process."""
    runner = CliRunner()
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = runner.invoke(cli, [str(a) for a in args], input=stdin)
        seconds = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return result, seconds, peak / 2**20, caught


def assert_refused(
    args,
    *fragments: str,
    stdin: str | bytes | None = None,
    seconds: float = SECONDS,
    megabytes: float = MEGABYTES,
    max_chars: int = MAX_CHARS,
):
    """Run `treewind ARGS`; assert it is refused as the module docstring says. Returns
    the message."""
    result, took, peak, caught = run_cli(args, stdin)
    output = result.output
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(f"treewind {args} crashed: {result.exception!r}\n{output}")
    assert result.exit_code == 2, f"exit {result.exit_code} for {args}:\n{output}"
    assert "Traceback" not in output, output
    message = output.strip()
    assert message.startswith("Error:") or "\nError:" in message, output
    # one paragraph: no usage lines of click's before it (issue 35), no blank line in it
    assert "Usage:" not in message, f"click's usage lines:\n{output}"
    error = message[message.index("Error:") :]
    assert "\n\n" not in error, f"more than one paragraph:\n{output}"
    assert len(error) <= max_chars, f"{len(error)} characters:\n{error[:500]}..."
    for fragment in fragments:
        assert fragment.lower() in error.lower(), f"{fragment!r} not in:\n{error}"
    assert took < seconds, f"{took:.1f} s for {args}"
    assert peak < megabytes, f"{peak:.0f} MB peak for {args}"
    assert not caught, f"warnings before the error: {[str(w.message) for w in caught]}"
    return error
