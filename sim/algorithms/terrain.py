"""What the switches have shown about the surface along the line: upper bounds at points, and the clearance floor they set.

An algorithm that keeps its sensor faces clear may only use what it has seen. Every switch read at rest
bounds the surface at the point under that beam: off means the surface is farther than the switching
distance (an upper bound on its height), on means nearer (a lower bound). Between two stations sensor 1
measured (up to MEASURED_GAP_MM apart) the surface is taken to be no higher than the line between them;
between other bounded points no higher than the higher of them (a bound next to a measured height may
hide a cliff's face); beyond the last point ahead, no higher than a 60 deg rise from it (the trust Table 1
puts in the ground ahead of its leading sensor, made explicit and bounded). An allowance covers the bracket's
width, the switches' noise and the curvature between samples.
"""

from __future__ import annotations

import bisect
import math

INTERP_GAP_MM = 2.5  # up to this spacing the bounds at two measured stations are joined by a line
# Between two stations sensor 1 measured, up to this far apart, the surface is taken as the line between
# them plus the curvature allowance: the stations were spaced (and split) so that the contour keeps
# within the chord tolerance of that line.
MEASURED_GAP_MM = 5.5
WINDOW_MM = 6.0
FACE_SLOPE = 3.0  # steeper than this between two knots (72 deg) is a face, not a curve
MAX_SAG_MM = 0.5
# Beyond the last point seen the surface may rise at up to 60 deg. A sensor at its switching distance
# above its beam's point then still clears its whole disc; a tool that steps towards unseen ground
# keeps to steps this allows (about 2 mm for sensor 1 at SR), so a 60 deg wall is met, never hit.
TRUST_SLOPE = math.tan(math.radians(60.0))


