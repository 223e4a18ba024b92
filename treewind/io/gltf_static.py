"""A tree at rest as a glTF 2.0 binary (.glb), written with pygltflib.

Layout: one scene holding one root node (named after the tree) whose children are the
node "wood" (mesh "wood": the tubes of `tree_mesh.tube_mesh`, bark-brown PBR), the node
"leaves" (mesh "leaves": the cards of `tree_mesh.leaf_mesh`, green, double-sided), when
the tree has leaves, and the node "drag_points" (mesh "drag_points": icospheres,
semi-transparent, alphaMode BLEND) when the wind exchange's drag points are given. Each
primitive has POSITION (float32 VEC3, m, with min/max) and NORMAL (float32 VEC3)
attributes and uint32 indices; every accessor has its own buffer view in the one binary
buffer, 4-byte aligned, vertex views with byteStride 12 and target ARRAY_BUFFER, index
views with target ELEMENT_ARRAY_BUFFER.

The simulation's world frame is z up; glTF is y up: every position and normal goes
through `tree_mesh.z_up_to_y_up` here and nowhere else [DESIGN §6].

`GlbBuilder` holds the buffer and the JSON lists so that the skinned, animated export
can add joints, skins and animation channels to the same document. Its lists hold
pygltflib objects or, for the thousands of joints of a stand, plain JSON-ready dicts;
`save` serialises both itself and writes the GLB container (header, JSON chunk, BIN
chunk; glTF 2.0 spec §4.4): pygltflib's own serialiser deep-copies every object and took
~60 us an object, 45 s for the 18-tree stand's 280,000 (issue 20).
"""

import dataclasses
import os
import struct
from pathlib import Path

import numpy as np
import orjson
import pygltflib

from treewind.io.atomic import atomic_path
from treewind.io.tree_mesh import leaf_mesh, sphere_mesh, tube_mesh, z_up_to_y_up
from treewind.state import TreeModel
from treewind.trees.measures import rest_pose

GENERATOR = "treewind"

#: Linear-space base colours (r, g, b, alpha).
WOOD_COLOR = (0.30, 0.19, 0.11, 1.0)
LEAF_COLOR = (0.18, 0.42, 0.10, 1.0)
DRAG_POINT_COLOR = (0.25, 0.55, 0.95, 0.25)

_COMPONENT = {
    np.dtype(np.float32): pygltflib.FLOAT,
    np.dtype(np.uint32): pygltflib.UNSIGNED_INT,
    np.dtype(np.uint16): pygltflib.UNSIGNED_SHORT,
    np.dtype(np.uint8): pygltflib.UNSIGNED_BYTE,
    np.dtype(np.int16): pygltflib.SHORT,
    np.dtype(np.int8): pygltflib.BYTE,
}
_TYPE = {1: pygltflib.SCALAR, 2: pygltflib.VEC2, 3: pygltflib.VEC3, 4: pygltflib.VEC4}


