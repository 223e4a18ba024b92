"""Reader for Arbaro XML species files (Weber & Penn 1995 parameter sets).

An Arbaro species file looks like::

    <arbaro>
      <species name="...">
        <param name="Shape" value="7"/>
        <param name="1Branches" value="50"/>
        ...
      </species>
    </arbaro>

`read_arbaro_params` returns the parameters as a plain ``dict`` keyed by the names exactly as
they appear in the file. Numbers become ``int`` when the text is an integer literal and
``float`` otherwise; ``LeafShape`` (Arbaro uses names such as ``disc1`` or ``palm`` as well as
digits) is kept as ``str``. The parameter meanings are those of Weber & Penn 1995, section 4
and table 1; `treewind.trees.weberpenn_params` lists each one with its default and range.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from treewind.errors import TreewindInputError, excerpt, short
from treewind.trees.weberpenn_params import KNOWN_PARAMS, STRING_PARAMS


def _fail(path: Path, problem: str) -> TreewindInputError:
    return TreewindInputError(
        f"Cannot read Arbaro species file {path}: {problem}. An Arbaro file is XML of the form "
        "<arbaro><species name='...'><param name='Levels' value='3'/>...</species></arbaro> "
        "with the Weber & Penn parameter names (e.g. 'Shape', 'Scale', '1Branches')."
    )


def _parse_number(text: str) -> int | float:
    """Parse an Arbaro parameter value: int for integer literals, float otherwise."""
    stripped = text.strip()
    try:
        return int(stripped)
    except ValueError:
        value = float(stripped)
    if not math.isfinite(value):
        raise ValueError(f"not a finite number: {excerpt(text)}")
    return value


def read_arbaro_params(path: str | Path) -> dict[str, float | int | str]:
    """Read the parameters of the (first) species in an Arbaro XML file.

    Returns ``{name: value}`` with names exactly as in the file. Raises `TreewindInputError`
    naming the file and the problem for a missing/unreadable file, malformed XML, a file
    without ``<species>``, an unknown parameter name, a duplicated parameter, or a value
    that is not a number (except the text parameter ``LeafShape``).
    """
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise _fail(path, "the file does not exist") from None
    except OSError as exc:
        raise _fail(path, f"the file cannot be read ({exc.strerror or exc})") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise _fail(path, f"malformed XML ({exc})") from None
    species = root if root.tag == "species" else root.find("species")
    if root.tag not in ("arbaro", "species") or species is None:
        raise _fail(path, f"no <species> element found (root element is <{short(root.tag)}>)")

    params: dict[str, float | int | str] = {}
    for elem in species.iter("param"):
        name = elem.get("name")
        value = elem.get("value")
        if name is None or value is None:
            raise _fail(path, "a <param> element lacks its 'name' or 'value' attribute")
        if name not in KNOWN_PARAMS:
            raise _fail(path, f"unknown parameter name {excerpt(name)}")
        if name in params:
            raise _fail(path, f"parameter {name!r} is given twice")
        if name in STRING_PARAMS:
            params[name] = value.strip()
            continue
        try:
            params[name] = _parse_number(value)
        except ValueError:
            raise _fail(
                path, f"parameter {name!r} has value {excerpt(value)}, not a number"
            ) from None
    return params


def species_name(path: str | Path) -> str:
    """The ``name`` attribute of the species in an Arbaro file (file stem when absent)."""
    path = Path(path)
    try:
        root = ET.fromstring(path.read_bytes())
    except (OSError, ET.ParseError) as exc:
        raise _fail(path, f"cannot parse ({exc})") from None
    species = root if root.tag == "species" else root.find("species")
    if species is None:
        return path.stem
    return species.get("name", path.stem)
