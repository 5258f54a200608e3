"""An independent restatement of Nav2's controller server with Regulated Pure
Pursuit, for the tests: FeasiblePathHandler, SimpleGoalChecker and
RegulatedPurePursuitController (no costmap), in plain Python from
navigation2 a3a97043ee93, apart from wmrtrack's own code (it imports none
of it), with the paths and the ideal unicycle the tests drive it on."""

from __future__ import annotations

import itertools
import math

import numpy as np


class Nav2Restatement:
    """Nav2's controller server with FeasiblePathHandler, SimpleGoalChecker and
    RegulatedPurePursuitController (no costmap), restated in plain Python from
    navigation2 a3a97043ee93.  The global plan is a list of (x, y, yaw),
    pruned in place as the path handler does."""

    def __init__(self, path, rule="arc", dynamic_window=False, scaled_lookahead=False, dt=0.05):
        self.plan = [tuple(map(float, q)) for q in path]
        self.rule, self.dynamic_window, self.scaled, self.dt = rule, dynamic_window, scaled_lookahead, dt
        self.check_xy = True
        self.last = (0.0, 0.0)

    @staticmethod
    def normalize(a):  # angles::normalize_angle
        r = math.fmod(a + math.pi, 2.0 * math.pi)
        return r + math.pi if r <= 0.0 else r - math.pi

    @staticmethod
    def length(poses):
        return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(poses))

    @staticmethod
    def first_after(poses, start, d):
        acc = 0.0
        for m in range(start, len(poses) - 1):
            acc += math.hypot(poses[m + 1][0] - poses[m][0], poses[m + 1][1] - poses[m][1])
            if acc > d:
                return m + 1
        return len(poses)

    def local_plan(self, x, y):
        poses = self.plan
        upper = self.first_after(poses, 0, 1.5)
        dists = [math.hypot(x - q[0], y - q[1]) for q in poses[:upper]]
        nearest = max(m for m, d in enumerate(dists) if d == min(dists))
        if len(poses) > 1 and nearest == len(poses) - 1:
            nearest -= 1
        end = self.first_after(poses, nearest, 2.0)
        self.plan = poses[nearest:]
        return poses[nearest:end]

    def xy_reached(self, x, y, local):
        if self.length(local) > 1.0:
            return False
        if self.check_xy:
            gx, gy, _ = self.plan[-1]
            if (x - gx) ** 2 + (y - gy) ** 2 > 0.25**2:
                return False
            self.check_xy = False
        return True

    def carrot(self, dist, base):
        if self.rule == "arc":
            acc = 0.0
            for a, b in itertools.pairwise(base):
                d = math.hypot(b[0] - a[0], b[1] - a[1])
                if acc + d >= dist:
                    t = (dist - acc) / d
                    return a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
                acc += d
            return base[-1][:2]
        for m, b in enumerate(base):
            if math.hypot(b[0], b[1]) >= dist:
                if m == 0:
                    return b[:2]
                a = base[m - 1]  # solve |a + t (b - a)| = dist for the root in [0, 1]
                dx, dy = b[0] - a[0], b[1] - a[1]
                qa, qb, qc = dx * dx + dy * dy, 2 * (a[0] * dx + a[1] * dy), a[0] ** 2 + a[1] ** 2 - dist**2
                t = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
                return a[0] + t * dx, a[1] + t * dy
        return base[-1][:2]

    def rotate(self, angle, w):
        sign = 1.0 if angle > 0 else -1.0
        cmd = min(max(sign * 1.8, w - 3.2 * self.dt), w + 3.2 * self.dt)
        stop = math.sqrt(2 * 3.2 * abs(angle))
        return 0.0, (sign * stop if abs(cmd) > stop else cmd)

    def window(self, v_reg, kappa):
        def one(cur, hi, lo, acc, dec):
            if cur > 1e-3:
                a, b = cur + acc * self.dt, cur + dec * self.dt
            elif cur < -1e-3:
                a, b = cur - dec * self.dt, cur - acc * self.dt
            else:
                a, b = cur + acc * self.dt, cur - acc * self.dt
            return min(a, hi), max(b, lo)

        vh, vl = one(self.last[0], 0.5, -0.5, 2.5, -2.5)
        wh, wl = one(self.last[1], 2.5, -2.5, 3.2, -3.2)
        vl, vh = max(vl, min(0.0, v_reg)), min(vh, max(0.0, v_reg))
        if vl > vh:
            vh, vl = (vl, vl) if vl > max(0.0, v_reg) else (vh, vh)
        if abs(kappa) < 1e-3:
            return vh, (0.0 if wl <= 0.0 <= wh else (wl if abs(wl) <= abs(wh) else wh))
        crossings = [(vl, kappa * vl), (vh, kappa * vh), (wl / kappa, wl), (wh / kappa, wh)]
        inside = [c for c in crossings if vl <= c[0] <= vh and wl <= c[1] <= wh]
        if inside:
            return max(inside, key=lambda c: c[0])
        best, best_d = None, math.inf
        for c in [(vl, wl), (vl, wh), (vh, wl), (vh, wh)]:
            d = abs(kappa * c[0] - c[1]) / math.sqrt(kappa * kappa + 1)
            if d < best_d or (abs(d - best_d) <= 1e-3 and c[0] > best[0]):
                best, best_d = c, d
        return best

    def command(self, pose, speed, local, xy):
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        base = [
            (c * (q[0] - x) + s * (q[1] - y), -s * (q[0] - x) + c * (q[1] - y), self.normalize(q[2] - th))
            for q in local
        ]
        dist = min(max(abs(speed[0]) * 1.5, 0.3), 0.9) if self.scaled else 0.6
        cx, cy = self.carrot(dist, base)
        d2 = cx * cx + cy * cy
        kappa = 2 * cy / d2 if d2 > 0.001 else 0.0
        if xy:
            return self.rotate(base[-1][2], speed[1])
        bearing = math.atan2(cy, cx)
        if abs(bearing) > 0.785:
            return self.rotate(bearing, speed[1])
        v = 0.5
        radius = abs(1 / kappa) if kappa else math.inf
        if radius < 0.9:
            v *= 1 - abs(radius - 0.9) / 0.9
        v = max(v, 0.25)
        if self.length(base) < 0.6:
            v = min(v, max(v * math.hypot(base[-1][0], base[-1][1]) / 0.6, 0.05))
        v = min(abs(v), 0.5)
        return self.window(v, kappa) if self.dynamic_window else (v, v * kappa)

    def cycle(self, pose, speed):
        """The command (v, w), or None once the goal is reached."""
        speed = tuple(a if abs(a) > 1e-4 else 0.0 for a in speed)
        local = self.local_plan(pose[0], pose[1])
        xy = self.xy_reached(pose[0], pose[1], local)
        if xy and abs(self.normalize(self.plan[-1][2] - pose[2])) <= 0.25:
            return None
        self.last = self.command(pose, speed, local, self.xy_reached(pose[0], pose[1], local))
        return self.last


