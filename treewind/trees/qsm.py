"""Quantitative structure models (cylinder models of real trees from terrestrial LiDAR).

Formats:
- SimpleForest CSV (`simpleforest_csv`): header `ID, parentID, startX..Z, endX..Z,
  radius, length, ..., branchOrder, ..., branchID`; 0-based ids, parentID -1 at the root.
- TreeQSM MATLAB file (`treeqsm_mat`): a struct with field `cylinder` holding `radius`,
  `length`, `start` (n x 3), `axis` (n x 3, unit), `parent` (1-based, 0 = none),
  `BranchOrder`, `branch`. MATLAB v7.3 files (HDF5 inside) are read with h5py.
- TreeQSM text (`treeqsm_txt`, the cylinder file of TreeQSM 2.4's save_model_text):
  whitespace- or tab-separated, one cylinder a row, columns in TreeQSM's order
  `radius, length, start x y z, axis x y z, parent, extension, branch, branch order,
  position in branch, ...` (parent 1-based, 0 = none), after one header row. A file
  without the header row needs its layout given: `columns` naming each column, with
  at least radius, length, start_x..z, axis_x..z and parent.

Each cylinder becomes one segment with constant radius (a QSM's cylinders are not
tapered). Coordinates in m; the tree is moved so the base of its root cylinder is at
the origin. QSMs carry no leaves; `treewind.trees.leaves` adds them by a rule.

Every file is checked before its tree is built, naming the file and the cylinder (1-
based, as TreeQSM numbers them) or field: a file at most MAX_TREE_FILE_BYTES long (a
.mat file's variables as they unpack, checked before they are), at most
MAX_TREE_SEGMENTS cylinders; every field numeric with one value (or x, y, z) per
cylinder; radius, length, start and axis finite, length positive, axis not zero (it is
normalised); then the checks of `treewind.trees.skeleton.check_segments` (parents in
range and forming one tree, branch orders whole numbers below the cylinder count).
"""

import zlib
from pathlib import Path

import numpy as np

from treewind.errors import excerpt
from treewind.state import TreeModel
from treewind.trees.builder import TreeError
from treewind.trees.skeleton import (
    MAX_COORDINATE_M,
    MAX_TREE_FILE_BYTES,
    MAX_TREE_SEGMENTS,
    check_tree_file_size,
    refuse_rows,
    skeleton_to_tree,
)
from treewind.trees.wood import WoodMaterial

QSM_FORMATS = ("auto", "treeqsm_mat", "treeqsm_txt", "simpleforest_csv")

#: Column order of TreeQSM 2.4's cylinder text file.
TREEQSM_TXT_COLUMNS = (
    "radius",
    "length",
    "start_x",
    "start_y",
    "start_z",
    "axis_x",
    "axis_y",
    "axis_z",
    "parent",
    "extension",
    "branch",
    "branch_order",
    "position_in_branch",
    "mad",
    "surf_cov",
    "added",
    "unmod_radius",
)
_TREEQSM_REQUIRED = (
    "radius",
    "length",
    "start_x",
    "start_y",
    "start_z",
    "axis_x",
    "axis_y",
    "axis_z",
    "parent",
)

_SIMPLEFOREST_COLUMNS = (
    "ID",
    "parentID",
    "startX",
    "startY",
    "startZ",
    "endX",
    "endY",
    "endZ",
    "radius",
)


