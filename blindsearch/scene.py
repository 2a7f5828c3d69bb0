"""The known map: table, goal block, start regions, workspace, and the touch sensation model.

Everything a blind searcher (human or robot) knows before it starts is here. It imports
nothing else of blindsearch, so every stage can share it.

Geometry is a list of solid axis-aligned boxes: the table and the goal block. The contact
features of a box follow its topology: a point in contact with a box touches a **surface**
when it is near one face only, an **edge** when it is near two faces (the rim of the top,
and the table's vertical edges), a **corner** when near three. The table's vertical sides
are faces like the top, so a hand that slides off an edge still feels something.

The sensation model (method.md section 2)
-----------------------------------------
For a point p and a box with centre c and half-extents h, let ``s_a = h_a - |p_a - c_a|``
for each axis a: the *inward* distance from p to the box's boundary along that axis
(negative when p lies beyond that face). Then

* ``contact = sigmoid((contact_distance - d) / contact_width)`` with d the Euclidean
  distance from p to the box (0 inside);
* ``b_a = sigmoid((feature_radius - s_a) / feature_width)``: how close p is to the
  boundary along axis a; sorted so that ``b1 >= b2 >= b3``;
* M = (corner, edge, surface, air) = (contact b3, contact (b2 - b3), contact (1 - b2),
  1 - contact).

M is a multinomial by construction (non-negative, sums to one). The logistics are steep
(millimetre widths), so M is nearly one-hot and flat-topped inside each feature: a
prototype showed that Gaussian kernels on feature distances leave so much mass on the
non-dominant features that 1 - JSD cannot tell a corner from an edge (see
``shared/reference/lessons.md``). Inward distances, not 3-D distances to the edge lines,
are used so that no false "surface" band appears just outside an edge. With several
boxes, the features of the nearest box are used.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

FEATURES: tuple[str, ...] = ("corner", "edge", "surface", "air")
"""Order of the sensation multinomial's entries."""

CORNER, EDGE, SURFACE, AIR = range(4)


def within(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) bool: ``lo <= p <= hi`` on every axis, for points (N, 3).

    The same as ``np.all((p >= lo) & (p <= hi), axis=-1)``, column by column: a reduction
    along a length-3 axis costs numpy more than the six comparisons (3x at N = 1000)."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return ((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
            & (z >= lo[2]) & (z <= hi[2]))


def _strictly_inside(s: np.ndarray) -> np.ndarray:
    """(...) bool from inward distances ``s`` (..., 3): every one positive (inside a box,
    not on its surface); ``np.all(s > 0, axis=-1)`` column by column."""
    return (s[..., 0] > 0.0) & (s[..., 1] > 0.0) & (s[..., 2] > 0.0)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    # exp of a large negative number underflows to 0 harmlessly; clip avoids overflow warnings.
    return 1.0 / (1.0 + np.exp(-np.clip(x, -60.0, 60.0)))


