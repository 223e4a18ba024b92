"""The wind particles' arrays: a structure of arrays with spare capacity.

FLIP particles enter at the inflow and leave at the outflow every step; growing or
shrinking half-a-million-row arrays by concatenation would copy them all each step. The
store keeps one buffer per field with room to spare, and hands out views of the first
`count` rows. Deleting compacts the buffers in place; appending writes into the spare
rows (the buffers grow by a quarter when full).

Fields are float64 unless the store is given another dtype per field (the FLIP wind's
sorted layout keeps positions and velocities as float32), each (capacity, *shape) with a
per-particle shape such as (3,) for a position or () for a scalar like the turbulent
kinetic energy k. `reorder` rearranges the rows (the sorted layout's cell order) through
a second buffer per field, swapped with the first.

Below the store: per-cell statistics of particle values (the cells' tke for slices,
the neighbours' tke for reseeded particles) and the random thinning of crowded cells.
"""

import numpy as np
from numba import njit

from treewind.kernels.transfer import gather_rows


@njit(cache=True)
def _compact(buffer, source, count):
    """buffer[i] = buffer[source[i]] for i < count, source increasing with source[i] >= i
    (so the copy can run forward in place)."""
    for i in range(count):
        s = source[i]
        if s != i:
            buffer[i] = buffer[s]


