"""The track search of one target on a track cell. The closed form's reach gives every run of
track positions where the elbow keeps its margin (:meth:`SingularityModel.track_intervals`; a
target near the shoulder is reached from both sides of it); a grid of at most ``track_step`` over
each at the best spin, the admissible ends of the grid's admissible runs (joint margins, reach) by
bisection, Brent's method around the best track point that clears, the clearance limit by
bisection when the refined one does not clear, then the spin refined again there
(:data:`TRACK_ROUNDS` rounds). When the programmed track position admits no spin, the spin grids
at other track positions are searched, nearest first.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from .space import TIE, Found, Point, Window, falling_ends, ranked, track_of
from .spin import SpinSearch

__all__ = [
    "JOINT_ROUNDS",
    "JOINT_STARTS",
    "LIMIT_STARTS",
    "PATTERN_MOVES",
    "TRACK_ROUNDS",
    "TrackSearch",
]

TRACK_ROUNDS = 2  #: rounds of (track, then spin) on a track cell
JOINT_STARTS = 3  #: starts of the joint descent (a spin-dependent objective)
JOINT_ROUNDS = 6  #: its largest number of rounds of (spin, then track)
LIMIT_STARTS = 2  #: its starts on the clearance limit (the optimum in a narrow clear strip)
PATTERN_MOVES = 200  #: the largest number of moves of the compass search after it
_DIRECTIONS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
_KNIGHT = ((1, 2), (1, -2), (-1, 2), (-1, -2), (2, 1), (2, -1), (-2, 1), (-2, -1))  # see _pattern


class TrackSearch(SpinSearch):
    """The track search (and the spin search at other track positions) on a track cell."""

    def _other_tracks(
        self, T: pin.SE3, q_start: np.ndarray, bounds: Window, blocked: list[Found]
    ) -> Found | None:
        """The programmed track position admits no spin: the spin grids at other track
        positions (``track_step`` apart, nearest first), the first that admits one."""
        assert self.track_coordinate is not None
        for e in self._track_grid(float(q_start[self.track_coordinate]), None)[1:]:
            found = self._best_admissible(T, self.grid(T, q_start, e, bounds), bounds, blocked)
            if found is not None:
                return found
        return None

    def _track_grid(self, e0: float, runs: Sequence[Window] | None) -> list[float]:
        """Track positions at most ``track_step`` apart over each of ``runs`` (its ends
        included; default: the limits), within ``track_range`` of ``e0``; ``e0`` first, then
        outward."""
        o, k = self.options, self.track_coordinate
        assert k is not None
        lo = max(float(self.robot.lower[k]), e0 - o.track_range)
        hi = min(float(self.robot.upper[k]), e0 + o.track_range)
        values = {e0}
        for a, b in [(lo, hi)] if runs is None else runs:
            a, b = max(lo, a), min(hi, b)
            if b < a:
                continue
            n = max(1, int(math.ceil((b - a) / o.track_step - 1e-9)))
            values |= {float(v) for v in np.linspace(a, b, n + 1)}
        return sorted(values, key=lambda e: (abs(e - e0), e))

    def _search_track(self, T: pin.SE3, found: Found, bounds: Window, e0: float) -> Found:
        """Rounds of: the track over every run of it where the elbow keeps its margin (the
        closed form's reach, :meth:`SingularityModel.track_intervals`) at the spin found -- a
        grid, the admissible ends of its admissible runs (joint margins, reach), then Brent's
        method around the best grid point that clears, or the clearance limit when the refined
        optimum does not clear --, then the spin refined at that track."""
        o = self.options
        k = self.track_coordinate
        assert k is not None
        for _ in range(TRACK_ROUNDS):
            p, _c = found
            assert p.q is not None and p.track is not None
            span = 2.0 * o.track_range + abs(p.track - e0)
            runs = self.singular.track_intervals(p.q, T, k, o.singularity_margin, span)
            tracks = self._track_grid(e0, runs)
            points = self._track_points(T, p, tracks)
            points += self._track_edges(T, points)
            best = found
            ordered = sorted({track_of(q) for q in points})
            for cand in ranked(points):
                if cand.value >= best[0].value:
                    break
                if not self._clears(cand, T):
                    continue
                best = (cand, self._clearance(cand, T))
                i = ordered.index(track_of(cand))
                low, high = ordered[max(i - 1, 0)], ordered[min(i + 1, len(ordered) - 1)]
                fine = self._refine_track(T, cand, low, high)
                if fine is not cand:
                    if not self._clears(fine, T):  # the optimum lies on the clearance limit
                        fine = self._track_boundary(T, cand, fine)
                    if fine is not cand and fine.value < cand.value:
                        best = (fine, self._clearance(fine, T))
                break
            p = best[0]
            low, high = max(p.spin - o.grid_step, bounds[0]), min(p.spin + o.grid_step, bounds[1])
            fine = p if self._flat else self.refine(T, p, low, high)
            if fine is not p and self._clears(fine, T):
                best = (fine, self._clearance(fine, T))
            if best[0] is found[0]:
                break
            found = best
        return found

    def _at_track(self, T: pin.SE3, ref: Point, e: float) -> Point:
        """The posture at ``ref``'s spin and track ``e``, continued from ``ref``'s."""
        assert ref.q is not None
        return self.measure(Point(ref.spin, e, self.family(T, ref.q, e)(ref.spin, ref.q)))

    def _track_edges(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """The admissible ends (to ``tolerance``, by bisection) of the track grid's admissible
        runs where the objective falls toward the end: an optimum on a joint-margin limit or
        the reach, which the grid and Brent's method inside the run would miss."""
        out = []
        for p, beyond in falling_ends(points, track_of):
            inside, outside = p, track_of(beyond)
            while abs(outside - track_of(inside)) > self.options.tolerance:
                e = 0.5 * (track_of(inside) + outside)
                point = self._at_track(T, inside, e)
                if point.q is not None and math.isfinite(point.value):
                    inside = point
                else:
                    outside = e
            if inside is not p:
                out.append(inside)
        return out

    def _track_boundary(self, T: pin.SE3, inside: Point, outside: Point) -> Point:
        """Bisection over the track between an admissible posture and a better one that does
        not clear: the admissible posture nearest the clearance limit (to ``tolerance``)."""
        good, bad = inside, outside
        while abs(track_of(bad) - track_of(good)) > self.options.tolerance:
            point = self._at_track(T, good, 0.5 * (track_of(good) + track_of(bad)))
            if self._clears(point, T):
                good = point
            else:
                bad = point
        return good

    def _track_points(self, T: pin.SE3, p: Point, tracks: Sequence[float]) -> list[Point]:
        """The postures at spin ``p.spin`` at every track position, continued outward from
        ``p``'s."""
        assert p.q is not None and p.track is not None
        out, e_p = [p], p.track
        for direction in (1, -1):
            ref = p.q
            ahead = [e for e in tracks if (e - e_p) * direction > 0]
            for e in sorted(ahead, key=lambda e: abs(e - e_p)):
                q = self.family(T, ref, e)(p.spin, ref)
                out.append(self.measure(Point(p.spin, e, q)))
                ref = q if q is not None else ref
        return out

    def _refine_track(self, T: pin.SE3, best: Point, low: float, high: float) -> Point:
        """Brent's method over the track in ``[low, high]`` at ``best``'s spin."""
        assert best.q is not None
        ref, spin = best.q, best.spin
        return self.brent(
            best, low, high, lambda e: Point(spin, e, self.family(T, ref, e)(spin, ref))
        )

    # --- track and spin together (an objective that depends on the spin) -------------------------
    def _joint_search(
        self, T: pin.SE3, q_start: np.ndarray, found: Found, bounds: Window, e0: float
    ) -> Found:
        """Track and spin together: the spin grid at every track grid position (a 2-D grid over
        the runs of ``found``'s reach), then coordinate descent from its best
        :data:`JOINT_STARTS` distinct starts that clear and from up to :data:`LIMIT_STARTS` on
        the clearance limit (:meth:`_limit_starts`), the compass search from each new basin it
        ends in, and the knight's moves as well from the best (:meth:`_pattern`); the best of
        those and ``found``."""
        o, k = self.options, self.track_coordinate
        p = found[0]
        assert k is not None and p.q is not None and p.track is not None
        span = 2.0 * o.track_range + abs(p.track - e0)
        runs = self.singular.track_intervals(p.q, T, k, o.singularity_margin, span)
        tracks = sorted(self._track_grid(e0, runs))
        points = [x for e in tracks for x in self.grid(T, q_start, e, bounds)]
        starts: list[Point] = []
        for cand in ranked(points):
            if len(starts) == JOINT_STARTS:
                break
            if any(_near(cand, s, o.grid_step, tracks) for s in starts):
                continue
            if self._clears(cand, T):
                starts.append(cand)
        starts += self._limit_starts(T, points, starts, tracks)
        lo = max(float(self.robot.lower[k]), e0 - o.track_range)
        hi = min(float(self.robot.upper[k]), e0 + o.track_range)
        best = found
        ends: list[Point] = []
        seen: dict[tuple[float, float, float, float], Point] = {}
        for start in starts:
            end = self._descend(T, (start, self._clearance(start, T)), bounds, tracks, (lo, hi))
            if not any(_close(end[0], x, 0.125 * o.grid_step, 0.125 * o.track_step) for x in ends):
                ends.append(end[0])  # a new basin: the pattern search from there
                end = self._pattern(T, end, bounds, (lo, hi), _DIRECTIONS, seen)
            if end[0].value < best[0].value - TIE * abs(best[0].value):
                best = end
        if best is not found:  # along a limit that runs obliquely: the knight's moves as well
            best = self._pattern(T, best, bounds, (lo, hi), _DIRECTIONS + _KNIGHT, seen)
        return best

    def _limit_starts(
        self, T: pin.SE3, points: Sequence[Point], starts: Sequence[Point], tracks: Sequence[float]
    ) -> list[Point]:
        """Starts on the clearance limit: a grid point that does not clear but beats every
        start, next to one that clears (the same spin at a neighbouring track position, or the
        same track at a neighbouring spin) -- an optimum on a clearance limit that runs across
        both, in a strip narrower than the grid. The pairs in order of the objective
        interpolated to the limit (linearly in the clearance); the limit between the best
        :data:`LIMIT_STARTS` distinct pairs by bisection, kept where it beats every start."""
        o = self.options
        top = min((s.value for s in starts), default=math.inf)
        good = [p for p in points if p.q is not None and math.isfinite(p.value)]
        by_track: dict[float, list[Point]] = {}
        for p in good:
            by_track.setdefault(track_of(p), []).append(p)
        pairs: list[tuple[float, Point, Point]] = []
        for a in good:
            if not a.value < top - TIE * abs(top) or self._clears(a, T):
                continue
            i = tracks.index(track_of(a))
            near = [p for j in (i - 1, i + 1) if 0 <= j < len(tracks)
                    for p in by_track.get(tracks[j], []) if p.spin == a.spin]  # fmt: skip
            near += [p for p in by_track[track_of(a)]
                     if 0 < abs(p.spin - a.spin) <= 1.5 * o.grid_step]  # fmt: skip
            ca = self._clearance(a, T).distance
            for b in near:
                if not self._clears(b, T):
                    continue
                cb = self._clearance(b, T).distance
                t = (cb - o.clearance) / (cb - ca)
                pairs.append((b.value + t * (a.value - b.value), a, b))
        out: list[Point] = []
        chosen: list[Point] = []
        for _est, a, b in sorted(pairs, key=lambda x: x[0]):
            if len(chosen) == LIMIT_STARTS:
                break
            if any(_near(a, c, o.grid_step, tracks) for c in chosen):
                continue
            chosen.append(a)
            if a.spin == b.spin:
                edge = self._track_boundary(T, b, a)
            else:
                edge = self._boundary(T, b, a)
            if edge is not b and edge.value < top - TIE * abs(top):
                out.append(edge)
        return out

    def _descend(
        self, T: pin.SE3, start: Found, bounds: Window, tracks: Sequence[float], span: Window
    ) -> Found:
        """Coordinate descent from ``start``: the spin (Brent's method within ``grid_step``,
        the clearance limit by bisection), then the track (within the neighbouring grid
        positions and ``span``, likewise), for at most :data:`JOINT_ROUNDS` rounds or until no
        gain."""
        o = self.options
        lo, hi = span
        cur = start
        for _ in range(JOINT_ROUNDS):
            before = cur[0].value
            p = cur[0]
            low, high = max(p.spin - o.grid_step, bounds[0]), min(p.spin + o.grid_step, bounds[1])
            cur = self._better(T, cur, self.refine(T, p, low, high), self._boundary)
            p = cur[0]
            e = track_of(p)
            below = [t for t in tracks if t < e - o.tolerance]
            above = [t for t in tracks if t > e + o.tolerance]
            low = max(below[-1] if below else e - o.track_step, lo)
            high = min(above[0] if above else e + o.track_step, hi)
            cur = self._better(T, cur, self._refine_track(T, p, low, high), self._track_boundary)
            if not cur[0].value < before - TIE * abs(before):
                break
        return cur

    def _pattern(
        self,
        T: pin.SE3,
        cur: Found,
        bounds: Window,
        span: Window,
        directions: Sequence[tuple[int, int]],
        seen: dict[tuple[float, float, float, float], Point],
    ) -> Found:
        """A compass search over (spin, track) in ``directions`` (steps in units of a quarter
        ``grid_step`` and ``track_step``, halved to ``tolerance``; the last successful
        direction tried first): it follows an optimum on a limit that runs across both (where
        the coordinate descent stops); at most :data:`PATTERN_MOVES` moves. The knight's moves
        of ``directions`` (:data:`_KNIGHT`, a limit at a shallower slope than the diagonals)
        only where one of the others is blocked (inadmissible, or better but not clearing).
        ``seen`` holds the postures evaluated, by (from, to)."""
        o = self.options
        ds, de = 0.25 * o.grid_step, 0.25 * o.track_step
        moves, last = 0, _DIRECTIONS[0]
        while (ds > o.tolerance or de > o.tolerance) and moves < PATTERN_MOVES:
            p = cur[0]
            assert p.q is not None
            moved = blocked = False
            for a, b in (last, *(d for d in directions if d != last)):
                if (a, b) in _KNIGHT and (a, b) != last and not blocked:
                    break  # no limit in the way: the compass is enough
                s, e = p.spin + a * ds, track_of(p) + b * de
                if not (bounds[0] <= s <= bounds[1] and span[0] <= e <= span[1]):
                    continue
                key = (p.spin, track_of(p), s, e)
                if key not in seen:
                    seen[key] = self.measure(Point(s, e, self.family(T, p.q, e)(s, p.q)))
                x = seen[key]
                if x.q is None or not math.isfinite(x.value):
                    blocked = True
                elif x.value < p.value - TIE * abs(p.value):
                    if self._clears(x, T):
                        cur, moved, last = (x, self._clearance(x, T)), True, (a, b)
                        moves += 1
                        break
                    blocked = True
            if not moved:
                ds, de = 0.5 * ds, 0.5 * de
        return cur

    def _better(
        self,
        T: pin.SE3,
        cur: Found,
        fine: Point,
        boundary: Callable[[pin.SE3, Point, Point], Point],
    ) -> Found:
        """``fine`` (a refinement of ``cur``'s point) if it is better and clears, else the
        clearance limit between them when that is better, else ``cur``."""
        p = cur[0]
        if fine is p or fine.q is None or not fine.value < p.value:
            return cur
        if not self._clears(fine, T):
            fine = boundary(T, p, fine)
            if fine is p or not fine.value < p.value:
                return cur
        return fine, self._clearance(fine, T)


def _close(a: Point, b: Point, spin: float, track: float) -> bool:
    """Whether two points lie within ``spin`` and ``track`` of each other."""
    return abs(a.spin - b.spin) <= spin and abs(track_of(a) - track_of(b)) <= track


def _near(a: Point, b: Point, step: float, tracks: Sequence[float]) -> bool:
    """Whether two points of the 2-D grid are neighbours (one basin): spins within ``step``
    (on the circle) and track positions adjacent in ``tracks`` or the same."""
    d = abs(a.spin - b.spin) % (2.0 * math.pi)
    if min(d, 2.0 * math.pi - d) > step * (1.0 + 1e-9):
        return False
    i, j = tracks.index(track_of(a)), tracks.index(track_of(b))
    return abs(i - j) <= 1