@dataclass(frozen=True)
class Box:
    """A solid axis-aligned box, given by its centre and its full size (metres)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]

    @property
    def half(self) -> np.ndarray:
        return 0.5 * np.asarray(self.size, dtype=float)

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float) - self.half

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float) + self.half

    @classmethod
    def from_bounds(cls, lo: Any, hi: Any) -> Box:
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        return cls(tuple((0.5 * (lo + hi)).tolist()), tuple((hi - lo).tolist()))

    def inward(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) inward distances ``h_a - |p_a - c_a|`` along each axis."""
        return self.half - np.abs(points - np.asarray(self.center))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) Euclidean distance to the box, negative inside (depth to the nearest face)."""
        s = self.inward(points)
        outside = np.linalg.norm(np.minimum(s, 0.0), axis=-1)
        inside = np.min(s, axis=-1)
        return np.where(outside > 0.0, outside, -np.maximum(inside, 0.0))

    def corners(self) -> np.ndarray:
        """(8, 3) vertices."""
        lo, hi = self.lo, self.hi
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                         for z in (lo[2], hi[2])])

    def edges(self) -> np.ndarray:
        """(12, 2, 3) segments (pairs of vertices differing along one axis)."""
        v = self.corners()
        segs = []
        for i in range(8):
            for j in range(i + 1, 8):
                if np.count_nonzero(v[i] != v[j]) == 1:
                    segs.append((v[i], v[j]))
        return np.array(segs)


@dataclass(frozen=True)
class StartRegion:
    """Where a search may begin: uniform over ``center +- spread`` (half-widths, metres)."""

    name: str
    center: tuple[float, float, float]
    spread: tuple[float, float, float]

    @property
    def box(self) -> Box:
        return Box(self.center, tuple(2.0 * np.asarray(self.spread)))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) points drawn uniformly from the region."""
        c = np.asarray(self.center)
        s = np.asarray(self.spread)
        return c + rng.uniform(-1.0, 1.0, size=(n, 3)) * s

    def contains(self, points: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        d = np.abs(np.atleast_2d(points) - np.asarray(self.center))
        return np.all(d <= np.asarray(self.spread) + tol, axis=-1)


@dataclass(frozen=True)
class Scene:
    """The known map of a blind search.

    Parameters
    ----------
    name : str
        A short name, recorded in datasets and model files.
    table : Box
        The table (solid). Its top is the search surface.
    goal : Box
        The goal block (solid); touching it ends the search.
    start_regions : tuple of StartRegion
        Where searches begin.
    workspace : Box
        Where the hand can be. Beyond it a position is infeasible (particles die).
    contact_distance : float
        Distance (m) from a box within which the hand is in contact (~1 cm).
    contact_width : float
        Width (m) of the contact logistic (~1 mm): how soft "in contact" is.
    feature_radius : float
        Inward distance (m) from a face boundary within which an edge/corner is felt.
    feature_width : float
        Width (m) of the edge/corner logistics.
    """

    name: str
    table: Box
    goal: Box
    start_regions: tuple[StartRegion, ...]
    workspace: Box
    contact_distance: float = 0.01
    contact_width: float = 0.001
    feature_radius: float = 0.005
    feature_width: float = 0.001
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> Scene:
        """The original experiment (Chambrier & Billard 2013), from the packaged TOML."""
        ref = resources.files("blindsearch") / "scenes" / "default.toml"
        with ref.open("rb") as f:
            return cls.from_dict(tomllib.load(f), source="<default scene>")

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Load a scene from a TOML file (see ``blindsearch/scenes/default.toml``)."""
        from blindsearch.errors import BadInput

        path = Path(path)
        try:
            with path.open("rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise BadInput("no such scene file", path) from None
        except tomllib.TOMLDecodeError as e:
            raise BadInput(f"not valid TOML ({e})", path) from None
        except UnicodeDecodeError:
            raise BadInput("not a text (TOML) file", path) from None
        except OSError as e:  # a directory, no permission, ...
            raise BadInput(f"cannot read scene file ({e.strerror})", path) from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<scene>") -> Scene:
        """Build a scene from the dictionary form written by :meth:`to_dict`."""
        from blindsearch.errors import BadInput

        def vec3(obj: Any, key: str, where: str) -> tuple[float, float, float]:
            if key not in obj:
                raise BadInput(f"missing '{key}'", source, where)
            v = obj[key]
            try:
                arr = np.asarray(v, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise BadInput(f"'{key}' must be 3 numbers", source, where) from None
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise BadInput(f"'{key}' must be 3 finite numbers", source, where)
            return tuple(arr.tolist())

        def box(obj: Any, where: str) -> Box:
            if not isinstance(obj, Mapping):
                raise BadInput("expected a table with center/size or lo/hi", source, where)
            if "lo" in obj or "hi" in obj:
                b = Box.from_bounds(vec3(obj, "lo", where), vec3(obj, "hi", where))
            else:
                b = Box(vec3(obj, "center", where), vec3(obj, "size", where))
            if np.any(np.asarray(b.size) <= 0):
                raise BadInput("box sizes must be positive", source, where)
            return b

        from collections.abc import Mapping, Sequence

        def is_list(v: Any) -> bool:
            return isinstance(v, Sequence) and not isinstance(v, str | bytes)

        if not isinstance(data, Mapping):
            raise BadInput("expected a table of scene sections", source)
        for key in ("table", "goal", "workspace"):
            if key not in data:
                raise BadInput(f"missing section [{key}]", source)
        if not is_list(data.get("start_regions", [])):
            raise BadInput("expected an array of tables [[start_regions]]", source,
                           "start_regions")
        if not isinstance(data.get("contact", {}), Mapping):
            raise BadInput("expected a table", source, "[contact]")
        regions = []
        for i, r in enumerate(data.get("start_regions", [])):
            where = f"start_regions[{i}]"
            if not isinstance(r, Mapping) or "name" not in r:
                raise BadInput("each start region needs a name", source, where)
            spread = vec3(r, "spread", where)
            if np.any(np.asarray(spread) < 0):
                raise BadInput("spread must be non-negative", source, where)
            regions.append(StartRegion(str(r["name"]), vec3(r, "center", where), spread))
        if not regions:
            raise BadInput("at least one [[start_regions]] is needed", source)
        contact = data.get("contact", {})
        params = {}
        for key in ("contact_distance", "contact_width", "feature_radius", "feature_width"):
            if key in contact:
                val = contact[key]
                try:
                    ok = (isinstance(val, int | float) and not isinstance(val, bool)
                          and 0 < float(val) < float("inf"))
                except (TypeError, ValueError, OverflowError):  # 10**400 too
                    ok = False
                if not ok:
                    raise BadInput(f"'{key}' must be a positive number", source, "[contact]")
                params[key] = float(val)
        return cls(
            name=str(data.get("name", Path(source).stem)),
            table=box(data["table"], "[table]"),
            goal=box(data["goal"], "[goal]"),
            start_regions=tuple(regions),
            workspace=box(data["workspace"], "[workspace]"),
            **params,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON/TOML friendly), the inverse of :meth:`from_dict`."""
        return {
            "name": self.name,
            "table": {"center": list(self.table.center), "size": list(self.table.size)},
            # centre/size, the stored form, so that from_dict(to_dict()) == self exactly
            # (lo/hi would go through centre = (lo + hi) / 2 and lose the last bits).
            "goal": {"center": list(self.goal.center), "size": list(self.goal.size)},
            "workspace": {"center": list(self.workspace.center),
                          "size": list(self.workspace.size)},
            "start_regions": [
                {"name": r.name, "center": list(r.center), "spread": list(r.spread)}
                for r in self.start_regions
            ],
            "contact": {
                "contact_distance": self.contact_distance,
                "contact_width": self.contact_width,
                "feature_radius": self.feature_radius,
                "feature_width": self.feature_width,
            },
        }

    def with_params(self, **kwargs: Any) -> Scene:
        """A copy with some fields replaced."""
        return replace(self, **kwargs)

    # ------------------------------------------------------------------ queries
    @property
    def boxes(self) -> tuple[Box, ...]:
        """The solid boxes that can be touched: table first, then the goal block."""
        return (self.table, self.goal)

    @property
    def table_top(self) -> float:
        """z of the table's top surface."""
        return float(self.table.hi[2])

    @property
    def goal_center(self) -> np.ndarray:
        return np.asarray(self.goal.center, dtype=float)

    def start_region(self, name: str) -> StartRegion:
        for r in self.start_regions:
            if r.name == name:
                return r
        names = ", ".join(r.name for r in self.start_regions)
        from blindsearch.errors import BadInput

        raise BadInput(f"unknown start region '{name}' (known: {names})")

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance to the nearest solid box, negative inside one."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.min(np.stack([b.signed_distance(pts) for b in self.boxes]), axis=0)

    def in_workspace(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.ndim != 2 or pts.shape[1] != 3:
            return np.all((pts >= self.workspace.lo) & (pts <= self.workspace.hi), axis=-1)
        return within(pts, self.workspace.lo, self.workspace.hi)

    def feasible(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: inside the workspace and not inside a solid box (on its surface is
        feasible: ``signed_distance >= 0``)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        ok = self.in_workspace(pts)
        for b in self.boxes:
            # strictly inside a box: every inward distance positive (signed distance < 0)
            ok &= ~_strictly_inside(b.inward(pts))
        return ok

    def goal_touched(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: within contact distance of the goal block."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return self.goal.signed_distance(pts) <= self.contact_distance

    def sensation(self, points: np.ndarray) -> np.ndarray:
        """(N, 4) multinomials over (corner, edge, surface, air) at ``points`` (N, 3).

        The same function gives the real sensation of a tracked hand and the virtual
        sensation of particles. See the module docstring for the model.
        """
        return self.sensation_feasible(points)[0]

    def sensation_feasible(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sensation` and :meth:`feasible` at ``points`` together (one pass over
        the boxes: what a filter's likelihood needs at every step)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.shape[-1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
        best_d = None
        best_s = None
        ok = self.in_workspace(pts)
        for b in self.boxes:
            s = b.inward(pts)
            s0, s1, s2 = s[:, 0], s[:, 1], s[:, 2]
            ok &= ~_strictly_inside(s)
            # |min(s, 0)|, column by column: the same sums, in the same order, as
            # np.linalg.norm(np.minimum(s, 0), axis=-1) (2x faster at N = 1000).
            d = np.minimum(s0, 0.0)
            d *= d
            m = np.minimum(s1, 0.0)
            m *= m
            d += m
            np.minimum(s2, 0.0, out=m)
            m *= m
            d += m
            np.sqrt(d, out=d)
            if best_d is None:
                best_d, best_s = d, s
            else:
                closer = d < best_d
                best_d = np.where(closer, d, best_d)
                best_s = np.where(closer[:, None], s, best_s)
        # The nearest box's feature nearness (elementwise, so the same as choosing among
        # every box's: one sigmoid instead of one a box).
        best_b = _sigmoid((self.feature_radius - best_s) / self.feature_width)
        contact = _sigmoid((self.contact_distance - best_d) / self.contact_width)
        # b1 >= b2 >= b3 of each row, by selection (exactly a sort, 3x cheaper): only the
        # middle and the smallest enter the sensation.
        a, b, c = best_b[:, 0], best_b[:, 1], best_b[:, 2]
        lo_ab = np.minimum(a, b)
        b3 = np.minimum(lo_ab, c)
        b2 = np.maximum(lo_ab, np.minimum(np.maximum(a, b), c))
        out = np.empty((pts.shape[0], 4))
        out[:, CORNER] = contact * b3
        out[:, EDGE] = contact * (b2 - b3)
        out[:, SURFACE] = contact * (1.0 - b2)
        out[:, AIR] = 1.0 - contact
        return out, ok

    def feature_points(self) -> dict[str, np.ndarray]:
        """Geometry of the table's features, for plots and viewers.

        ``corner``: (8, 3) vertices; ``edge``: (12, 2, 3) segments; ``surface``: (6, 3)
        face centres.
        """
        t = self.table
        faces = []
        for a in range(3):
            for sgn in (-1.0, 1.0):
                c = np.asarray(t.center, dtype=float).copy()
                c[a] += sgn * t.half[a]
                faces.append(c)
        return {"corner": t.corners(), "edge": t.edges(), "surface": np.array(faces)}