def sine_points():
    """y = sin(0.5 x) + 0.5 x + 1 every 0.05 m of x from 0 to 15 (17.87 m)."""
    xs = np.arange(301) * 0.05
    return np.c_[xs, np.sin(0.5 * xs) + 0.5 * xs + 1.0]


def staircase_points():
    """The 0.05 m grid cells below the sine path at x = 0, 0.05, ..., 15 (floor of
    y / 0.05), joined 4-connected, each climb made before the step along x."""
    cells = [(i, math.floor(y / 0.05)) for i, y in enumerate(sine_points()[:, 1])]
    out = [cells[0]]
    for cx, cy in cells[1:]:
        while out[-1] != (cx, cy):
            lx, ly = out[-1]
            out.append((lx, ly + (1 if cy > ly else -1)) if ly != cy else (lx + 1, ly))
    return np.array(out, dtype=float) * 0.05


def cross_track(poses, points):
    """Distance of each pose (m, 2) to the polyline ``points`` [m]."""
    a, b = points[:-1], points[1:]
    d = b - a
    rel = poses[:, None, :] - a[None, :, :]
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    return np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1)).min(axis=1)


def rk4_step(x, y, th, v, w, dt):
    """One RK4 step of the unicycle (Eq 2) under the held (v, w)."""

    def f(q):
        return np.array([v * math.cos(q[2]), v * math.sin(q[2]), w])

    q = np.array([x, y, th])
    k1 = f(q)
    k2 = f(q + dt / 2 * k1)
    k3 = f(q + dt / 2 * k2)
    k4 = f(q + dt * k3)
    return q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def drive(step, path, dt=0.05, t_max=120.0, rk4=False):
    """An ideal unicycle from the first vertex, headed along the first segment, at
    rest, under the held command of ``step(x, y, th, v, w)`` (None: the goal).
    Returns (t_goal, poses at the control instants up to it, modes)."""
    x, y, th = path[0, 0], path[0, 1], path[0, 2]
    v = w = 0.0
    poses, modes = [], []
    for k in range(round(t_max / dt)):
        poses.append((x, y))
        res = step(x, y, th, v, w)
        if res is None:
            return k * dt, np.array(poses), modes
        mode, v, w = res
        modes.append(mode)
        if rk4:
            x, y, th = rk4_step(x, y, th, v, w, dt)
        else:
            x, y, th = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt
    raise AssertionError("the goal was not reached")


def path_poses(points):
    """(x, y, yaw) of each vertex: the direction of its outgoing segment, the
    last vertex the direction of the segment into it."""
    points = np.asarray(points, dtype=float)
    d = np.diff(points[:, :2], axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.c_[points[:, :2], np.append(yaw, yaw[-1])]


def drive_restatement(points, rk4=False, **options):
    """The restatement's closed loop on ``points`` (``drive``; ``rk4``: the
    unicycle by one RK4 step per period, else by Euler)."""
    path = path_poses(points)
    nav2 = Nav2Restatement(path, **options)

    def step(x, y, th, v, w):
        cmd = nav2.cycle((x, y, th), (v, w))
        return None if cmd is None else (-1, *cmd)

    return drive(step, path, rk4=rk4)


def rms(a):
    return float(np.sqrt(np.mean(a**2)))
