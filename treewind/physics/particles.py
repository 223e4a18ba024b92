"""The wind particles' arrays: a structure of arrays with spare capacity.

FLIP particles enter at the inflow and leave at the outflow every step; growing or
shrinking half-a-million-row arrays by concatenation would copy them all each step. The
store keeps one buffer per field with room to spare, and hands out views of the first
`count` rows. Deleting compacts the buffers in place; appending writes into the spare
rows (the buffers grow by a quarter when full).

Fields are float64, each (capacity, *shape) with a per-particle shape such as (3,) for
a position or () for a scalar like the turbulent kinetic energy k.
"""

import numpy as np
from numba import njit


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

    def __init__(self, fields: dict[str, tuple], capacity: int = 0):
        self._shapes = {name: tuple(shape) for name, shape in fields.items()}
        self._buffers = {
            name: np.zeros((max(capacity, 1), *shape)) for name, shape in self._shapes.items()
        }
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
        return sum(8 * int(np.prod(shape, dtype=np.int64)) for shape in self._shapes.values())

    def _reserve(self, count: int) -> None:
        if count <= self.capacity:
            return
        capacity = max(count, self.capacity + self.capacity // 4 + 16)
        for name, old in self._buffers.items():
            grown = np.zeros((capacity, *self._shapes[name]))
            grown[: self.count] = old[: self.count]
            self._buffers[name] = grown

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

    def truncate(self, count: int) -> None:
        """Keep the first `count` rows (the caller has compacted them)."""
        self.count = count

    def replace(self, **values: np.ndarray) -> None:
        """Set every field at once (e.g. from a checkpoint)."""
        self.count = 0
        self.append(**values)
