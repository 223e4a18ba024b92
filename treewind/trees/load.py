"""Turn a tree source into a TreeModel: Weber-Penn parameters (a bundled preset, a YAML
file of parameters or an Arbaro XML species file), a QSM file or a skeleton CSV.

`TreeSpec` is the plain description both the config and the command line reduce to.
"""

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from treewind.errors import TreewindInputError, excerpt
from treewind.state import TreeModel
from treewind.trees.builder import TreeBuilder
from treewind.trees.leaves import (
    LeafRule,
    add_leaves_by_rule,
    check_leaf_count,
    expected_leaf_counts,
)
from treewind.trees.measures import rest_pose
from treewind.trees.wood import WoodMaterial, green_density
from treewind.yamlio import load_yaml_file

#: Bundled Weber & Penn species presets (YAML, written from the paper's Table 1).
PRESET_DIR = Path(__file__).resolve().parents[2] / "samples" / "trees"

TREE_KINDS = ("weberpenn", "qsm", "skeleton")


@dataclass(frozen=True)
class TreeSpec:
    """Where a tree comes from and how to build it.

    kind: 'weberpenn' | 'qsm' | 'skeleton'
    species / file / params: for weberpenn, a preset name or an XML/YAML file, plus
        parameter overrides; for qsm and skeleton, `file`.
    """

    kind: str
    leaves: LeafRule  #: for qsm and skeleton trees (Weber-Penn trees grow their own)
    material: WoodMaterial
    file: Path | None = None
    species: str | None = None
    params: dict = field(default_factory=dict)
    qsm_format: str = "auto"  #: 'auto': from the file's extension
    qsm_columns: list | None = None
    scale: float = 1.0
    #: a species preset's own wood (`wood:` in its YAML) replaces `material`'s modulus,
    #: density and Huber value (`branches.species_wood`; not when the tree sets its own)
    species_wood: bool = False
    #: Weber-Penn trunks cut into 16 pieces (`weberpenn.generate(refine_trunk=True)`),
    #: for the drawn-wood mechanics (`branches.stiffness: drawn`)
    refine_trunk: bool = False


def available_presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def read_preset(path: Path) -> dict:
    """The `params` mapping of a Weber-Penn YAML preset or parameter file."""
    data = load_yaml_file(path, TreewindInputError, "Weber-Penn parameter file")
    params = data.get("params", data) if isinstance(data, dict) else None
    if not isinstance(params, dict):
        raise TreewindInputError(f"{path}: expected a mapping 'params: {{Shape: ..., ...}}'.")
    return {str(k): v for k, v in params.items()}


#: Keys of a preset's `wood:` block.
SPECIES_WOOD_KEYS = ("youngs_modulus", "specific_gravity", "huber_value", "anchorage_class")


def preset_wood(species: str | None) -> dict:
    """The `wood:` block of a species preset ({} for none or no preset): green modulus
    (Pa) and specific gravity [Wood Handbook], Huber value (m^2/m^2), anchorage class."""
    if species is None:
        return {}
    path = PRESET_DIR / f"{species}.yaml"
    if not path.is_file():
        return {}
    data = load_yaml_file(path, TreewindInputError, "Weber-Penn parameter file")
    wood = data.get("wood", {}) if isinstance(data, dict) else {}
    unknown = set(wood) - set(SPECIES_WOOD_KEYS)
    if unknown:
        raise TreewindInputError(
            f"{path}: wood: unknown key {excerpt(sorted(map(str, unknown))[0])} (allowed:"
            f" {', '.join(SPECIES_WOOD_KEYS)})."
        )
    return dict(wood)


def tree_wood(spec: TreeSpec) -> tuple[WoodMaterial, str]:
    """The wood a spec's tree is built with, and its anchorage class ('' for none): the
    species preset's own where it has one and `spec.species_wood`, else `spec.material`."""
    wood = preset_wood(spec.species) if spec.kind == "weberpenn" else {}
    if not spec.species_wood or not wood:
        return spec.material, wood.get("anchorage_class", "")
    material = dataclasses.replace(
        spec.material,
        youngs_modulus=float(wood.get("youngs_modulus", spec.material.youngs_modulus)),
        density=(
            green_density(float(wood["specific_gravity"]))
            if "specific_gravity" in wood
            else spec.material.density
        ),
        huber_value=float(wood.get("huber_value", spec.material.huber_value)),
    )
    return material, wood.get("anchorage_class", "")


