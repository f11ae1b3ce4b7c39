"""A pure-Python reference of one episode of any task, written from SPEC 2 and 3 on top of `gebt.trees.tick`,
independent of the kernel's compiled leaf programs and packed arrays. Slow (about ten thousand ticks a
second); the tests check the kernel against it tick by tick.

Its code is independent of the kernel's, not its numbers: the drone's constants come from gebt.sim.drone, the
collision and crash constants from gebt.sim.kernel, as both must fly the same drone.

It draws the same noise as the kernel: the same splitmix64 stream from the same seed, the same ziggurat.
The controller is a tree (ticked by `gebt.trees.tick`) or an `SGBAReference` (gebt.sgba's pure-Python
wall-follower, fed the same noisy ranges and the true heading as the kernel's CTRL_SGBA).

The crash models (block, stop, hold, predict) and the sensor period are written from docs/simulator.md, as
the kernel's are: crash time at the first touch or true range below the threshold; stop ends the flight there;
hold applies no motion on a tick whose smallest reading seen is at most the threshold; predict none on a tick
whose move, continued for a second at the new velocity, would bring the body within its radius of an obstacle.

What is the task's (its sensors from the readings, its fitness a tick and at the end, its metrics) is flown
from the task's own pure-Python twin, `Task.reference` (a gebt.tasks.task.TaskReference, in the task's module
beside its kernel hooks: wall-following's Eq. 1, navigation's Eq. 2, beacon and direction sensors); this
module asks no task's name. A beacon task's controller may also be an `SGBANavigator` (the full SGBA, fed the
noisy ranges, the true pose and the twin's RSSI sample).

The perturbations (gebt.sim.perturb) are written from docs/simulator.md#perturbations: the episode's values and
its dropout coins and drift steps come from a second NoiseStream, seeded as the kernel seeds it.
"""

from __future__ import annotations

import math

from . import kernel
from .drone import R_MAX, V_MAX
from .perturb import draw as draw_perturbation
from .perturb import resolve as resolve_perturbation
from ..sgba import SGBANavigator, SGBAReference
from ..tasks import get_task
from ..trees import Command, Node, tick
from ..world import BODY_RADIUS, DEFAULT_CRASH, DEFAULT_TASK, Map

_M64 = (1 << 64) - 1


class NoiseStream:
    """splitmix64 counter stream and ziggurat normals, on Python integers."""

    def __init__(self, seed: int):
        self.state = seed & _M64

    def next(self) -> int:
        self.state = (self.state + kernel._GOLDEN) & _M64
        z = self.state
        z = ((z ^ (z >> 30)) * kernel._MIX1) & _M64
        z = ((z ^ (z >> 27)) * kernel._MIX2) & _M64
        return z ^ (z >> 31)

    def uniform(self) -> tuple[float, int]:
        z = self.next()
        return (float(z >> 11) + 0.5) * kernel.INV53, z & (kernel.ZIG_N - 1)

    def normal(self) -> float:
        """The ziggurat of Marsaglia & Tsang in Doornik's layout, with the kernel's tables."""
        X, RATIO = kernel.ZIG_X.tolist(), kernel.ZIG_RATIO.tolist()
        while True:
            w, i = self.uniform()
            u = 2.0 * w - 1.0
            if abs(u) < RATIO[i]:
                return u * X[i]
            if i == 0:  # the tail beyond R
                while True:
                    xt = math.log(self.uniform()[0]) / kernel.ZIG_R
                    y = math.log(self.uniform()[0])
                    if -2.0 * y >= xt * xt:
                        return (xt - kernel.ZIG_R) if u < 0.0 else (kernel.ZIG_R - xt)
            x = u * X[i]
            f0 = math.exp(-0.5 * (X[i] * X[i] - x * x))
            f1 = math.exp(-0.5 * (X[i + 1] * X[i + 1] - x * x))
            if f1 + self.uniform()[0] * (f0 - f1) < 1.0:
                return x