def read_qsm(
    path: str | Path,
    material: WoodMaterial,
    format: str = "auto",
    columns: list[str] | None = None,
) -> TreeModel:
    """Read a QSM file into a TreeModel of wood `material`; `format` one of QSM_FORMATS
    ('auto': from the extension); `columns` the column layout of a headerless TreeQSM
    text file."""
    path = Path(path)
    if format not in QSM_FORMATS:
        raise TreeError(
            f"{path}: unknown QSM format '{format}' (allowed: {', '.join(QSM_FORMATS)})."
        )
    if not path.is_file():
        raise TreeError(f"{path}: QSM file not found.")
    if format == "auto":
        suffix = path.suffix.lower()
        if suffix == ".mat":
            format = "treeqsm_mat"
        elif suffix == ".csv":
            format = "simpleforest_csv"
        elif suffix == ".txt":
            format = "treeqsm_txt"
        else:
            raise TreeError(
                f"{path}: cannot tell the QSM format from the extension '{suffix}';"
                " use .mat (TreeQSM) or .csv (SimpleForest), or give the format."
            )
    if format == "treeqsm_mat":
        return read_treeqsm_mat(path, material)
    if format == "treeqsm_txt":
        return read_treeqsm_txt(path, material, columns)
    return read_simpleforest_csv(path, material)


def read_treeqsm_txt(
    path: str | Path, material: WoodMaterial, columns: list[str] | None = None
) -> TreeModel:
    path = Path(path)
    check_tree_file_size(path)
    lines = _numbered_lines(path)
    if not lines:
        raise TreeError(f"{path}: the TreeQSM text file is empty.")

    def numeric(line: str) -> bool:
        try:
            [float(v) for v in line.replace(",", " ").split()]
        except ValueError:
            return False
        return True

    has_header = not numeric(lines[0][1])
    default_layout = False
    if has_header:
        if columns is None:  # TreeQSM's own order, as many columns as the rows have
            columns = list(TREEQSM_TXT_COLUMNS)
            default_layout = True
        lines = lines[1:]
    elif columns is None:
        raise TreeError(
            f"{path}: this TreeQSM text file has no header row, so its column layout is"
            " unknown; give it with `columns` (e.g. " + ", ".join(TREEQSM_TXT_COLUMNS[:12]) + ")."
        )
    missing = [c for c in _TREEQSM_REQUIRED if c not in columns]
    if missing:
        raise TreeError(f"{path}: the column layout lacks {', '.join(missing)}.")
    if not lines:
        raise TreeError(f"{path}: the TreeQSM text file has a header row but no cylinders.")
    rows = _text_rows(path, lines, len(columns), default_layout)
    if default_layout:
        columns = columns[: rows.shape[1]]
    col = {name: rows[:, i] for i, name in enumerate(columns)}
    cylinder = {
        "radius": col["radius"],
        "length": col["length"],
        "start": np.column_stack([col["start_x"], col["start_y"], col["start_z"]]),
        "axis": np.column_stack([col["axis_x"], col["axis_y"], col["axis_z"]]),
        "parent": col["parent"],
    }
    if "branch_order" in col:
        cylinder["BranchOrder"] = col["branch_order"]
    if "branch" in col:
        cylinder["branch"] = col["branch"]
    return _treeqsm_tree(path, cylinder, material)


