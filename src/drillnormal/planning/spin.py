"""The spin search of one target at one track position: a grid of ``grid_step`` over the spin
range (continuation outward from the programmed spin), the admissible ends of the grid's
admissible runs by bisection (an optimum on a joint-margin or singularity limit), the clearance
windows between grid points (a window narrower than the grid), then Brent's bounded minimization
to ``tolerance`` around the best grid points in turn, checking the clearance at the refined
optimum (the expensive test) until one passes; when the refined optimum does not clear but its
grid point does, the optimum lies on the clearance limit, found by bisection to ``tolerance``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize_scalar

from .space import TIE, Found, Point, PostureSpace, Window, falling_ends, flat, ranked

__all__ = ["WINDOW_ITERATIONS", "WINDOW_SUBDIVISIONS", "SpinSearch"]

WINDOW_SUBDIVISIONS = 4  #: sub-grid between grid points where the clearance blocks
WINDOW_ITERATIONS = 20  #: Brent's iterations on the clearance there


class SpinSearch(PostureSpace):
    """The spin search over :class:`~drillnormal.planning.space.PostureSpace`'s postures."""

    def grid(
        self,
        T: pin.SE3,
        q_start: np.ndarray,
        track: float | None = None,
        bounds: Window | None = None,
    ) -> list[Point]:
        """The spin grid of a target inside ``bounds`` (default: the spin range; its ends and
        the programmed spin included), continued outward from the programmed spin."""
        o = self.options
        lo, hi = bounds if bounds is not None else self.bounds()
        n = int(math.floor(o.spin_range / o.grid_step + 1e-9))
        spins = {k * o.grid_step for k in range(-n, n + 1)} | {lo, hi, o.spin_range, -o.spin_range}
        if o.spin_range >= math.pi - 1e-9:  # the full circle: -pi and pi are one spin
            spins = {s for s in spins if s > -math.pi + 1e-9} | (
                {lo} if lo <= -math.pi + 1e-9 else set()
            )
        family = self.family(T, q_start, track)
        q0 = family(0.0, q_start)
        inside = lo - 1e-12 <= 0.0 <= hi + 1e-12
        points = {0.0: self.measure(Point(0.0, track, q0)) if inside else Point(0.0, track, q0)}
        for direction in (1, -1):
            ref = q0 if q0 is not None else q_start
            for s in sorted((s for s in spins if s * direction > 0), key=abs):
                q = family(s, ref)
                point = Point(s, track, q)
                if lo - 1e-12 <= s <= hi + 1e-12:
                    self.measure(point)
                points[s] = point
                ref = q if q is not None else ref
        return [points[s] for s in sorted(points) if lo - 1e-12 <= s <= hi + 1e-12]

    def refine(self, T: pin.SE3, best: Point, low: float, high: float) -> Point:
        """The objective's minimum over spins in ``[low, high]`` around ``best`` (Brent's
        bounded method, to ``tolerance``); ``best`` if nothing there is better."""
        assert best.q is not None
        ref = best.q
        family = self.family(T, ref, best.track)
        return self.brent(best, low, high, lambda s: Point(s, best.track, family(s, ref)))

    def _boundary(self, T: pin.SE3, inside: Point, outside: Point) -> Point:
        """Bisection between an admissible posture and a better one that does not clear: the
        admissible posture nearest the clearance boundary (to ``tolerance``)."""
        assert inside.q is not None
        family = self.family(T, inside.q, inside.track)
        good, bad = inside, outside
        while abs(bad.spin - good.spin) > self.options.tolerance:
            s = 0.5 * (good.spin + bad.spin)
            assert good.q is not None
            point = self.measure(Point(s, good.track, family(s, good.q)))
            if self._clears(point, T):
                good = point
            else:
                bad = point
        return good

    def _edges(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """The admissible ends (to ``tolerance``, by bisection) of the grid's admissible runs
        where the objective falls toward the end: an optimum on a joint-margin or singularity
        limit, which the grid and Brent's method inside the run would miss."""
        return [
            self._limit(T, p, outside.spin) for p, outside in falling_ends(points, lambda p: p.spin)
        ]

    def _windows(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """Spins that clear between neighbouring grid points where one does not clear: the
        admissible window may be narrower than the grid. Searched only where the grid's
        objective there beats every grid point that clears: :data:`WINDOW_SUBDIVISIONS`
        sub-grid points, then Brent's method on the clearance (at most
        :data:`WINDOW_ITERATIONS` evaluations) around the clearest one; the points that clear
        are returned."""
        o = self.options
        ordered = sorted(
            (p for p in points if p.q is not None and math.isfinite(p.value)),
            key=lambda p: p.spin,
        )
        if len(ordered) < 2:
            return []
        clears = [self._clearance(p, T).distance >= o.clearance for p in ordered]
        best = min((p.value for p, c in zip(ordered, clears) if c), default=math.inf)
        out: list[Point] = []
        for (a, ca), (b, cb) in zip(zip(ordered, clears), zip(ordered[1:], clears[1:])):
            if (ca and cb) or b.spin - a.spin > 1.5 * o.grid_step or b.spin - a.spin <= o.tolerance:
                continue
            if not min(a.value, b.value) < best - TIE * abs(best):
                continue
            out.extend(self._window(T, a, b))
        return out

    def _window(self, T: pin.SE3, a: Point, b: Point) -> list[Point]:
        """The clearing postures found between grid points ``a`` and ``b`` (see
        :meth:`_windows`)."""
        o = self.options
        assert a.q is not None
        family = self.family(T, a.q, a.track)
        sub: list[Point] = [a]
        ref = a.q
        for k in range(1, WINDOW_SUBDIVISIONS):
            s = a.spin + (b.spin - a.spin) * k / WINDOW_SUBDIVISIONS
            p = self.measure(Point(s, a.track, family(s, ref)))
            ref = p.q if p.q is not None else ref
            sub.append(p)
        sub.append(b)

        def distance(p: Point) -> float:
            if p.q is None or not math.isfinite(p.value):
                return -math.inf
            return self._clearance(p, T).distance

        found = [p for p in sub[1:-1] if distance(p) >= o.clearance]
        if found:
            return found
        i = max(range(len(sub)), key=lambda k: distance(sub[k]))
        if not math.isfinite(distance(sub[i])):
            return []
        low, high = sub[max(i - 1, 0)].spin, sub[min(i + 1, len(sub) - 1)].spin
        start = sub[i]
        assert start.q is not None
        fam = self.family(T, start.q, start.track)
        seen: list[Point] = []

        def negative(s: float) -> float:
            p = self.measure(Point(float(s), start.track, fam(float(s), start.q)))  # type: ignore[arg-type]
            seen.append(p)
            d = distance(p)
            return -d if math.isfinite(d) else 1e300

        minimize_scalar(negative, bounds=(low, high), method="bounded",
                        options={"xatol": o.tolerance, "maxiter": WINDOW_ITERATIONS})  # fmt: skip
        return [p for p in seen if distance(p) >= o.clearance]

    def _limit(self, T: pin.SE3, inside: Point, spin_out: float) -> Point:
        """Bisection from an admissible posture toward an inadmissible spin: the last
        admissible posture (to ``tolerance``)."""
        assert inside.q is not None
        good, bad = inside, spin_out
        while abs(bad - good.spin) > self.options.tolerance:
            s = 0.5 * (good.spin + bad)
            assert good.q is not None
            point = self.measure(
                Point(s, good.track, self.family(T, good.q, good.track)(s, good.q))
            )
            if point.q is not None and math.isfinite(point.value):
                good = point
            else:
                bad = s
        return good

    def _best_admissible(
        self, T: pin.SE3, points: Sequence[Point], bounds: Window, blocked: list[Found]
    ) -> Found | None:
        """Grid points in order of objective (ties: the smallest move): the first that clears
        is refined around; the refined optimum is taken if it clears, else the clearance limit
        between the two."""
        step = self.options.grid_step
        self._flat = flat(points)  # a spin-invariant objective (the spindle on the last axis)
        for p in ranked(points):
            c = self._clearance(p, T)
            if c.distance < self.options.clearance:
                blocked.append((p, c))
                continue
            low, high = max(p.spin - step, bounds[0]), min(p.spin + step, bounds[1])
            fine = p if self._flat else self.refine(T, p, low, high)
            if fine is p or fine.q is None:
                return p, c
            if self._clears(fine, T):
                return fine, self._clearance(fine, T)
            edge = self._boundary(T, p, fine)  # the optimum lies on the clearance limit
            return edge, self._clearance(edge, T)
        return None