def ray(m: Map, px: float, py: float, dx: float, dy: float) -> float:
    """Distance along the unit direction (dx, dy) to the nearest wall or circle (inf when none)."""
    best = math.inf
    for x0, y0, x1, y1 in m.segments.tolist():
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        if den == 0.0:
            continue
        wx, wy = x0 - px, y0 - py
        ns = wx * dy - wy * dx  # ns / den is where along the segment the line crosses it
        if not (0.0 <= ns <= den if den > 0.0 else den <= ns <= 0.0):
            continue
        t = (wx * ey - wy * ex) / den
        if t > 0.0:
            best = min(best, t)
    for cx, cy, r in m.circles.tolist():
        wx, wy = px - cx, py - cy
        b = wx * dx + wy * dy
        disc = b * b - (wx * wx + wy * wy - r * r)
        if disc < 0.0:
            continue
        for t in (-b - math.sqrt(disc), -b + math.sqrt(disc)):
            if t > 0.0:
                best = min(best, t)
    return best


def check(m: Map, px: float, py: float) -> tuple[bool, float]:
    """(blocked, free): blocked when the body centre would be closer than the body radius to anything;
    free = clearance - body radius (computed in the kernel's order, so thresholds on it agree exactly)."""
    blocked, d2min = False, math.inf
    for x0, y0, x1, y1 in m.segments.tolist():
        ex, ey = x1 - x0, y1 - y0
        wx, wy = px - x0, py - y0
        s = min(1.0, max(0.0, (wx * ex + wy * ey) * (1.0 / (ex * ex + ey * ey))))
        qx, qy = wx - s * ex, wy - s * ey
        q2 = qx * qx + qy * qy
        blocked = blocked or q2 < BODY_RADIUS * BODY_RADIUS
        d2min = min(d2min, q2)
    free = math.sqrt(d2min)
    for cx, cy, r in m.circles.tolist():
        wx, wy = px - cx, py - cy
        w2 = wx * wx + wy * wy
        blocked = blocked or w2 < (r + BODY_RADIUS) * (r + BODY_RADIUS)
        free = min(free, math.sqrt(w2) - r)
    return blocked, free - BODY_RADIUS