def _numbered_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, text) of the non-blank lines of a text file, at most
    MAX_TREE_SEGMENTS + 1 of them (a header and the cylinders); TreeError otherwise."""
    lines = []
    try:
        with path.open(encoding="utf-8") as f:
            for number, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                if len(lines) > MAX_TREE_SEGMENTS:
                    raise TreeError(
                        f"{path}: more than {MAX_TREE_SEGMENTS:,} cylinders; a tree file holds"
                        " at most that many."
                    )
                lines.append((number, line))
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise TreeError(f"{path}: cannot read TreeQSM text file ({reason}).") from None
    return lines


def _text_rows(path: Path, lines, layout: int, default_layout: bool) -> np.ndarray:
    """The cylinder rows as an (n, columns) float64 array. Every row has as many values
    as the first; at least the required columns, and (with a given layout) as many as
    the layout names. TreeError naming the line otherwise."""
    rows = []
    for number, line in lines:
        try:
            values = [float(v) for v in line.replace(",", " ").split()]
        except ValueError:
            bad = next(v for v in line.replace(",", " ").split() if not _is_number(v))
            raise TreeError(f"{path}: line {number}: {excerpt(bad)} is not a number.") from None
        if rows and len(values) != len(rows[0]):
            raise TreeError(
                f"{path}: line {number} has {len(values)} values, the lines above"
                f" {len(rows[0])}; every cylinder row has the same columns."
            )
        rows.append(values)
    width = len(rows[0])
    needed = len(_TREEQSM_REQUIRED) if default_layout else layout
    if width < needed:
        raise TreeError(
            f"{path}: rows have {width} values, fewer than the {needed} columns of the layout."
        )
    return np.array(rows)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_simpleforest_csv(path: str | Path, material: WoodMaterial) -> TreeModel:
    path = Path(path)
    check_tree_file_size(path)
    try:
        table = np.genfromtxt(
            path,
            delimiter=",",
            names=True,
            dtype=np.float64,
            autostrip=True,
            invalid_raise=True,
            max_rows=MAX_TREE_SEGMENTS + 1,
        )
    except Exception as exc:  # a foreign file that does not parse is bad input
        reason = " ".join(str(exc).split())  # numpy's message spans lines
        raise TreeError(f"{path}: cannot read SimpleForest CSV ({reason[:300]}).") from None
    names = table.dtype.names or ()
    missing = [c for c in _SIMPLEFOREST_COLUMNS if c not in names]
    if missing:
        raise TreeError(f"{path}: not a SimpleForest CSV: missing column(s) {', '.join(missing)}.")
    table = np.atleast_1d(table)
    if len(table) > MAX_TREE_SEGMENTS:
        raise TreeError(
            f"{path}: more than {MAX_TREE_SEGMENTS:,} cylinders; a tree file holds at most"
            " that many."
        )
    start = np.column_stack([table["startX"], table["startY"], table["startZ"]])
    end = np.column_stack([table["endX"], table["endY"], table["endZ"]])
    return skeleton_to_tree(
        str(path),
        table["ID"],
        table["parentID"],
        start,
        end,
        table["radius"],
        table["radius"],
        material,
        branch=table["branchID"] if "branchID" in names else None,
        order=table["branchOrder"] if "branchOrder" in names else None,
    )


def read_treeqsm_mat(path: str | Path, material: WoodMaterial) -> TreeModel:
    from scipy import io as sio

    path = Path(path)
    _check_mat_size(path)
    try:
        contents = sio.loadmat(path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # scipy reads v4-v7.2; v7.3 is HDF5
        cylinder = _treeqsm_v73_cylinder(path)
    except Exception as exc:  # any failure to parse a foreign file is bad input, not a bug
        raise TreeError(f"{path}: cannot read TreeQSM .mat file ({str(exc)[:300]}).") from None
    else:
        cylinder = _treeqsm_struct_cylinder(path, contents)
    return _treeqsm_tree(path, cylinder, material)


def _treeqsm_struct_cylinder(path: Path, contents: dict) -> dict[str, np.ndarray]:
    """The fields of the `cylinder` struct of the first TreeQSM struct in a .mat file's
    variables (as scipy.io.loadmat gives them)."""
    structs = [
        (k, v)
        for k, v in contents.items()
        if not k.startswith("__") and hasattr(v, "_fieldnames") and "cylinder" in v._fieldnames
    ]
    if not structs:
        raise TreeError(f"{path}: no TreeQSM struct with a 'cylinder' field in the file.")
    name, struct = structs[0]
    cyl = struct.cylinder
    if not hasattr(cyl, "_fieldnames"):
        raise TreeError(
            f"{path}: {name}.cylinder is not a struct (TreeQSM's holds the fields radius,"
            " length, start, axis and parent)."
        )
    return {field: np.asarray(getattr(cyl, field)) for field in cyl._fieldnames}


def _treeqsm_tree(path: Path, cylinder: dict[str, np.ndarray], material) -> TreeModel:
    """The tree of TreeQSM's cylinder fields (radius, length, parent, optional
    BranchOrder and branch: one value per cylinder; start, axis: x, y, z per cylinder),
    checked as the module docstring says."""
    missing = [f for f in ("radius", "length", "start", "axis", "parent") if f not in cylinder]
    if missing:
        raise TreeError(f"{path}: the cylinder struct lacks field(s) {', '.join(missing)}.")
    used = ("radius", "length", "start", "axis", "parent", "BranchOrder", "branch")
    fields = {name: cylinder[name] for name in used if name in cylinder}
    for name, values in fields.items():
        if values.dtype.kind not in "biuf":
            raise TreeError(
                f"{path}: the cylinder field {name} holds {_kind_of(values)}, not numbers."
            )
    n = fields["radius"].size
    if n == 0:
        raise TreeError(f"{path}: the QSM has no cylinders (its radius field is empty).")
    if n > MAX_TREE_SEGMENTS:
        raise TreeError(
            f"{path}: {n:,} cylinders; a tree file holds at most {MAX_TREE_SEGMENTS:,}."
        )
    for name, values in fields.items():
        expected = (n, 3) if name in ("start", "axis") else (n,)
        shape = np.shape(values)
        if expected == (n,):
            fits = values.size == n
        else:  # scipy's squeeze_me makes the (1, 3) of a single cylinder (3,)
            fits = shape == (n, 3) or (n == 1 and shape == (3,))
        if not fits:
            what = "x, y, z of each cylinder" if expected == (n, 3) else "one value per cylinder"
            raise TreeError(
                f"{path}: the cylinder field {name} has shape {shape}; it must hold {what}:"
                f" {expected}, as radius has {n} value(s)."
            )
    as_float = {name: np.asarray(v, dtype=np.float64) for name, v in fields.items()}
    radius, length, parent = (as_float[k].ravel() for k in ("radius", "length", "parent"))
    start, axis = (as_float[k].reshape(n, 3) for k in ("start", "axis"))

    def refuse(bad: np.ndarray, why: str, values=None) -> None:
        refuse_rows(path, cylinder_number, bad, why, values)

    refuse(~np.isfinite(start).all(axis=1), "its start is not three finite numbers")
    refuse(
        (np.abs(start) > MAX_COORDINATE_M).any(axis=1),
        f"its start is more than {MAX_COORDINATE_M:g} m from the origin",
    )
    refuse(~np.isfinite(axis).all(axis=1), "its axis is not three finite numbers")
    norm = np.linalg.norm(axis, axis=1)
    refuse(~(norm > 0), "its axis is zero (TreeQSM's axis is a unit vector)")
    refuse(~np.isfinite(length), "its length is not a finite number")
    refuse(~(length > 0), "its length must be positive")
    refuse(length > MAX_COORDINATE_M, f"its length is more than {MAX_COORDINATE_M:g} m")
    with np.errstate(invalid="ignore"):
        parent_ok = np.isfinite(parent) & (parent >= 0) & (parent <= n)
        parent_ok &= np.floor(np.where(parent_ok, parent, 0)) == np.where(parent_ok, parent, 0)
    refuse(
        ~parent_ok,
        f"its parent is {{value}}; it must be the number of another cylinder, 1 to {n},"
        " or 0 for none",
        parent,
    )
    end = start + axis / norm[:, None] * length[:, None]
    order = as_float.get("BranchOrder")
    branch = as_float.get("branch")
    return skeleton_to_tree(
        str(path),
        np.arange(n),
        parent.ravel() - 1,  # 1-based, 0 = none
        start,
        end,
        radius,
        radius,
        material,
        branch=None if branch is None else branch.ravel() - 1,
        order=None if order is None else order.ravel(),
        row=cylinder_number,
    )


def cylinder_number(k: int) -> str:
    """Row k of a QSM's cylinders as TreeQSM numbers them (from 1)."""
    return f"cylinder {k + 1}"


