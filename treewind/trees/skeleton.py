"""Plain skeleton CSV: one row per segment, `id, parent, x0, y0, z0, x1, y1, z1, radius`.

A header row naming these columns is required (extra columns are ignored; an optional
`radius_tip` column gives a taper). ids are any integers; parent is the id of the parent
segment, or -1 for the root. Rows may come in any order: they are sorted parent-first.
Coordinates in m, z up; the tree is moved so the base of its root is at the origin.

`skeleton_to_tree` builds the tree of every file of segments or cylinders (this CSV and
the QSM formats of `treewind.trees.qsm`) and checks them first, naming the row: at
most MAX_TREE_SEGMENTS segments, whole-number ids and parents that form one tree,
finite coordinates within MAX_COORDINATE_M of the origin, lengths and radii positive
and finite, branch orders and ids whole numbers in range. A tree file is at most
MAX_TREE_FILE_BYTES long.
"""

import csv
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np

from treewind.errors import excerpt
from treewind.state import TreeModel
from treewind.trees.builder import TreeBuilder, TreeError
from treewind.trees.weberpenn import MAX_TREE_SEGMENTS
from treewind.trees.wood import WoodMaterial

REQUIRED_COLUMNS = ("id", "parent", "x0", "y0", "z0", "x1", "y1", "z1", "radius")

#: m: coordinates of a tree file beyond this distance from the origin are refused (a
#: typo or an overflow; georeferenced coordinates, e.g. UTM, stay below it).
MAX_COORDINATE_M = 1e7
#: bytes: the longest tree file read (a text file of MAX_TREE_SEGMENTS cylinders of
#: TreeQSM's 17 columns is ~200 MB; a .mat file's variables, uncompressed, as much).
MAX_TREE_FILE_BYTES = 256 * 2**20
#: ids, parents and branch ids are kept as int64 (int32 for branch ids in the model)
_LARGEST_ID = 2**53  # floats are exact whole numbers below this
_LARGEST_BRANCH = 2**31 - 1


def read_skeleton_csv(path: str | Path, material: WoodMaterial) -> TreeModel:
    """The tree of a skeleton CSV (module docstring), its wood `material`."""
    path = Path(path)
    check_tree_file_size(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in REQUIRED_COLUMNS if c not in header]
            if missing:
                raise TreeError(
                    f"{path}: skeleton CSV lacks column(s) {', '.join(missing)}; the header must"
                    f" name {', '.join(REQUIRED_COLUMNS)} (radius_tip optional)."
                )
            rows = []
            for row in reader:
                if len(rows) == MAX_TREE_SEGMENTS:
                    raise TreeError(
                        f"{path}: more than {MAX_TREE_SEGMENTS:,} segments; a tree file holds"
                        " at most that many."
                    )
                rows.append({k.strip(): v for k, v in row.items() if k})
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise TreeError(f"{path}: cannot read skeleton CSV ({reason}).") from None
    if not rows:
        raise TreeError(f"{path}: skeleton CSV has no segments.")
    has_tip = "radius_tip" in header
    table = {
        column: _csv_numbers(path, rows, column)
        for column in REQUIRED_COLUMNS + (("radius_tip",) if has_tip else ())
    }
    start = np.column_stack([table[c] for c in ("x0", "y0", "z0")])
    end = np.column_stack([table[c] for c in ("x1", "y1", "z1")])
    radius = table["radius"]
    radius_tip = table["radius_tip"] if has_tip else radius
    radius_tip = np.where(np.isnan(radius_tip), radius, radius_tip)  # an empty cell: radius
    return skeleton_to_tree(
        str(path), table["id"], table["parent"], start, end, radius, radius_tip, material
    )


def _csv_numbers(path: Path, rows: list[dict], column: str) -> np.ndarray:
    """One column of a skeleton CSV as float64 (an empty radius_tip is NaN); TreeError
    naming the line of a value that is not a number."""
    values = np.empty(len(rows))
    for k, row in enumerate(rows):
        text = row.get(column)
        if column == "radius_tip" and not (text or "").strip():
            values[k] = np.nan
            continue
        try:
            values[k] = float(text)
        except (TypeError, ValueError):
            shown = "missing" if text is None else excerpt(text)
            raise TreeError(f"{path}: line {k + 2}: {column} is {shown}, not a number.") from None
    return values