def segment_distance2(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Squared distance from (px, py) to the segment (x0, y0)-(x1, y1) (a point when they coincide)."""
    ex, ey = x1 - x0, y1 - y0
    e2 = ex * ex + ey * ey
    wx, wy = px - x0, py - y0
    s = min(1.0, max(0.0, (wx * ex + wy * ey) * (1.0 / e2 if e2 > 0.0 else 0.0)))
    qx, qy = wx - s * ex, wy - s * ey
    return qx * qx + qy * qy


def sweep_blocked(m: Map, ax: float, ay: float, bx: float, by: float) -> bool:
    """True when the body swept along the line (ax, ay)-(bx, by) comes closer than its radius to a segment or
    circle: the line crosses the segment, or one of the four end-to-segment distances is below the radius
    (where two segments do not cross, their distance is reached at an end of one of them)."""
    rr = BODY_RADIUS * BODY_RADIUS
    dx, dy = bx - ax, by - ay
    for x0, y0, x1, y1 in m.segments.tolist():
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        if den != 0.0:
            wx, wy = x0 - ax, y0 - ay
            if 0.0 <= (wx * ey - wy * ex) / den <= 1.0 and 0.0 <= (wx * dy - wy * dx) / den <= 1.0:
                return True
        if min(segment_distance2(ax, ay, x0, y0, x1, y1), segment_distance2(bx, by, x0, y0, x1, y1),
               segment_distance2(x0, y0, ax, ay, bx, by), segment_distance2(x0 + ex, y0 + ey, ax, ay, bx, by)) < rr:
            return True
    for cx, cy, r in m.circles.tolist():
        rb = r + BODY_RADIUS
        if segment_distance2(cx, cy, ax, ay, bx, by) < rb * rb:
            return True
    return False


def reference_episode(tree: Node | SGBAReference | SGBANavigator, m: Map, duration: float = 300.0,
                      dt: float = 0.05, sensor_noise: float = 0.02, noise_seed: int = 0, crash: str = DEFAULT_CRASH,
                      crash_threshold: float = 0.1, sensor_period: float = 0.0,
                      task=DEFAULT_TASK, perturb=None, sensors=None) -> tuple[dict, list]:
    """(metrics, rows): fitness, collisions, band time, distance, lap time, final pose, crash time (and the
    task's metrics, `Task.metrics`); one row per tick flown in kernel.TRAJ_COLUMNS order, then the task's
    recorded columns (under crash="stop" the rows end at the crash tick). `tree` is a tree, or a fresh
    SGBAReference (SGBANavigator for a beacon task, its half_time the episode's): then each row ends with its
    state after the tick's control step (the kernel's last column). `sensor_period` in s (0: a reading every
    tick). `perturb`: as `simulate` takes it; the noisy columns are then what the controller saw, the command
    columns what it chose. `task`: a Task or a task's name (GebtError for a task without a Python twin,
    `Task.reference`); `sensors`: the task's sensor set flown (None: its default); the tree reads its first
    sensors."""
    task = get_task(task)
    sensors = task.sensor_set(sensors)
    sgba = isinstance(tree, (SGBAReference, SGBANavigator))
    n_ticks = int(round(duration / dt))
    twin = task.reference(m, sensors, dt, n_ticks)
    yaw_step = 0.0
    clip = lambda v, lo, hi: lo if v < lo else hi if v > hi else v  # noqa: E731
    cap = lambda d: min(d, kernel.RANGE_MAX)  # noqa: E731
    noise = NoiseStream(kernel.stream_seed(m.noise_key, noise_seed))
    pert = resolve_perturbation(perturb)
    pert.array(dt)  # the same refusals as the kernel's callers
    extra = NoiseStream(kernel.perturb_seed(noise.state))
    (cmd_lat, sense_lat, bias, scale_error, dropout, yaw_gain, speed_gain, k_v, k_r,
     drift) = draw_perturbation(pert, lambda: extra.uniform()[0])
    cmd_lat, sense_lat = int(cmd_lat), int(sense_lat)
    draw_dropout, draw_drift = pert["ranger_dropout"][1] > 0.0, pert["position_drift"][1] > 0.0
    seen: list[tuple] = []  # every tick's readings, for the sensing latency
    chosen: list[tuple] = []  # every tick's command, for the command latency
    x, y, psi = m.start
    sx, sy = x, y
    u = v = r = 0.0
    weight = dt / kernel.FITNESS_DT
    fitness = theta = band = distance = 0.0
    turn_sign, collisions, contact, away, lap = 0, 0, False, False, None
    crash_time = None
    period = max(1, round(sensor_period / dt))
    command = Command(0.0, 0.0)
    rows = []
    for k in range(n_ticks):
        t = k * dt
        c, s = math.cos(psi), math.sin(psi)
        front, back = cap(ray(m, x, y, c, s)), cap(ray(m, x, y, -c, -s))
        left, right = cap(ray(m, x, y, -s, c)), cap(ray(m, x, y, s, -c))
        v_tot = 10.0 * math.sqrt(u * u + v * v)
        fitness = twin.fitness(fitness, k, weight, front, left, right, x, y, v_tot, theta)  # on true distances
        if 0.2 < left < 0.6:
            band += dt
        d2 = (x - sx) ** 2 + (y - sy) ** 2
        if d2 > 1.0:
            away = True
        elif away and d2 < 0.3 * 0.3 and lap is None:
            lap = t
        near = crash_time is None and min(front, left, right, back) < crash_threshold
        if near:
            crash_time = t
        if k % period == 0:  # a new reading; in between the last one is held
            measured = [d * (1.0 + scale_error) + bias for d in (front, left, right, back)]
            if sensor_noise > 0.0:
                g = [noise.normal() for _ in range(4)]
                nf, nl, nr, nb = (clip(d + sensor_noise * gi, 0.0, 4.0) for d, gi in zip(measured, g))
            else:
                nf, nl, nr, nb = (clip(d, 0.0, 4.0) for d in measured)
            if draw_dropout:  # four coins on every fresh reading
                coins = [extra.uniform()[0] for _ in range(4)]
                nf, nl, nr, nb = (4.0 if w < dropout else d for w, d in zip(coins, (nf, nl, nr, nb)))
        seen.append((nf, nl, nr, nb))
        sf, sl, sr, sb = seen[k - sense_lat] if k >= sense_lat else seen[0]
        readings, recorded = twin.sense(k, sf, sl, sr, x, y, psi, yaw_step, noise)
        if isinstance(tree, SGBANavigator):
            uc, vc, rc = tree.step(sf, sl, sr, psi, x, y, twin.rssi, t)
        elif sgba:
            uc, vc, rc = tree.command(sf, sl, sr, psi, t)
        else:
            command = tick(tree, readings, command)
            uc, vc, rc = command.speed, 0.0, command.yaw
        chosen.append((uc, vc, rc))
        ua, va, ra = chosen[k - cmd_lat] if k >= cmd_lat else (0.0, 0.0, 0.0)
        ua, va, ra = ua * speed_gain, va * speed_gain, ra * yaw_gain
        gx, gy = (extra.normal(), extra.normal()) if draw_drift else (0.0, 0.0)  # every tick
        row = [t, x, y, psi, u, v, r, front, left, right, back, sf, sl, sr, sb, uc, vc, rc]
        tail = [*recorded, *([tree.state] if sgba else [])]
        if (crash == "stop" and near) or (crash == "hold" and min(sf, sl, sr, sb) <= crash_threshold):
            u = v = r = yaw_step = 0.0  # stop: frozen for good; hold: position and heading stay this tick
            rows.append(row + [fitness, 0] + tail)
            if crash == "stop":
                break
            continue
        psi_before, theta_before, sign_before = psi, theta, turn_sign
        u = clip(u + k_v * (ua - u) * dt, -V_MAX, V_MAX)
        v = clip(v + k_v * (va - v) * dt, -V_MAX, V_MAX)
        r = clip(r + k_r * (ra - r) * dt, -R_MAX, R_MAX)
        if r != 0.0:
            sign = 1 if r > 0.0 else -1
            if sign != turn_sign and turn_sign != 0:
                theta = 0.0
            theta += abs(r) * dt
            turn_sign = sign
        yaw_step = r * dt
        psi += yaw_step
        if psi > math.pi:
            psi -= 2.0 * math.pi
        elif psi <= -math.pi:
            psi += 2.0 * math.pi
        c, s = math.cos(psi), math.sin(psi)
        vx, vy = c * u - s * v, s * u + c * v
        reach = dt + kernel.PREDICT_HORIZON
        if crash == "predict" and sweep_blocked(m, x, y, x + vx * reach, y + vy * reach):
            u = v = r = yaw_step = 0.0  # this tick's new state is not applied: pose and theta stay
            psi, theta, turn_sign = psi_before, theta_before, sign_before
            rows.append(row + [fitness, 0] + tail)
            continue
        mx, my = vx * dt, vy * dt
        if draw_drift:
            mx, my = mx + drift * math.sqrt(dt) * gx, my + drift * math.sqrt(dt) * gy
        bump = 0
        blocked, free = check(m, x + mx, y + my)
        if blocked:
            u = v = 0.0
            if not contact:
                collisions += 1
                bump = 1
            contact = True
            if crash_time is None:
                crash_time = t
            if crash == "stop":  # frozen at the pose and heading the blocked move came from
                r, psi = 0.0, psi_before
                rows.append(row + [fitness, bump] + tail)
                break
        else:
            x, y = x + mx, y + my
            distance += math.sqrt(mx * mx + my * my)
            if free > V_MAX * dt + kernel.CONTACT_RELEASE:  # see kernel.contact_release
                contact = False
        rows.append(row + [fitness, bump] + tail)
    end, extra = twin.finish()
    fitness += end
    metrics = {"fitness": fitness, "collisions": collisions, "band_time": band, "distance": distance,
               "lap_time": lap, "final_pose": [x, y, psi], "crash_time": crash_time, **extra}
    return metrics, rows
