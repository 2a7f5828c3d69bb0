"""The WAM's link poses from joint angles, by MuJoCo forward kinematics, for the viewer.

The MuJoCo model is the one the simulation runs (``blindsearch.control.wam.build_mjcf``
of the same scene; its world frame is the table frame), so the drawn arm is the simulated
arm: the fingertip site of the forward kinematics is the logged tip (tested).

Entities: ``world/arm/<body>`` carries the body's pose in the table frame per step
(``Transform3D``, columnar); ``world/arm/<body>/geom_<j>`` its visual geoms (static, in the
body frame): capsules, spheres and cylinders as Rerun primitives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from blindsearch.scene import Scene


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q)[..., [1, 2, 3, 0]]


@dataclass
class ArmKinematics:
    """Forward kinematics of the simulated WAM over ``scene`` (see the module docstring)."""

    scene: Scene
    probe_length: float = 0.15

    def __post_init__(self) -> None:
        import mujoco

        from blindsearch.control import wam

        self.model = mujoco.MjModel.from_xml_string(
            wam.build_mjcf(self.scene, probe_length=self.probe_length))
        self.data = mujoco.MjData(self.model)
        m = self.model
        # Bodies that move with the arm or hold its base: every body but the world.
        self.bodies = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
                       for b in range(1, m.nbody)]
        self.tip_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        self.n_joints = 7

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body positions (n, B, 3), quaternions (n, B, 4, xyzw) and tip (n, 3) for ``q`` (n, 7)."""
        import mujoco

        q = np.atleast_2d(np.asarray(q, dtype=float))
        m, d = self.model, self.data
        n, B = len(q), m.nbody - 1
        pos = np.empty((n, B, 3))
        quat = np.empty((n, B, 4))
        tip = np.empty((n, 3))
        for i in range(n):
            d.qpos[:self.n_joints] = q[i]
            mujoco.mj_kinematics(m, d)
            pos[i] = d.xpos[1:]
            quat[i] = d.xquat[1:]
            tip[i] = d.site_xpos[self.tip_site]
        return pos, _wxyz_to_xyzw(quat), tip

    def log_geometry(self, rec: Any, root: str = "world/arm") -> list[str]:
        """Log each body's visual geoms (static, body frame); returns the body entity paths."""
        import mujoco
        import rerun as rr

        m = self.model
        paths = []
        for b, name in enumerate(self.bodies, start=1):
            ent = f"{root}/{name}"
            paths.append(ent)
            for g in np.flatnonzero(m.geom_bodyid == b):
                gtype = int(m.geom_type[g])
                size = m.geom_size[g]
                pos = m.geom_pos[g].copy()
                quat = _wxyz_to_xyzw(m.geom_quat[g])
                rgba = np.clip(m.geom_rgba[g] * 255, 0, 255).astype(np.uint8)
                gent = f"{ent}/geom_{int(g)}"
                if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    R = np.empty(9)
                    mujoco.mju_quat2Mat(R, m.geom_quat[g])
                    axis = R.reshape(3, 3)[:, 2]
                    # Rerun's capsule runs from its origin along +z; MuJoCo's is centred.
                    rec.log(gent, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                                                translations=[pos - size[1] * axis],
                                                quaternions=[quat], colors=[rgba]),
                            static=True)
                elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
                    rec.log(gent, rr.Ellipsoids3D(centers=[pos], half_sizes=[[size[0]] * 3],
                                                  colors=[rgba], fill_mode="solid"),
                            static=True)
                elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
                    rec.log(gent, rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]],
                                                 centers=[pos], quaternions=[quat],
                                                 colors=[rgba]), static=True)
                elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
                    rec.log(gent, rr.Boxes3D(centers=[pos], half_sizes=[size],
                                             quaternions=[quat], colors=[rgba],
                                             fill_mode="solid"), static=True)
        return paths

    def log_motion(self, rec: Any, frames: np.ndarray, t: np.ndarray, q: np.ndarray,
                   root: str = "world/arm") -> np.ndarray:
        """Log every body's pose per step (columnar); returns the FK tip positions (n, 3)."""
        import rerun as rr

        from blindsearch.viz.recording import time_indexes

        pos, quat, tip = self.poses(q)
        idx = time_indexes(frames, t)
        for b, name in enumerate(self.bodies):
            rec.send_columns(f"{root}/{name}", indexes=idx,
                             columns=rr.Transform3D.columns(translation=pos[:, b],
                                                            quaternion=quat[:, b]))
        return tip
