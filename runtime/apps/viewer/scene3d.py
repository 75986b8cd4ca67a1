"""MuJoCo geoms as Rerun primitives: one batch per primitive type, posed in the world frame.

:func:`shapes` is logged once (static), :func:`placements` at every pose update (only poses and colours travel).

What must hold: a MuJoCo capsule (centre, half-length along its z, radius) becomes a Rerun capsule that covers
exactly the same segment (Rerun's capsule runs from its origin to ``length`` along its z, so the origin moves
back by the half-length); boxes, ellipsoids and spheres keep their centres and half-sizes, cylinders their centre,
full length and radius; rotations are MuJoCo's ``geom_xmat`` as quaternions (x, y, z, w). Colours are RGBA
bytes, one per geom, in :attr:`ModelGeometry.geoms` order.
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from teleimpedance.runtime.apps.viewer.geometry import ModelGeometry, Poses


def quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices → (n, 4) unit quaternions, x y z w (Rerun's order)."""
    out = np.zeros((len(rotations), 4))
    wxyz = np.zeros(4)
    for i, r in enumerate(rotations):
        mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(r).reshape(9))
        out[i] = (wxyz[1], wxyz[2], wxyz[3], wxyz[0])
    return out


def base_colors(geometry: ModelGeometry) -> np.ndarray:
    """The model's own geom colours as RGBA bytes, (n, 4)."""
    return np.array([[round(255 * c) for c in g.rgba] for g in geometry.geoms], dtype=np.uint8)


def _groups(geometry: ModelGeometry) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, g in enumerate(geometry.geoms):
        groups.setdefault(g.kind, []).append(i)
    return groups


_ENTITY = {
    "capsule": "capsules",
    "cylinder": "cylinders",
    "box": "boxes",
    "sphere": "spheres",
    "ellipsoid": "ellipsoids",
}


def shapes(geometry: ModelGeometry) -> dict[str, rr.AsComponents]:
    """What never changes (sizes, solid fill), per primitive entity: logged once, static."""
    out: dict[str, rr.AsComponents] = {}
    for kind, idx in _groups(geometry).items():
        sizes = np.array([geometry.geoms[i].size for i in idx])
        if kind == "capsule":
            out["capsules"] = rr.Capsules3D(lengths=2 * sizes[:, 1], radii=sizes[:, 0], fill_mode="solid")
        elif kind == "cylinder":
            out["cylinders"] = rr.Cylinders3D(lengths=2 * sizes[:, 1], radii=sizes[:, 0], fill_mode="solid")
        elif kind == "box":
            out["boxes"] = rr.Boxes3D(half_sizes=sizes, fill_mode="solid")
        else:  # sphere (size: radius) and ellipsoid (half-sizes)
            half_sizes = np.repeat(sizes[:, :1], 3, axis=1) if kind == "sphere" else sizes
            out[_ENTITY[kind]] = rr.Ellipsoids3D(half_sizes=half_sizes, fill_mode="solid")
    return out


def placements(geometry: ModelGeometry, poses: Poses, colors: np.ndarray) -> dict[str, rr.AsComponents]:
    """Where each primitive is now, and its colour (RGBA bytes per geom), per primitive entity."""
    quats = quaternions_xyzw(poses.rotations)
    out: dict[str, rr.AsComponents] = {}
    for kind, idx in _groups(geometry).items():
        centers, q, col = poses.centers[idx], quats[idx], colors[idx]
        if kind == "capsule":
            half = np.array([geometry.geoms[i].size[1] for i in idx])
            axis = poses.rotations[idx][:, :, 2]  # each geom's local z in the world frame
            out["capsules"] = rr.Capsules3D.from_fields(
                translations=centers - axis * half[:, None], quaternions=q, colors=col
            )
        elif kind == "cylinder":
            out["cylinders"] = rr.Cylinders3D.from_fields(centers=centers, quaternions=q, colors=col)
        elif kind == "box":
            out["boxes"] = rr.Boxes3D.from_fields(centers=centers, quaternions=q, colors=col)
        else:
            out[_ENTITY[kind]] = rr.Ellipsoids3D.from_fields(centers=centers, quaternions=q, colors=col)
    return out