class Terrain:
    """Upper bounds on the surface height [mm] at points along the line (s from the contour start)."""

    def __init__(self, allowance_mm: float, measured_noise_mm: float = 0.0):
        self.allowance_mm = allowance_mm
        # A measured height is as good as the switch's reads: with a noisy switch the surface may lie up to
        # this much above it (3 sigma of a read), which a bound taken from it allows for.
        self.measured_noise_mm = measured_noise_mm
        self._xs: list[float] = []  # sorted keys
        self._u: dict[float, float] = {}  # key -> the lowest upper bound seen there
        self._measured: dict[float, float] = {}  # key -> a bracketed height (sensor 1's knots)
        self._cliffs: list[float] = []  # sorted: where the surface was found to drop out of reach
        self._shadows: list[tuple[float, float]] = []  # (cliff, the reach past it whose reads are ignored)

    @staticmethod
    def _key(x: float) -> float:
        return round(float(x), 4)

    def add_upper(self, x: float, u: float) -> None:
        k = self._key(x)
        if any(c < k < c + w - 1e-6 for c, w in self._shadows):
            return  # read with a disc over a cliff's high side: too high to be useful
        if k not in self._u:
            bisect.insort(self._xs, k)
            self._u[k] = u
        else:
            self._u[k] = min(self._u[k], u)

    def add_measured(self, x: float, h: float) -> None:
        self._measured[self._key(x)] = h

    def mark_cliff(self, x: float, shadow_mm: float) -> None:
        """The surface drops deeper than the discs let sensor 1 follow just before x. Beyond x it is
        taken to be no higher than what is seen farther on (the low side is trusted, like unseen ground
        ahead), so one face radius past the edge sensor 1 may come down and measure. The bounds read
        within shadow_mm past x were read with a disc still over the high side: too high to be useful."""
        c = self._key(x)
        bisect.insort(self._cliffs, c)
        self._shadows.append((c, shadow_mm))
        for k in [k for k in self._xs if c < k < c + shadow_mm - 1e-6]:
            self._xs.remove(k)
            del self._u[k]

    def measured_points(self) -> list[tuple[float, float]]:
        return sorted(self._measured.items())

    def upper_at(self, x: float) -> float | None:
        return self._u.get(self._key(x))

    def _sag(self, x: float, gap: float) -> float:
        """Curvature allowance: how far the surface may bulge above a chord of this length near x."""
        pts = [p for p in self.measured_points() if abs(p[0] - x) <= 8.0]
        worst = 0.0
        for (s0, h0), (s1, h1), (s2, h2) in zip(pts, pts[1:], pts[2:]):
            if s1 - s0 > 1e-3 and s2 - s1 > 1e-3:
                k0, k1 = (h1 - h0) / (s1 - s0), (h2 - h1) / (s2 - s1)
                if max(abs(k0), abs(k1)) > FACE_SLOPE:
                    continue  # across a face (a step, a cliff) curvature means nothing
                worst = max(worst, abs(2.0 * (k1 - k0) / (s2 - s0)))
        return min(worst * gap * gap / 8.0, MAX_SAG_MM)

    @staticmethod
    def _trust_rise(edge: float, x: float) -> float:
        """How much higher than at the frontier point `edge` the unseen surface at x may be."""
        return abs(x - edge) * TRUST_SLOPE

    def upper(self, x: float) -> float:
        """The highest the surface may be at x by what has been seen (-inf where nothing has been)."""
        xs = self._xs
        j = bisect.bisect_right(self._cliffs, x)
        if j > 0:  # past a cliff: only what lies past it counts
            c = self._cliffs[j - 1]
            xs = xs[bisect.bisect_right(xs, c):]
        if not xs:
            return -math.inf
        i = bisect.bisect_left(xs, x)
        right = xs[i] if i < len(xs) else None
        left = xs[i - 1] if i > 0 else None
        if right is not None and abs(right - x) < 1e-9:
            return self._u[right] + self.allowance_mm
        if right is None:  # ahead of everything seen: up to a 60 deg rise from the last point
            return self._u[left] + self._trust_rise(left, x) + self.allowance_mm
        if left is None:  # behind the line's first station: no higher than the first point (the line is
            return self._u[right] + self.allowance_mm  # started at or off the part's edge, from above)
        best = self._between_measured(x)
        gap = right - left
        ul, ur = self._u[left], self._u[right]
        if gap <= INTERP_GAP_MM and left in self._measured and right in self._measured:
            t = (x - left) / gap
            return min(best, ul + t * (ur - ul) + self.allowance_mm + self._sag(x, gap))
        # Far apart: no higher than the higher of the lowest bounds found within a window on each side.
        lo_i = bisect.bisect_left(xs, x - WINDOW_MM)
        hi_i = bisect.bisect_right(xs, x + WINDOW_MM)
        lmin = min((self._u[k] for k in xs[lo_i:i]), default=ul)
        rmin = min((self._u[k] for k in xs[i:hi_i]), default=ur)
        return min(best, max(lmin, rmin) + self.allowance_mm + self._sag(x, gap))

    def _between_measured(self, x: float) -> float:
        """The line between the measured heights on either side of x, where they are close (a looser
        bound read between them, e.g. by sensor 2 from higher up, does not spoil it); inf otherwise."""
        pts = self.measured_points()
        i = bisect.bisect_left(pts, (x, -math.inf))
        if i == 0 or i >= len(pts):
            return math.inf
        (s0, h0), (s1, h1) = pts[i - 1], pts[i]
        gap = s1 - s0
        if gap > MEASURED_GAP_MM or gap <= 0.0:
            return math.inf
        return h0 + (x - s0) / gap * (h1 - h0) + self.allowance_mm + self.measured_noise_mm + self._sag(x, gap)

    def max_upper(self, a: float, b: float, step_mm: float = 0.5) -> float:
        """The highest the surface may be anywhere on [a, b]."""
        if b < a:
            a, b = b, a
        xs = self._xs
        probes = [a, b] + xs[bisect.bisect_left(xs, a):bisect.bisect_right(xs, b)]
        n = int((b - a) / step_mm)
        probes += [a + step_mm * (k + 1) for k in range(n)]
        return max(self.upper(x) for x in probes)
