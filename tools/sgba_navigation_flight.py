"""A stop-gap: fly the full SGBA (gebt.sgba.SGBANavigator) in nine-room arenas, in pure Python, until the
kernel flies the navigation task (docs/navigation.md). The drone model is SPEC 2's as gebt.reference flies
it (first-order speeds and yaw rate, blocked moves, its rays and collision check), with 0.02 m ranger noise
and the beacon's RSSI (gebt.tasks.navigation) from one noise stream per map; the metrics are
gebt.tasks.navigation.episode_metrics, plus the closest approach to the start while returning. Not the
future reference episode (no trees, no crash models, its own draw order): a check of the controller.

    python tools/sgba_navigation_flight.py 0 20     # held-out maps 0..19, about 1 s each
"""

from __future__ import annotations

import math
import sys

import numpy as np

from gebt import kernel as K
from gebt.reference import NoiseStream, check, ray
from gebt.sgba import SGBANavigator, SGBANavParams
from gebt.tasks import navigation as N


def fly(seed: int, duration: float = N.DURATION, dt: float = 0.05) -> dict:
    """One flight on held-out map `seed`, returning at half of `duration` (300 s of the task's 600)."""
    half = duration / 2
    m = N.nine_rooms(seed)
    noise = NoiseStream(K.stream_seed(m.noise_key, 0))
    x, y, psi = m.start
    u = v = r = 0.0
    ctl = SGBANavigator(SGBANavParams(half_time=half))
    xs, ys, collisions, contact = [], [], 0, False
    for k in range(int(round(duration / dt))):
        t = k * dt
        c, s = math.cos(psi), math.sin(psi)
        front, left, right = (min(ray(m, x, y, a, b), K.RANGE_MAX) for a, b in ((c, s), (-s, c), (s, -c)))
        nf, nl, nr = (min(K.RANGE_MAX, max(0.0, d + 0.02 * noise.normal())) for d in (front, left, right))
        rssi = N.beacon_rssi(m, x, y, noise)
        xs.append(x)
        ys.append(y)
        uc, vc, rc = ctl.step(nf, nl, nr, psi, x, y, rssi, t)
        u = min(1.0, max(-1.0, u + K.K_V * (uc - u) * dt))
        v = min(1.0, max(-1.0, v + K.K_V * (vc - v) * dt))
        r = min(3.0, max(-3.0, r + K.K_R * (rc - r) * dt))
        psi += r * dt
        psi = psi - 2 * math.pi if psi > math.pi else psi + 2 * math.pi if psi <= -math.pi else psi
        c, s = math.cos(psi), math.sin(psi)
        mx, my = (c * u - s * v) * dt, (s * u + c * v) * dt
        blocked, free = check(m, x + mx, y + my)
        if blocked:
            u = v = 0.0
            collisions += not contact
            contact = True
        else:
            x, y = x + mx, y + my
            contact = contact and free <= K.V_MAX * dt + K.CONTACT_RELEASE
    out = N.episode_metrics(xs, ys, m.start, m.rooms, dt, half)
    back = round(half / dt)
    out["closest_return"] = float(np.min(np.hypot(np.array(xs[back:]) - m.start[0], np.array(ys[back:]) - m.start[1])))
    out["collisions"] = collisions
    return out


def main(first: int, last: int) -> None:
    rows = []
    for seed in range(first, last):
        row = fly(seed)
        rows.append(row)
        print(seed, " ".join(f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
              flush=True)
    n = len(rows)
    mean = lambda key: sum(r[key] for r in rows) / n  # noqa: E731
    print(f"{n} maps: start found {sum(r['start_found'] for r in rows)}/{n}, within 2.5 m while returning "
          f"{sum(r['closest_return'] < 2.5 for r in rows)}/{n}, rooms visited {mean('rooms_visited'):.2f}, "
          f"X_max {mean('x_max'):.2f} m, Y_max {mean('y_max'):.2f} m, collisions {mean('collisions'):.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