def weberpenn_params(spec: TreeSpec) -> dict:
    """The full parameter dict of a Weber-Penn spec: base (preset or file) + overrides."""
    return merged_weberpenn_params(spec.species, spec.file, spec.params)


def merged_weberpenn_params(species: str | None, file: Path | None, params: dict) -> dict:
    """The parameters of a species preset or an XML/YAML file, `params` over them."""
    base: dict = {}
    if species is not None:
        path = PRESET_DIR / f"{species}.yaml"
        if not path.is_file():
            raise TreewindInputError(
                f"unknown species preset '{species}' (available: "
                f"{', '.join(available_presets()) or 'none'}); or give an Arbaro XML or YAML"
                " file."
            )
        base = read_preset(path)
    elif file is not None:
        if file.suffix.lower() == ".xml":
            from treewind.trees.arbaro import read_arbaro_params

            base = read_arbaro_params(file)
        else:
            base = read_preset(file)
    return {**base, **params}


class TreeSize(NamedTuple):
    """Upper estimates of one tree's size, before it is built (`estimate_tree_size`)."""

    segments: float
    leaves: float


def estimate_tree_size(spec: TreeSpec) -> TreeSize:
    """How many segments and leaves `build_tree(spec)` makes at most, without growing the
    tree: a Weber-Penn tree's from its parameters (`weberpenn.check_size`, which refuses
    one above the tree's budget); a QSM or skeleton tree's by reading its file (its
    cylinders, small) and counting the leaves its rule would add (refused above
    `leaves.MAX_TREE_LEAVES`). Raises TreewindInputError naming the tree."""
    if spec.kind == "weberpenn":
        from treewind.trees.weberpenn import check_size, resolve_params

        params = weberpenn_params(spec)  # a file's own errors name it
        try:
            p = resolve_params(params)
            size = check_size(p, int(p["Levels"]))
        except TreewindInputError as exc:
            raise TreewindInputError(f"{_tree_name(spec)}: {exc}") from None
        return TreeSize(size.segments, size.leaves)
    tree = _read_tree_file(spec)
    if spec.leaves.per_metre <= 0:
        return TreeSize(float(tree.segment_count), 0.0)
    radius = 0.5 * (tree.segment_radius_base + tree.segment_radius_tip)
    _, expected = expected_leaf_counts(tree.segment_length, radius, spec.leaves)
    leaves = float(expected.sum()) + len(expected)  # each twig rounds up at most once
    try:
        check_leaf_count(leaves, spec.leaves)
    except TreewindInputError as exc:
        raise TreewindInputError(f"{spec.file}: {exc}") from None
    return TreeSize(float(tree.segment_count), leaves)


def _tree_name(spec: TreeSpec) -> str:
    return spec.species or (str(spec.file) if spec.file else "weberpenn")


def _read_tree_file(spec: TreeSpec) -> TreeModel:
    """The leafless tree of a QSM or skeleton spec, as its file describes it."""
    if spec.kind == "qsm":
        from treewind.trees.qsm import read_qsm

        return read_qsm(spec.file, spec.material, spec.qsm_format, spec.qsm_columns)
    if spec.kind == "skeleton":
        from treewind.trees.skeleton import read_skeleton_csv

        return read_skeleton_csv(spec.file, spec.material)
    raise TreewindInputError(f"unknown tree kind '{spec.kind}' (allowed: {', '.join(TREE_KINDS)}).")


def build_tree(spec: TreeSpec, seed: int | np.random.SeedSequence = 0) -> TreeModel:
    """Build the TreeModel a spec describes; deterministic in `seed`."""
    seeds = np.random.SeedSequence(seed).spawn(2)
    if spec.kind == "weberpenn":
        tree = _weberpenn_tree(spec, int(seeds[0].generate_state(1)[0]))
    else:
        tree = _with_leaves(_read_tree_file(spec), spec, seeds[1])
    return scale_tree(tree, spec.scale) if spec.scale != 1.0 else tree


