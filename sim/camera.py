"""A fixed pinhole camera: RGB snapshot, instance masks with part names, intrinsics."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from sim.config import CameraConfig
from sim.rotations import quat_from_axes


@dataclass
class Snapshot:
    """One image: ``rgb`` (h, w, 3) uint8, ``labels`` (h, w) uint16 instance ids, ``names`` id -> part.

    Label 0 is the background; every other label is one part instance. The intrinsics are
    those of an ideal pinhole camera, OpenCV convention (x right, y down, z forward).
    """

    rgb: np.ndarray
    labels: np.ndarray
    names: dict[int, str]
    depth: np.ndarray  # (h, w) float32, metres along the optical axis
    fx: float
    fy: float
    cx: float
    cy: float
    view: tuple[float, ...]  # 4x4 world -> camera (OpenGL, column-major), as pybullet gives it

    def mask(self, name: str) -> np.ndarray:
        """Boolean mask of the part called ``name`` (all False if not in view)."""
        ids = [i for i, n in self.names.items() if n == name]
        return np.isin(self.labels, ids)


class Camera:
    """Renders with pybullet's CPU renderer in DIRECT mode (the OpenGL one under the GUI)."""

    def __init__(self, client: int, cfg: CameraConfig, gui: bool) -> None:
        self.c, self.cfg = client, cfg
        self.view = pb.computeViewMatrix(cfg.eye, cfg.target, cfg.up, physicsClientId=client)
        aspect = cfg.width / cfg.height
        self.proj = pb.computeProjectionMatrixFOV(math.degrees(cfg.fov), aspect, cfg.near, cfg.far, physicsClientId=client)
        self.renderer = pb.ER_BULLET_HARDWARE_OPENGL if gui else pb.ER_TINY_RENDERER
        self.fy = (cfg.height / 2) / math.tan(cfg.fov / 2)
        self.fx = self.fy  # square pixels: pybullet's fov is the vertical one
        self.cx, self.cy = cfg.width / 2, cfg.height / 2

    def snapshot(self, parts: dict[int, str], light: Mapping[str, Any] | None = None) -> Snapshot:
        """Render now; ``parts`` maps pybullet body ids to part names (others are background).

        ``light``: ``getCameraImage``'s light arguments (``lightDirection``,
        ``lightAmbientCoeff``, ``lightDiffuseCoeff``), those given only: pybullet's defaults
        otherwise (the nominal image)."""
        cfg = self.cfg
        _, _, rgba, zbuf, seg = pb.getCameraImage(
            cfg.width, cfg.height, self.view, self.proj, renderer=self.renderer,
            physicsClientId=self.c, **dict(light or {}),
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height, cfg.width, 4)[:, :, :3].copy()
        body = np.asarray(seg, dtype=np.int64).reshape(cfg.height, cfg.width)  # body id, -1: none
        z = np.asarray(zbuf, dtype=np.float64).reshape(cfg.height, cfg.width)
        # OpenGL depth buffer -> metric depth along the optical axis
        n, f = cfg.near, cfg.far
        depth = (f * n / (f - (f - n) * z)).astype(np.float32)
        labels = np.zeros(body.shape, dtype=np.uint16)
        names: dict[int, str] = {}
        for i, (bid, name) in enumerate(sorted(parts.items()), start=1):
            labels[body == bid] = i
            names[i] = name
        return Snapshot(rgb, labels, names, depth, self.fx, self.fy, self.cx, self.cy, tuple(self.view))

    def optical_pose(self) -> tuple[float, ...]:
        """The optical frame in the world (z forward, x right, y down) as [x, y, z, qx, qy, qz, qw]."""
        cfg = self.cfg
        eye, tgt, up = (np.asarray(v, dtype=float) for v in (cfg.eye, cfg.target, cfg.up))
        z = tgt - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        return (*eye.tolist(), *quat_from_axes(tuple(z), tuple(x)))