class GlbBuilder:
    """A glTF document under construction: JSON objects plus one binary buffer.

    Arrays appended with `add_accessor` go into the buffer, each in its own buffer view
    starting at a multiple of 4 bytes. `to_gltf()` gives the pygltflib document with the
    buffer attached; `save(path)` writes it as .glb through `atomic_path`.
    """

    def __init__(self) -> None:
        self.gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator=GENERATOR))
        self._chunks: list[bytes] = []
        self._length = 0

    def add_buffer_view(self, data: bytes, byte_stride: int | None, target: int | None) -> int:
        """Append raw bytes as a new buffer view (padded to 4 bytes); return its index."""
        offset = self._length
        self._chunks.append(data)
        pad = -len(data) % 4
        if pad:
            self._chunks.append(b"\0" * pad)
        self._length += len(data) + pad
        self.gltf.bufferViews.append(
            pygltflib.BufferView(
                buffer=0,
                byteOffset=offset,
                byteLength=len(data),
                byteStride=byte_stride,
                target=target,
            )
        )
        return len(self.gltf.bufferViews) - 1

    def add_accessor(self, array: np.ndarray, target: int | None, with_bounds: bool = False) -> int:
        """Append an (n,) or (n, k) array (k <= 4) as an accessor in its own buffer view.

        target: pygltflib.ARRAY_BUFFER for vertex attributes (byteStride set to the
        element size), ELEMENT_ARRAY_BUFFER for indices (given flat, (n,)), None for
        other data (inverse bind matrices, animation samplers). with_bounds: write
        min/max (required for POSITION and animation inputs), computed from the stored
        values themselves so that they match exactly.
        """
        array = np.ascontiguousarray(array)
        if array.dtype not in _COMPONENT:
            raise TypeError(f"no glTF component type for dtype {array.dtype}")
        if len(array) == 0:
            raise ValueError("glTF accessors cannot be empty")
        k = 1 if array.ndim == 1 else array.shape[1]
        stride = array.itemsize * k if target == pygltflib.ARRAY_BUFFER else None
        view = self.add_buffer_view(array.tobytes(), stride, target)
        accessor = pygltflib.Accessor(
            bufferView=view,
            byteOffset=0,
            componentType=_COMPONENT[array.dtype],
            count=int(len(array)),
            type=_TYPE[k],
        )
        if with_bounds:
            flat = array.reshape(len(array), k)
            cast = float if array.dtype.kind == "f" else int
            accessor.min = [cast(x) for x in flat.min(axis=0)]
            accessor.max = [cast(x) for x in flat.max(axis=0)]
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def add_material(self, name: str, color, roughness: float, double_sided: bool = False) -> int:
        """A metallic-free PBR material of linear base colour (r, g, b, a); alpha < 1 makes
        it alphaMode BLEND. Returns its index."""
        color = [float(c) for c in color]
        self.gltf.materials.append(
            pygltflib.Material(
                name=name,
                pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                    baseColorFactor=color, metallicFactor=0.0, roughnessFactor=float(roughness)
                ),
                alphaMode=pygltflib.BLEND if color[3] < 1.0 else pygltflib.OPAQUE,
                doubleSided=double_sided,
            )
        )
        return len(self.gltf.materials) - 1

    def add_mesh(
        self,
        name: str,
        vertices: np.ndarray,
        normals: np.ndarray,
        faces: np.ndarray,
        material: int,
    ) -> int:
        """A one-primitive triangle mesh from world (z-up) arrays: vertices (V, 3) float32 m,
        normals (V, 3) float32 unit, faces (F, 3) uint32; converted to y up here."""
        position = self.add_accessor(
            z_up_to_y_up(np.asarray(vertices, dtype=np.float32)),
            pygltflib.ARRAY_BUFFER,
            with_bounds=True,
        )
        normal = self.add_accessor(
            z_up_to_y_up(np.asarray(normals, dtype=np.float32)), pygltflib.ARRAY_BUFFER
        )
        indices = self.add_accessor(
            np.asarray(faces, dtype=np.uint32).reshape(-1), pygltflib.ELEMENT_ARRAY_BUFFER
        )
        primitive = pygltflib.Primitive(
            attributes=pygltflib.Attributes(POSITION=position, NORMAL=normal),
            indices=indices,
            material=material,
            mode=pygltflib.TRIANGLES,
        )
        self.gltf.meshes.append(pygltflib.Mesh(name=name, primitives=[primitive]))
        return len(self.gltf.meshes) - 1

    def add_node(self, name: str, mesh: int | None = None, children=()) -> int:
        """A node with an optional mesh and child node indices; returns its index."""
        self.gltf.nodes.append(pygltflib.Node(name=name, mesh=mesh, children=list(children)))
        return len(self.gltf.nodes) - 1

    def document(self) -> dict:
        """The glTF JSON document as plain dicts and lists (the buffer declared)."""
        self.gltf.buffers = [pygltflib.Buffer(byteLength=self._length)]
        return _plain(self.gltf)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the document as .glb to `path`, atomically; return the path."""
        text = orjson.dumps(self.document())
        text += b" " * (-len(text) % 4)  # the JSON chunk is padded with spaces
        total = 12 + 8 + len(text) + 8 + self._length
        with atomic_path(path) as tmp, open(tmp, "wb") as out:
            out.write(struct.pack("<4sII", b"glTF", 2, total))
            out.write(struct.pack("<I4s", len(text), b"JSON"))
            out.write(text)
            out.write(struct.pack("<I4s", self._length, b"BIN\0"))
            for chunk in self._chunks:  # each view already padded to 4 bytes
                out.write(chunk)
        return Path(path)


def _plain(value):
    """A pygltflib object as JSON-ready dicts: fields that are None or empty are left
    out (as pygltflib writes them); plain dicts (the animated writer's joints) and lists
    of numbers pass through as they are."""
    if type(value) is dict:
        return value
    if _is_object(value):
        out = {}
        for name, item in vars(value).items():
            if item is None or (isinstance(item, (list, dict)) and not item):
                continue
            if not name.startswith("_"):
                out[name] = _plain(item)
        return out
    if isinstance(value, list):
        if value and not isinstance(value[0], (list, dict)) and not _is_object(value[0]):
            return value
        return [_plain(item) for item in value]
    return value


def _is_object(value) -> bool:
    """A pygltflib object (its dataclasses, and classes such as Attributes that are not)."""
    return dataclasses.is_dataclass(value) or type(value).__module__.startswith("pygltflib")


def write_static_glb(
    path: str | os.PathLike,
    tree: TreeModel,
    drag_points: tuple[np.ndarray, np.ndarray] | None = None,
    sides: int = 8,
) -> Path:
    """Write `tree` at rest to `path` as glTF 2.0 binary; return the path.

    drag_points: optional (centres (n, 3) m, radii (n,) m) in the world (z-up) frame,
    drawn as icospheres in their own node and mesh "drag_points"; none when n == 0.
    sides: vertices per tube ring (see `tube_mesh`).
    """
    pose = rest_pose(tree)
    glb = GlbBuilder()
    children = []

    vertices, normals, faces, _ = tube_mesh(tree, pose, sides=sides)
    wood = glb.add_material("bark", WOOD_COLOR, roughness=0.9)
    children.append(glb.add_node("wood", glb.add_mesh("wood", vertices, normals, faces, wood)))

    if tree.leaf_count:
        vertices, normals, faces, _ = leaf_mesh(tree, pose)
        leaf = glb.add_material("leaf", LEAF_COLOR, roughness=0.6, double_sided=True)
        children.append(
            glb.add_node("leaves", glb.add_mesh("leaves", vertices, normals, faces, leaf))
        )

    if drag_points is not None:
        centres, radii = drag_points
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        if len(radii) != len(centres):
            raise ValueError(
                f"drag_points: {len(centres)} centres but {len(radii)} radii; give one radius"
                " per centre"
            )
        if len(centres):
            vertices, normals, faces = sphere_mesh(centres, radii)
            marker = glb.add_material("drag_point", DRAG_POINT_COLOR, roughness=1.0)
            mesh = glb.add_mesh("drag_points", vertices, normals, faces, marker)
            children.append(glb.add_node("drag_points", mesh))

    root = glb.add_node(tree.name, children=children)
    glb.gltf.scenes = [pygltflib.Scene(name=tree.name, nodes=[root])]
    glb.gltf.scene = 0
    return glb.save(path)
