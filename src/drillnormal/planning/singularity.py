"""How far a posture is from the arm's singularities, and the track positions that keep away
from the stretched elbow.

For an arm with a closed form (``opw``: KUKA, ABB; ``ur``), from the joint axes as lines in the
base frame at ``q`` (the ``WORLD`` joint Jacobian: a revolute column :math:`(v, \\omega)` has its
axis through :math:`\\omega \\times v`):

- **elbow**: the angle :math:`\\gamma \\in [0, \\pi]` between :math:`e`, the common perpendicular
  of axes 2 and 3, and :math:`v`, the elbow point (the wrist point; a point of axis 4 on a
  ``ur`` arm) seen from axis 3, both across axis 3. :math:`\\gamma = 0` is the stretched arm,
  :math:`\\gamma = \\pi` the folded one (the two elbow roots meet); the distance is
  :math:`\\min(\\gamma, \\pi - \\gamma)`;
- **wrist**: the angle between axes 4 and 6, :math:`\\min(\\beta, \\pi - \\beta)` (0 at A5 = 0).

The elbow angle depends only on the elbow point's distance :math:`r` from axis 2 across it,
:math:`r^2 = |e|^2 + |v|^2 + 2|e||v|\\cos\\gamma`; on a track that moves the arm base along a
rail, :meth:`SingularityModel.track_intervals` gives every run of rail positions whose :math:`r`
keeps the elbow ``margin`` away from both singular values, the shoulder turning to face the
wrist.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..robots import Robot
from ..robots.kinematics import ArmStructure

__all__ = ["SingularityDistance", "SingularityModel", "condition_number"]

_TRACK_SAMPLE = 1e-3  #: resolution of the track interval [m]
_MODEL_MATCH = 1e-6  #: the planar reach model must give the arm's own elbow within this [m]
_SHOULDER_AXIS = 1e-3  #: the elbow point this near the A1 axis ends a run (the shoulder flips) [m]


class SingularityDistance(NamedTuple):
    """Angles from the singular postures [rad]."""

    elbow: float
    wrist: float

    @property
    def smallest(self) -> float:
        """The smaller of the two [rad]."""
        return min(self.elbow, self.wrist)


def condition_number(J: np.ndarray) -> float:
    """:math:`\\sigma_{max} / \\sigma_{min}` of the tool Jacobian (its six rows; mixed units)."""
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf


def _perp(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    return x - w * (w @ x)


class SingularityModel:
    """Singularity distances of one arm (one per thread: it keeps a ``pin.Data``).

    Args:
        robot: the arm.
        structure: its closed-form structure (family ``opw`` or ``ur``); other arms get
            infinite distances (no singularity is known to the planner).
    """

    def __init__(self, robot: Robot, structure: ArmStructure | None) -> None:
        self.robot = robot
        ok = structure is not None and structure.family in ("opw", "ur")
        self.structure = structure if ok else None
        self._data = robot.create_data()
        if self.structure is not None:
            self._v = [int(robot.model.idx_vs[j]) for j in self.structure.joints]

    @property
    def known(self) -> bool:
        """Whether the arm's singularities are known (a closed-form arm)."""
        return self.structure is not None

    def _lines(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The six arm axes at ``q``: directions (6, 3) and a point of each (6, 3), base frame."""
        r = self.robot
        J = pin.computeJointJacobians(r.model, self._data, q)[:, self._v]
        w = J[3:].T
        p = np.cross(w, J[:3].T)
        return w, p

    def _elbow_point(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        assert self.structure is not None
        if self.structure.family == "ur":
            return p[3]
        return _closest_point(p[4], w[4], p[5], w[5])  # the wrist point (axes 5 and 6 meet)

    def distance(self, q: np.ndarray) -> SingularityDistance:
        """The elbow's and the wrist's angles from their singular values at ``q`` [rad]."""
        if self.structure is None:
            return SingularityDistance(math.inf, math.inf)
        w, p = self._lines(q)
        e = _perp(w[2], p[2] - p[1])
        v = _perp(w[2], self._elbow_point(w, p) - p[2])
        ne, nv = float(np.linalg.norm(e)), float(np.linalg.norm(v))
        if ne < 1e-9 or nv < 1e-9:
            elbow = math.inf
        else:
            gamma = math.acos(max(-1.0, min(1.0, float(e @ v) / (ne * nv))))
            elbow = min(gamma, math.pi - gamma)
        beta = math.acos(max(-1.0, min(1.0, abs(float(w[3] @ w[5])))))
        return SingularityDistance(elbow, beta)

    def track_interval(
        self, q: np.ndarray, T_base_tool: pin.SE3, track: int, margin: float, span: float
    ) -> tuple[float, float] | None:
        """The run of :meth:`track_intervals` that holds ``q[track]`` (``None``: the model does
        not hold for this arm, or ``q`` itself is not inside)."""
        runs = self.track_intervals(q, T_base_tool, track, margin, span)
        e0 = float(q[track])
        if runs is None:
            return None
        slack = _TRACK_SAMPLE
        return next((run for run in runs if run[0] - slack <= e0 <= run[1] + slack), None)

    def track_intervals(
        self, q: np.ndarray, T_base_tool: pin.SE3, track: int, margin: float, span: float
    ) -> list[tuple[float, float]] | None:
        """Every run of rail positions ``[low, high]`` [m] within ``span`` of ``q[track]`` (and
        the limits) at which the elbow point of the pose ``T_base_tool`` stays ``margin`` [rad]
        away from the stretched and the folded elbow, the tool pose held and the arm's shoulder
        root kept (the shoulder facing the elbow point, or facing away, as at ``q``), in rail
        order; ``None`` when the planar reach model does not hold for this arm (offsets across
        the arm's plane). The runs need not hold ``q[track]``: a target near the shoulder is
        reached from either side of it along the rail, the folded elbow between.

        ``q`` must put the tool at ``T_base_tool``; the rail moves the arm base without turning
        it (a prismatic joint before the arm). The shoulder root is the same on either side of
        the A2 axis (the elbow point's distance across it is :math:`|\\rho - a|` facing,
        :math:`\\rho + a` facing away); it ends only where the elbow point crosses the A1
        axis (:math:`\\rho = 0`, the shoulder singularity)."""
        if self.structure is None:
            return None
        r = self.robot
        w, p = self._lines(q)
        J = pin.computeJointJacobians(r.model, self._data, q)
        d = J[:3, int(r.model.idx_vs[_joint_of(r, track)])]
        if np.linalg.norm(J[3:, int(r.model.idx_vs[_joint_of(r, track)])]) > 1e-12:
            return None
        elbow_point = self._elbow_point(w, p)
        e = _perp(w[2], p[2] - p[1])
        v = _perp(w[2], elbow_point - p[2])
        E, V = float(np.linalg.norm(e)), float(np.linalg.norm(v))
        w1, p1 = w[0], p[0]
        # the A2 axis at its distance a and height c from the A1 axis, facing the elbow point
        foot = _closest_point(p[1], w[1], p1, w1, on_first=True)
        a_vec = _perp(w1, foot - p1)
        a = float(np.linalg.norm(a_vec))
        h0 = _perp(w1, elbow_point - p1)
        front = float(a_vec @ h0) >= 0.0
        z = float(w1 @ (elbow_point - p1)) - float(w1 @ (foot - p1))
        rho0 = float(np.linalg.norm(h0))
        r0 = math.hypot(rho0 - a if front else rho0 + a, z)
        if abs(r0 - float(np.linalg.norm(_perp(w[1], elbow_point - foot)))) > _MODEL_MATCH:
            return None
        e0 = float(q[track])
        lo, hi = float(r.lower[track]), float(r.upper[track])
        lo, hi = max(lo, e0 - span), min(hi, e0 + span)
        if hi < lo:
            return []
        n = int(math.ceil((hi - lo) / _TRACK_SAMPLE)) + 1
        es = np.linspace(lo, hi, max(n, 2))
        h = h0[None, :] - (es - e0)[:, None] * _perp(w1, d)[None, :]
        zz = z - (es - e0) * float(w1 @ d)
        rho = np.linalg.norm(h, axis=1)
        rr = np.hypot(rho - a if front else rho + a, zz)
        cos_g = (rr**2 - E**2 - V**2) / (2.0 * E * V)
        ok = (np.abs(cos_g) <= math.cos(margin)) & (rho > _SHOULDER_AXIS)
        runs = []
        k = 0
        while k < len(es):
            if not ok[k]:
                k += 1
                continue
            i = k
            while k + 1 < len(es) and ok[k + 1]:
                k += 1
            runs.append((float(es[i]), float(es[k])))
            k += 1
        return runs


def _joint_of(robot: Robot, iq: int) -> int:
    return next(j for j in robot.joint_ids if robot.model.idx_qs[j] == iq)


def _closest_point(
    pa: np.ndarray, wa: np.ndarray, pb: np.ndarray, wb: np.ndarray, on_first: bool = False
) -> np.ndarray:
    """The midpoint of the common perpendicular of two lines (their meeting point), or with
    ``on_first`` its foot on the first line; unit directions ``wa``, ``wb``."""
    n = pa - pb
    b = float(wa @ wb)
    d, e = float(wa @ n), float(wb @ n)
    den = 1.0 - b * b
    if den < 1e-12:
        return pa
    s = (b * e - d) / den
    t = (e - b * d) / den
    return pa + s * wa if on_first else 0.5 * (pa + s * wa + pb + t * wb)
