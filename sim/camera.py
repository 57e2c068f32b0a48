"""A fixed pinhole camera: RGB snapshot, instance masks with part names, intrinsics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from sim.config import CameraConfig


@dataclass
class Snapshot:
    """One image: ``rgb`` (h, w, 3) uint8, ``labels`` (h, w) uint8 instance ids, ``names`` id -> part.

    Label 0 is the background; every other label is one part instance. The intrinsics are
    those of an ideal pinhole camera, OpenCV convention (x right, y down, z forward).
    """

    rgb: np.ndarray
    labels: np.ndarray
    names: dict[int, str]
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

    def snapshot(self, parts: dict[int, str]) -> Snapshot:
        """Render now; ``parts`` maps pybullet body ids to part names (others are background)."""
        cfg = self.cfg
        _, _, rgba, _, seg = pb.getCameraImage(
            cfg.width, cfg.height, self.view, self.proj, renderer=self.renderer,
            physicsClientId=self.c,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height, cfg.width, 4)[:, :, :3].copy()
        body = np.asarray(seg, dtype=np.int64).reshape(cfg.height, cfg.width)  # body id, -1: none
        labels = np.zeros(seg.shape, dtype=np.uint8)
        names: dict[int, str] = {}
        for i, (bid, name) in enumerate(sorted(parts.items()), start=1):
            labels[body == bid] = i
            names[i] = name
        return Snapshot(rgb, labels, names, self.fx, self.fy, self.cx, self.cy, tuple(self.view))