def check_tree_file_size(path: Path) -> None:
    """A tree file at `path` is at most MAX_TREE_FILE_BYTES long; TreeError otherwise."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise TreeError(f"{path}: cannot read the tree file ({exc.strerror}).") from None
    if size > MAX_TREE_FILE_BYTES:
        raise TreeError(
            f"{path}: {size / 2**20:,.0f} MB; a tree file is at most"
            f" {MAX_TREE_FILE_BYTES / 2**20:,.0f} MB ({MAX_TREE_SEGMENTS:,} segments)."
        )


def skeleton_to_tree(
    name,
    ids,
    parents,
    start,
    end,
    radius,
    radius_tip,
    material,
    branch=None,
    order=None,
    row: Callable[[int], str] | None = None,
) -> TreeModel:
    """Build a TreeModel from cylinders given by id and parent id, in any order.

    ids, parents (n,) whole numbers (any dtype; parent -1 for the root), start and end
    (n, 3) m, radius and radius_tip (n,) m, branch and order (n,) or None. They are
    checked first (`check_segments`, naming `row(k)` of a bad row k, by default
    "segment <id>"). The cylinders are sorted parent-first (breadth-first from the
    root); when `order` (branch order) is not given it is derived: a child starting a
    new stem (not the first child continuing its parent) has its parent's order + 1.
    """
    row = row or (lambda k: f"segment {_shown(ids[k])}")
    ids, parents, branch, order = check_segments(
        name, ids, parents, start, end, radius, radius_tip, branch, order, row
    )
    n = len(ids)
    position = {int(i): k for k, i in enumerate(ids)}
    children: dict[int, list[int]] = {}
    roots = []
    for k, p in enumerate(parents):
        if p == -1:
            roots.append(k)
        else:
            children.setdefault(position[int(p)], []).append(k)
    if len(roots) != 1:
        raise TreeError(f"{name}: a tree has exactly one root (parent -1); found {len(roots)}.")
    parent_row = np.array([-1 if p == -1 else position[int(p)] for p in parents])
    if roots[0] == 0 and (parent_row[1:] < np.arange(1, n)).all():
        sequence = list(range(n))  # already parent-first: keep the file's order
    else:
        sequence = []
        queue = deque([roots[0]])
        while queue:
            k = queue.popleft()
            sequence.append(k)
            queue.extend(children.get(k, []))
    if len(sequence) != n:
        cut_off = sorted(set(range(n)) - set(sequence))
        raise TreeError(
            f"{name}: {len(cut_off)} segment(s), {row(cut_off[0])} the first, are not connected"
            " to the root (their parents form a cycle)."
        )
    sequence = np.array(sequence)
    new_index = np.empty(n, dtype=np.int64)
    new_index[sequence] = np.arange(n)
    parent_new = np.where(parent_row[sequence] == -1, -1, new_index[parent_row[sequence]])
    if order is None or branch is None:
        derived_order = np.zeros(n, dtype=np.int64)
        derived_branch = np.zeros(n, dtype=np.int64)
        next_branch = 1
        axis = end - start  # original row order; lengths checked positive
        direction = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        for j in range(1, n):
            p = parent_new[j]
            siblings = children[sequence[p]]
            # the child whose direction best continues the parent keeps the parent's stem
            best = max(siblings, key=lambda s: float(np.sum(direction[s] * direction[sequence[p]])))
            if sequence[j] == best:
                derived_order[j], derived_branch[j] = derived_order[p], derived_branch[p]
            else:
                derived_order[j], derived_branch[j] = derived_order[p] + 1, next_branch
                next_branch += 1
        order = derived_order if order is None else order[sequence]
        branch = derived_branch if branch is None else branch[sequence]
    else:
        order, branch = order[sequence], branch[sequence]
    origin = start[roots[0]]
    builder = TreeBuilder(name)
    builder.add_segments(
        parent_new,
        start[sequence] - origin,
        end[sequence] - origin,
        radius[sequence],
        radius_tip[sequence],
        order,
        branch,
    )
    return builder.finalize(material)


def check_segments(name, ids, parents, start, end, radius, radius_tip, branch, order, row):
    """Check the columns of a tree file as the module docstring says, before any is
    used; return ids, parents, branch and order as int64 (branch and order None when
    not given). TreeError naming `row(k)` of the first bad row k otherwise."""
    n = len(ids)
    if n == 0:
        raise TreeError(f"{name}: the file has no segments.")
    if n > MAX_TREE_SEGMENTS:
        raise TreeError(f"{name}: {n:,} segments; a tree file holds at most {MAX_TREE_SEGMENTS:,}.")
    for what, values, shape in (
        ("parents", parents, (n,)),
        ("start", start, (n, 3)),
        ("end", end, (n, 3)),
        ("radius", radius, (n,)),
        ("radius_tip", radius_tip, (n,)),
        ("branch", branch, (n,)),
        ("order", order, (n,)),
    ):
        if values is not None and np.shape(values) != shape:
            raise TreeError(f"{name}: {what} has shape {np.shape(values)}, not {shape}.")

    def refuse(bad: np.ndarray, why: str, values=None) -> None:
        refuse_rows(name, row, bad, why, values)

    ids = _whole(ids, -_LARGEST_ID, _LARGEST_ID, refuse, "id", "a whole number")
    if len(np.unique(ids)) != n:
        raise TreeError(f"{name}: segment ids are not unique.")
    parents = _whole(
        parents, -_LARGEST_ID, _LARGEST_ID, refuse, "parent", "the id of another segment, or -1"
    )
    known = np.isin(parents, ids) | (parents == -1)
    where = np.flatnonzero(~known)
    if len(where):
        raise TreeError(
            f"{name}: {row(int(where[0]))} has parent {parents[where[0]]}, which is not in the"
            " file (a parent is the id of another segment, or -1 for the root)."
        )
    refuse(parents == ids, "it is its own parent")
    for what, points in (("start", start), ("end", end)):
        refuse(~np.isfinite(points).all(axis=1), f"its {what} is not three finite numbers")
        refuse(
            (np.abs(points) > MAX_COORDINATE_M).any(axis=1),
            f"its {what} is more than {MAX_COORDINATE_M:g} m from the origin",
        )
    refuse(~(np.linalg.norm(end - start, axis=1) > 0), "its length is zero (start equals end)")
    for what, values in (("radius", radius), ("radius_tip", radius_tip)):
        refuse(~np.isfinite(values), f"its {what} is not a finite number")
        refuse(~(values > 0), f"its {what} must be positive")
    if order is not None:
        order = _whole(order, 0, n - 1, refuse, "branch order", f"a whole number from 0 to {n - 1}")
    if branch is not None:
        branch = _whole(
            branch, -_LARGEST_BRANCH - 1, _LARGEST_BRANCH, refuse, "branch id", "a 32-bit integer"
        )
    return ids, parents, branch, order


def _whole(values, low: int, high: int, refuse, what: str, allowed: str) -> np.ndarray:
    """`values` as int64, refused (by `refuse`, saying `allowed`) unless whole numbers
    from low to high."""
    values = np.asarray(values)
    if values.dtype.kind not in "iubf":
        refuse(np.ones(len(values), bool), f"its {what} is not a number")
    if values.dtype.kind in "iub":
        ok = (values >= low) & (values <= high)
    else:
        ok = np.isfinite(values) & (values >= low) & (values <= high)
        ok &= np.floor(np.where(ok, values, 0)) == np.where(ok, values, 0)
    refuse(~ok, f"its {what} is {{value}}; it must be {allowed}", values)
    return values.astype(np.int64)


def refuse_rows(name, row: Callable[[int], str], bad: np.ndarray, why: str, values=None):
    """Raise TreeError naming the first row k where `bad` is True, as `row(k)`, and how
    many more there are, saying `why` ("{value}" in it: that row's entry of `values`).
    Does nothing when no row is bad."""
    where = np.flatnonzero(bad)
    if len(where):
        more = f" (and {len(where) - 1} more)" if len(where) > 1 else ""
        value = "" if values is None else _shown(np.asarray(values)[where[0]])
        raise TreeError(f"{name}: {row(int(where[0]))}{more}: {why.format(value=value)}.")


def _shown(value) -> str:
    """A number as a file would write it: 12, not 12.0; a bad one (NaN, 1.5) as it is."""
    value = float(value)
    return f"{int(value)}" if value.is_integer() and abs(value) < 1e16 else f"{value:.6g}"