class ParticleStore:
    """Per-particle fields of one particle set, sharing one count."""

    def __init__(self, fields: dict[str, tuple], capacity: int = 0, dtypes=None):
        self._shapes = {name: tuple(shape) for name, shape in fields.items()}
        dtypes = dtypes or {}
        self._dtypes = {name: np.dtype(dtypes.get(name, np.float64)) for name in fields}
        self._buffers = {
            name: np.zeros((max(capacity, 1), *shape), dtype=self._dtypes[name])
            for name, shape in self._shapes.items()
        }
        self._spare = {}  # reorder's second buffers, made on first use
        self.count = 0

    def __getitem__(self, name: str) -> np.ndarray:
        """The live rows of one field: a view (count, *shape)."""
        return self._buffers[name][: self.count]

    @property
    def capacity(self) -> int:
        return next(iter(self._buffers.values())).shape[0]

    @property
    def nbytes(self) -> int:
        """Bytes held per live particle over all fields (buffers' spare rows excluded)."""
        return sum(
            self._dtypes[name].itemsize * int(np.prod(shape, dtype=np.int64))
            for name, shape in self._shapes.items()
        )

    def _reserve(self, count: int) -> None:
        if count <= self.capacity:
            return
        capacity = max(count, self.capacity + self.capacity // 4 + 16)
        for name, old in self._buffers.items():
            grown = np.zeros((capacity, *self._shapes[name]), dtype=self._dtypes[name])
            grown[: self.count] = old[: self.count]
            self._buffers[name] = grown
        self._spare = {}

    def append(self, **values: np.ndarray) -> None:
        """Add rows; every field must be given, with the same number of rows."""
        if set(values) != set(self._shapes):
            raise ValueError(f"append needs exactly the fields {sorted(self._shapes)}")
        rows = {len(v) for v in values.values()}
        if len(rows) != 1:
            raise ValueError("append: fields with different numbers of rows")
        (m,) = rows
        self._reserve(self.count + m)
        for name, value in values.items():
            self._buffers[name][self.count : self.count + m] = value
        self.count += m

    def keep(self, source: np.ndarray) -> None:
        """Keep the rows `source` (increasing int64 indices), in that order, in place."""
        source = np.ascontiguousarray(source, dtype=np.int64)
        kept = len(source)
        for buffer in self._buffers.values():
            _compact(buffer, source, kept)
        self.count = kept

    def reorder(self, order: np.ndarray) -> None:
        """Keep the rows `order` (m,) int, in that order (any rows below the count, each
        at most once), through the second buffers."""
        m = len(order)
        for name, buffer in self._buffers.items():
            spare = self._spare.get(name)
            if spare is None or spare.shape != buffer.shape:
                spare = np.empty_like(buffer)
            flat_in = buffer.reshape(len(buffer), -1)
            flat_out = spare.reshape(len(spare), -1)
            gather_rows(flat_in, order, flat_out[:m])
            self._buffers[name], self._spare[name] = spare, buffer
        self.count = m

    def truncate(self, count: int) -> None:
        """Keep the first `count` rows (the caller has compacted them)."""
        self.count = count

    def replace(self, **values: np.ndarray) -> None:
        """Set every field at once (e.g. from a checkpoint)."""
        self.count = 0
        self.append(**values)


# --- per-cell statistics and the particle count per cell --------------------------------


@njit(cache=True)
def _cell_sums(values, cell_of, sums, counts):
    """sums (cells, q) += values (n, q) and counts (cells,) += 1 per row's flat cell
    cell_of (n,); rows with cell_of < 0 skipped. In row order: np.bincount's bits."""
    for r in range(values.shape[0]):
        c = cell_of[r]
        if c < 0:
            continue
        for q in range(values.shape[1]):
            sums[c, q] += values[r, q]
        counts[c] += 1.0


def cell_means(values: np.ndarray, cell_of: np.ndarray, shape: tuple) -> tuple:
    """Per-cell sums and counts of per-particle values (n, q), cell_of (n,) the
    particles' flat cells (< 0: a row left out): ((nx, ny, nz, q), (nx, ny, nz))."""
    nx, ny, nz = shape
    values = np.ascontiguousarray(values, dtype=np.float64)
    sums = np.zeros((nx * ny * nz, values.shape[1]))
    counts = np.zeros(nx * ny * nz)
    _cell_sums(values, np.ascontiguousarray(cell_of), sums, counts)
    return sums.reshape(nx, ny, nz, -1), counts.reshape(nx, ny, nz)


def neighbour_means(values, cell_of, cells, shape, y_periodic: bool, floors) -> np.ndarray:
    """(len(cells), q): for particles new in `cells` (flat indices), the mean of values
    (n, q) over the particles in the 3 x 3 x 3 cells around each, or floors (q,) where
    there are none (wrapping in y when periodic). cell_of (n,): the particles' flat
    cells, < 0 for rows that do not count (leaving, thinned)."""
    from scipy.ndimage import uniform_filter

    sums, counts = cell_means(values, cell_of, shape)
    mode = ("nearest", "wrap" if y_periodic else "nearest", "nearest")
    near_counts = uniform_filter(counts, 3, mode=mode)
    out = np.empty((len(cells), values.shape[1]))
    for c in range(values.shape[1]):
        near = uniform_filter(sums[..., c], 3, mode=mode)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = (near / near_counts).ravel()[cells]
        out[:, c] = np.where(near_counts.ravel()[cells] > 0, mean, floors[c])
    return out


def thin_crowded(cell_of, crowded, ncells: int, target: int, rng) -> np.ndarray:
    """(n,) bool, the particles to keep when each cell of `crowded` (flat indices) keeps
    `target` of its particles, chosen at random (cell_of (n,): their flat cells)."""
    in_crowded = np.zeros(ncells, dtype=bool)
    in_crowded[crowded] = True
    # rank the particles of the crowded cells only, in random order per cell
    candidates = np.flatnonzero(in_crowded[cell_of])
    cells = cell_of[candidates]
    order = np.lexsort((rng.random(len(candidates)), cells))
    sorted_cells = cells[order]
    first = np.searchsorted(sorted_cells, sorted_cells, side="left")
    rank = np.arange(len(order)) - first
    keep = np.ones(len(cell_of), dtype=bool)
    keep[candidates[order[rank >= target]]] = False
    return keep


@njit(cache=True)
def mark_thinned(cell_of, crowded, draws, target):
    """`thin_crowded` by marks, for the sorted layout: the rows of the crowded cells
    (crowded (cells,) bool), taken in row order, get the random numbers draws (c,) in
    turn (c: the number of such rows); each crowded cell keeps its `target` rows of the
    smallest draws (ties: the earlier row, as np.lexsort) and the others get cell_of -1.
    cell_of (n,) int32, rows < 0 already out, updated in place."""
    cells = crowded.shape[0]
    start = np.zeros(cells + 1, dtype=np.int64)
    for r in range(cell_of.shape[0]):
        c = cell_of[r]
        if c >= 0 and crowded[c]:
            start[c + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    rows = np.empty(start[cells], dtype=np.int64)  # each crowded cell's rows, in order
    key = np.empty(start[cells])  # and their draws
    fill = start[:-1].copy()
    taken = 0
    for r in range(cell_of.shape[0]):
        c = cell_of[r]
        if c >= 0 and crowded[c]:
            rows[fill[c]] = r
            key[fill[c]] = draws[taken]
            fill[c] += 1
            taken += 1
    for c in range(cells):
        if start[c + 1] - start[c] <= target:
            continue
        order = np.argsort(key[start[c] : start[c + 1]], kind="mergesort")
        for q in order[target:]:
            cell_of[rows[start[c] + q]] = -1