def spec_from_path(text: str, leaves: LeafRule, material: WoodMaterial) -> TreeSpec:
    """A command-line SOURCE: a preset name, or a .xml/.yaml/.yml/.csv/.mat/.txt file;
    leaves and material as TreeSpec's."""
    common = {"leaves": leaves, "material": material}
    path = Path(text)
    suffix = path.suffix.lower()
    if not suffix and not path.exists():
        return TreeSpec(kind="weberpenn", species=text, **common)
    if not path.is_file():
        raise TreewindInputError(
            f"{text}: file not found (and not a preset name: available "
            f"presets are {', '.join(available_presets()) or 'none'})."
        )
    if suffix in (".xml", ".yaml", ".yml"):
        return TreeSpec(kind="weberpenn", file=path, **common)
    if suffix in (".mat", ".txt"):
        return TreeSpec(kind="qsm", file=path, **common)
    if suffix == ".csv":
        with path.open(encoding="utf-8", errors="replace") as f:
            header = f.readline(64 * 1024)  # closed at once: no ResourceWarning
        names = {h.strip() for h in header.split(",")}
        kind = "qsm" if {"parentID", "startX"} <= names else "skeleton"
        return TreeSpec(kind=kind, file=path, **common)
    raise TreewindInputError(
        f"{text}: unknown tree file type '{suffix}' (allowed: .xml Arbaro species, .yaml"
        " Weber-Penn parameters, .csv SimpleForest QSM or skeleton, .mat/.txt TreeQSM)."
    )


def scale_tree(tree: TreeModel, scale: float) -> TreeModel:
    """The same tree uniformly scaled by `scale` (lengths, radii, leaves)."""
    if not scale > 0:
        raise TreewindInputError(f"tree scale must be positive (got {scale}).")
    return dataclasses.replace(
        tree,
        segment_rest_offset=tree.segment_rest_offset * scale,
        segment_length=tree.segment_length * scale,
        segment_radius_base=tree.segment_radius_base * scale,
        segment_radius_tip=tree.segment_radius_tip * scale,
        segment_leaf_area=tree.segment_leaf_area * scale**2,
        leaf_offset=tree.leaf_offset * scale,
        leaf_size=tree.leaf_size * scale,
    )


def _weberpenn_tree(spec: TreeSpec, seed: int) -> TreeModel:
    from treewind.trees.weberpenn import generate

    name = _tree_name(spec)
    params = weberpenn_params(spec)  # a file's own errors name it
    try:  # the parameters are checked, and the tree's size estimated, before it grows
        wp = generate(params, seed=seed, refine_flare=True, refine_trunk=spec.refine_trunk)
    except TreewindInputError as exc:
        raise TreewindInputError(f"{name}: {exc}") from None
    builder = TreeBuilder(name)
    builder.add_segments(
        wp.parent, wp.base, wp.tip, wp.radius_base, wp.radius_tip, wp.order, wp.branch
    )
    if len(wp.leaf_segment):
        builder.add_leaves(
            wp.leaf_segment,
            wp.leaf_position,
            wp.leaf_axis,
            wp.leaf_normal,
            wp.leaf_size[:, 0],
            wp.leaf_size[:, 1],
        )
    material, anchorage_class = tree_wood(spec)
    return builder.finalize(material, anchorage_class)


def _with_leaves(tree: TreeModel, spec: TreeSpec, seed) -> TreeModel:
    """Rebuild a leafless tree with leaves by `spec.leaves` and wood by `spec.material`."""
    pose = rest_pose(tree)
    builder = TreeBuilder(tree.name)
    builder.add_segments(
        tree.segment_parent,
        pose.base,
        pose.tip,
        tree.segment_radius_base,
        tree.segment_radius_tip,
        tree.segment_order,
        tree.segment_branch,
    )
    radius = 0.5 * (tree.segment_radius_base + tree.segment_radius_tip)
    try:
        add_leaves_by_rule(builder, pose.base, pose.tip, radius, spec.leaves, seed)
    except TreewindInputError as exc:
        raise TreewindInputError(f"{spec.file}: {exc}") from None
    material, anchorage_class = tree_wood(spec)
    return builder.finalize(material, anchorage_class)
