"""The `output:` section of a run config: the output folder and what is written into it
(cache frames, glTF, EXR wind slices, USD)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator

from treewind.config.base import FsPath, StrictModel
from treewind.errors import excerpt

# --- output -------------------------------------------------------------------------

_SLICE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


class CacheOutput(StrictModel):
    enabled: bool = True
    every: int = Field(
        1,
        ge=1,
        description="Write a cache frame every N frames and at the config's last frame (a run"
        " stopped early with --frames keeps this schedule).",
    )
    particle_sample: int = Field(0, ge=0, description="Particles stored per frame (0: none).")


class GltfOutput(StrictModel):
    enabled: bool = True
    per_tree: bool = Field(False, description="One .glb per tree instead of one for the stand.")
    rig: Literal["full", "game", "game_far"] = Field(
        "full",
        description="Rig preset: full (a joint per segment), game (at most 256 joints per"
        " tree: Unreal's default 8-bit bone index), game_far (64 joints, no twigs under"
        " 5 mm). Every vertex has one influence. max_joints and min_radius override it.",
    )
    max_joints: int | None = Field(
        None, ge=1, description="Merge segment chains down to this many joints per tree."
    )
    min_radius: float | None = Field(
        None,
        gt=0.0,
        description="Level of detail, m: twigs thinner than this at their base leave the"
        " mesh and the skin; their leaves ride the nearest kept branch. The simulation"
        " keeps them (their drag still moves the parents).",
    )
    quantize: bool = Field(False, description="Store rotations as normalised int16.")


class UsdOutput(StrictModel):
    enabled: bool = Field(True, description="Write usd/stand.usdc at the end of the run.")
    every: int = Field(1, ge=1, description="Keep every N-th cached frame (and the last).")
    first: int | None = Field(None, ge=1, description="First frame to keep (default: 1).")
    last: int | None = Field(None, ge=1, description="Last frame to keep (default: the end).")
    skinned: bool = Field(
        True,
        description="Also each tree's mesh (the glTF's tubes and leaf cards) bound to a"
        " UsdSkel skeleton, one joint per segment, its rotations time-sampled.",
    )


class SliceConfig(StrictModel):
    axis: Literal["x", "y", "z"] = Field(description="Normal of the plane.")
    at: float = Field(description="Position of the plane along its axis in m.")


class ExrOutput(StrictModel):
    every: int = Field(
        1,
        ge=1,
        description="Write slices every N frames and at the config's last frame (a run"
        " stopped early with --frames keeps this schedule).",
    )
    half: bool = Field(False, description="Store half floats instead of float32.")
    slices: dict[str, SliceConfig] = Field(
        default_factory=dict, description="Named planes of the wind."
    )

    @field_validator("slices")
    @classmethod
    def _names(cls, slices: dict[str, SliceConfig]) -> dict[str, SliceConfig]:
        for name in slices:
            if not _SLICE_NAME.match(name):
                raise ValueError(
                    f"slice name {excerpt(name)} must be letters, digits, '_' or '-' (it"
                    " names files)"
                )
        return slices


class OutputConfig(StrictModel):
    dir: FsPath = Field(
        Path("out/run"), description="Output folder, relative to the current directory."
    )
    cache: CacheOutput = Field(default_factory=CacheOutput)
    gltf: GltfOutput = Field(default_factory=GltfOutput)
    exr: ExrOutput = Field(default_factory=ExrOutput)
    usd: UsdOutput = Field(default_factory=UsdOutput)
    checkpoint_interval: float = Field(
        30.0,
        ge=0.0,
        description="Wall-clock seconds between checkpoints (cache/checkpoint.npz, for"
        " --resume); the run's last frame always gets one, 0 writes one every frame. A"
        " resumed run redoes the frames since the checkpoint, to the same bits.",
    )