def _kind_of(values: np.ndarray) -> str:
    """What a non-numeric MATLAB value is, for a message."""
    if values.dtype.kind in "US":
        return "text"
    return "structs or cells" if values.dtype.kind == "O" else f"values of type {values.dtype}"


def _check_mat_size(path: Path) -> None:
    """A .mat file's variables, as they unpack, take at most MAX_TREE_FILE_BYTES: the
    file itself for MATLAB v4 and uncompressed v5-v7 files; each compressed variable's
    unpacked size, counted by inflating it in chunks (nothing kept) before scipy
    unpacks it whole. MATLAB v7.3 files (HDF5) are checked as they are read."""
    from scipy.io.matlab import matfile_version

    check_tree_file_size(path)
    try:
        with path.open("rb") as f:
            major, _ = matfile_version(f)
            if major == 1:
                unpacked = _mat5_unpacked_bytes(f)
                if unpacked > MAX_TREE_FILE_BYTES:
                    raise TreeError(
                        f"{path}: its variables unpack to more than"
                        f" {MAX_TREE_FILE_BYTES / 2**20:,.0f} MB; a tree file holds at most"
                        f" {MAX_TREE_SEGMENTS:,} cylinders."
                    )
    except TreeError:
        raise
    except Exception as exc:  # not a .mat file at all: its own message
        raise TreeError(f"{path}: cannot read TreeQSM .mat file ({str(exc)[:300]}).") from None


def _mat5_unpacked_bytes(f) -> int:
    """Bytes of the variables of a MATLAB 5 file (open at any position), compressed ones
    counted as they inflate; stops counting above MAX_TREE_FILE_BYTES. A truncated
    file is counted as far as it goes (scipy then names the damage)."""
    f.seek(126)
    byte_order = "<" if f.read(2) == b"IM" else ">"
    f.seek(128)
    total = 0
    while total <= MAX_TREE_FILE_BYTES:
        tag = f.read(8)
        if len(tag) < 8:
            break
        data_type, size = np.frombuffer(tag, dtype=f"{byte_order}u4")
        if data_type != 15:  # miCOMPRESSED; anything else is stored as it is
            total += int(size)
            f.seek(int(size), 1)
            continue
        inflate, left = zlib.decompressobj(), int(size)
        while left > 0 and total <= MAX_TREE_FILE_BYTES:
            chunk = f.read(min(left, 1 << 20))
            if not chunk:
                break
            left -= len(chunk)
            data = chunk
            while data and total <= MAX_TREE_FILE_BYTES:
                total += len(inflate.decompress(data, 1 << 20))
                data = inflate.unconsumed_tail
    return total


def _treeqsm_v73_cylinder(path: Path) -> dict[str, np.ndarray]:
    """The `cylinder` fields of a MATLAB v7.3 file: HDF5, a struct is a group, a matrix a
    dataset stored transposed (column-major), so each is transposed back. The datasets'
    sizes are checked (at most MAX_TREE_FILE_BYTES in all) before any is read."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            groups = [f[k] for k in f if isinstance(f[k], h5py.Group) and "cylinder" in f[k]]
            cylinders = [g["cylinder"] for g in groups if isinstance(g["cylinder"], h5py.Group)]
            if not cylinders:
                raise TreeError(f"{path}: no TreeQSM struct with a 'cylinder' field in the file.")
            cyl = cylinders[0]
            datasets = {name: cyl[name] for name in cyl if isinstance(cyl[name], h5py.Dataset)}
            stored = sum(d.size * d.dtype.itemsize for d in datasets.values())
            if stored > MAX_TREE_FILE_BYTES:
                raise TreeError(
                    f"{path}: its cylinder fields take {stored / 2**20:,.0f} MB; a tree file"
                    f" holds at most {MAX_TREE_FILE_BYTES / 2**20:,.0f} MB"
                    f" ({MAX_TREE_SEGMENTS:,} cylinders)."
                )
            return {name: np.asarray(d).T for name, d in datasets.items()}
    except TreeError:
        raise
    except Exception as exc:  # a foreign file that does not parse is bad input
        raise TreeError(
            f"{path}: cannot read MATLAB v7.3 (HDF5) file ({str(exc)[:300]})."
        ) from None
