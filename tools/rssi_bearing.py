"""The bearing each RSSI rule carries, measured on recorded navigation flights (issue 23, point 2).

Held-out navigation maps, the rules recomputed from the raw samples (docs/navigation.md, "Sensors").

    python tools/rssi_bearing.py                          # held-out maps 0..49, 600 s, the default crash model
    python tools/rssi_bearing.py --maps 20 --first 100    # maps 100..119
    python tools/rssi_bearing.py --crash block            # another crash model
    python tools/rssi_bearing.py --boot 0                 # no bootstrap intervals (faster)

Flies the full SGBA (`sgba`), SGBA's wall-follower alone (`gebt.controllers.SGBAController()`, as
tools/navigation_placement.py flies it) and the navigation `baseline` tree with `gebt.sim.simulation.fly`, and
recomputes, in numpy and from each flight's raw per-tick RSSI samples (the `rssi` column), independently of
the kernel:

- R_j, the mean of 1 s window j's 20 samples (ticks 20j .. 20j+19 at dt 0.05), summed in tick order as
  `gebt.tasks.navigation.RSSIDirection` sums them;
- the **first-difference rssi_direction** over m s (m = 1..8): when window j closes, from j >= 2m-1 on,
  D_j = (R_j + ... + R_(j-m+1)) - (R_(j-m) + ... + R_(j-2m+1)); +1 when D_j > 0 (rising: closer), -1 when
  < 0, unchanged when 0; 0 before its first such window; held between closes. The same rule on the
  noise-free RSSI along the path (`rssi_mean` of the true distance and walls: an upper bound);
- the **thesis's rssi_direction** (`DirectionSensors`: the second difference's flips, the 40 s forced 0
  after a wall_direction flip, which is taken from the recorded `wall_direction` column); the tool's
  reconstruction is checked against the recorded `rssi_direction` column, tick for tick;
- **rssi_level** over m s (m = 1..8): the mean of the last min(m, windows closed) R's (dBm), before the first
  close the running mean of the open window's samples.

The truth is the distance to the beacon (the start) per tick. "Sign right": at a window close where the
reading is nonzero, its sign agrees with the true change of distance over the same span (+1 = distance
falling): the mean true distance over the last m windows minus over the m before, the ticks D_j covers. The
future change: the true distance m s after the close minus at the close (what a controller acting on the
reading meets); "next 1 s", the same over the second the reading is held until the next close. Only the
ticks flown count (under `stop` a crash ends the flight); closes where the true change is exactly 0 (a drone
holding still: SGBA after its arrival) are left out. Intervals: 95 % bootstrap over episodes (resampled
within each controller). The recommended window is the one that reads the next second best (`recommend`).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

WINDOW = 20  # ticks a 1 s window holds at dt 0.05
DT = 0.05
HALF_TICK = 6000  # round(300 s / dt): returning from here on
FORCED_TICKS = 800  # round(40 s / dt)
WINDOWS = tuple(range(1, 9))  # m, s
LEVEL_THRESHOLDS = (-45.0, -50.0, -55.0)  # dBm
NEAR = (1.0, 2.5)  # m
SHIFTS = tuple(range(0, 13))  # the 1 s true changes a reading is matched against: ending s windows before
BANDS = {"< 2.5 m": (0.0, 2.5), "2.5-6 m": (2.5, 6.0), ">= 6 m": (6.0, math.inf)}  # distance at the close


# --- the rules, on one episode's arrays (numpy, no kernel) ----------------------------------------------------

def window_means(samples, window: int = WINDOW) -> np.ndarray:
    """R_j for every complete window of the samples: the samples of window j added in tick order, over
    their count (`RSSIDirection`'s R exactly)."""
    s = np.asarray(samples, dtype=np.float64)
    n = len(s) // window
    blocks = s[:n * window].reshape(n, window)
    total = np.zeros(n)
    for i in range(window):  # in tick order, as the reference adds them (numpy's sum would pair them)
        total = total + blocks[:, i]
    return total / window


def window_sums(r, m: int) -> np.ndarray:
    """S_j = R_j + R_(j-1) + ... + R_(j-m+1) (in that order) for j >= m-1; NaN before."""
    r = np.asarray(r, dtype=np.float64)
    out = np.full(len(r), np.nan)
    if len(r) >= m:
        total = r[m - 1:].copy()
        for i in range(1, m):
            total = total + r[m - 1 - i:len(r) - i]
        out[m - 1:] = total
    return out


def first_difference(r, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The first-difference rssi_direction over m windows, per window close: (reading, D). D_j is NaN before
    j = 2m-1; the reading is 0 until the first D_j != 0, then the sign of the last nonzero D (held when
    D_j = 0)."""
    s = window_sums(r, m)
    d = np.full(len(s), np.nan)
    if len(s) >= 2 * m:
        d[2 * m - 1:] = s[2 * m - 1:] - s[m - 1:len(s) - m]
    sign = np.sign(np.nan_to_num(d, nan=0.0))
    idx = np.where(sign != 0, np.arange(len(sign)), -1)
    last = np.maximum.accumulate(idx) if len(idx) else idx
    reading = np.where(last >= 0, sign[np.maximum(last, 0)], 0.0)
    return reading, d


def thesis_state(r, returning) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's RSSI_direction state per window close (`RSSIDirection`): D1_j = R_j - R_(j-1) from
    j = 1, DD_j = D1_j - D1_(j-1) from j = 2; from j = 3 it flips, exploring when DD turned from <= 0 to > 0,
    returning (the phase of the closing tick) from >= 0 to < 0; +1 at the start. Returns (state, flipped)."""
    r = np.asarray(r, dtype=np.float64)
    n = len(r)
    flip = np.zeros(n, bool)
    if n >= 4:
        d1 = r[1:] - r[:-1]  # D1_j for j >= 1 at [j - 1]
        dd = d1[1:] - d1[:-1]  # DD_j for j >= 2 at [j - 2]
        prev, cur = dd[:-1], dd[1:]  # DD_(j-1), DD_j for j >= 3
        ret = np.asarray(returning, bool)[3:]
        flip[3:] = np.where(ret, (prev >= 0.0) & (cur < 0.0), (prev <= 0.0) & (cur > 0.0))
    state = np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)
    return state, flip


def forced_zero(wall_direction, forced_ticks: int = FORCED_TICKS) -> np.ndarray:
    """Per tick: rssi_direction forced to 0 (the tick of a wall_direction flip and the forced_ticks - 1 after
    it; a new flip restarts the count), from the recorded wall_direction column."""
    w = np.asarray(wall_direction)
    n = len(w)
    flips = np.zeros(n, bool)
    flips[1:] = w[1:] != w[:-1]
    start = np.where(flips, np.arange(n), -10 * forced_ticks - 1)
    last = np.maximum.accumulate(start) if n else start
    return np.arange(n) < last + forced_ticks


def per_tick(close_values, n_ticks: int, window: int = WINDOW) -> np.ndarray:
    """A per-close reading held between closes, per tick (0 before the first close at tick window - 1)."""
    j = (np.arange(n_ticks) + 1) // window - 1
    v = np.asarray(close_values, dtype=np.float64)
    return np.where(j >= 0, v[np.clip(j, 0, max(len(v) - 1, 0))] if len(v) else 0.0, 0.0)


def thesis_reading_ticks(samples, wall_direction, half_tick: int = HALF_TICK, window: int = WINDOW) -> np.ndarray:
    """The thesis's rssi_direction reading per tick (`DirectionSensors`): the state held between closes,
    +1 before the first, 0 while forced."""
    n = len(samples)
    r = window_means(samples, window)
    close_ticks = window * np.arange(len(r)) + window - 1
    state, _ = thesis_state(r, close_ticks >= half_tick)
    held = per_tick(state, n, window)
    held[: window - 1] = 1.0
    return np.where(forced_zero(wall_direction), 0.0, held)


def rssi_level(samples, m: int, window: int = WINDOW) -> np.ndarray:
    """rssi_level over m windows, per tick: the mean of the last min(m, windows closed) R's (window j closes on
    tick window*j + window - 1); before the first close the running mean of the open window's samples."""
    s = np.asarray(samples, dtype=np.float64)
    n = len(s)
    r = window_means(s, window)
    closed = (np.arange(n) + 1) // window
    c = np.concatenate([[0.0], np.cumsum(r)])
    k = np.minimum(closed, m)
    out = (c[closed] - c[closed - k]) / np.maximum(k, 1)
    early = closed == 0
    out[early] = (np.cumsum(s) / np.arange(1, n + 1))[early]
    return out


def noise_free_rssi(x, y, segments, bx: float, by: float) -> np.ndarray:
    """The noise-free RSSI per tick (`navigation.rssi_mean` of the true distance and the walls the sight line
    from the beacon properly crosses, `navigation.walls_crossed`), vectorised over the ticks."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    walls = np.zeros(len(x))
    for x0, y0, x1, y1 in np.asarray(segments, dtype=np.float64).reshape(-1, 4):
        d1 = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
        d2 = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
        d3 = (x - bx) * (y0 - by) - (y - by) * (x0 - bx)
        d4 = (x - bx) * (y1 - by) - (y - by) * (x1 - bx)
        walls += (((d1 < 0.0) & (0.0 < d2)) | ((d2 < 0.0) & (0.0 < d1))) & \
                 (((d3 < 0.0) & (0.0 < d4)) | ((d4 < 0.0) & (0.0 < d3)))
    return -40.0 - 20.0 * np.log10(np.maximum(np.hypot(x - bx, y - by), 0.1)) - 3.0 * walls


def free_space_distance(level) -> np.ndarray:
    """The distance (m) at which free space (no walls) reads `level` dBm: 10^((-40 - level) / 20)."""
    return 10.0 ** ((-40.0 - np.asarray(level)) / 20.0)


# --- the truth -----------------------------------------------------------------------------------------------

TIE = 1e-9  # m: a true change smaller than this is no change


def true_change(dbar, m: int) -> np.ndarray:
    """Per window close j, the sign of the true change of distance over the ticks D_j covers (+1: falling,
    -1: rising, 0: none; NaN where undefined, before j = 2m-1): the mean distance over windows j-m+1..j minus
    over j-2m+1..j-m (`dbar`: each window's mean distance)."""
    s = window_sums(dbar, m)
    out = np.full(len(s), np.nan)
    if len(s) >= 2 * m:
        out[2 * m - 1:] = s[2 * m - 1:] - s[m - 1:len(s) - m]
    return np.where(np.isnan(out), np.nan, np.where(np.abs(out) < TIE * m, 0.0, -np.sign(out)))


def future_change(d_close, m: int) -> np.ndarray:
    """Per window close j, the sign of the true change of distance over the next m s (+1: falling; NaN where
    the flight ends first): the distance at close j+m minus at close j (`d_close`: the true distance on each
    closing tick), what a controller acting on the reading meets."""
    d_close = np.asarray(d_close, dtype=np.float64)
    out = np.full(len(d_close), np.nan)
    if len(d_close) > m:
        out[:-m] = d_close[m:] - d_close[:-m]
    return np.where(np.isnan(out), np.nan, np.where(np.abs(out) < TIE, 0.0, -np.sign(out)))


def shifted_change(dbar, shift: int) -> np.ndarray:
    """Per close j, the sign of the true 1 s change `shift` windows back: mean distance of window j-shift minus
    window j-shift-1 (+1 falling), a change centred shift + 1 s before the end of window j."""
    c = true_change(dbar, 1)  # at j: window j minus window j-1
    out = np.full(len(c), np.nan)
    out[shift:] = c[:len(c) - shift] if shift else c
    return out


def agreement(reading, truth) -> tuple[int, int]:
    """(closes where the reading's nonzero sign equals the truth's, closes with a nonzero reading and a
    nonzero truth)."""
    ok = (reading != 0) & np.isfinite(truth) & (truth != 0)
    return int(np.sum(reading[ok] == truth[ok])), int(ok.sum())


def joint(reading, truth) -> np.ndarray:
    """Counts of (reading in -1, 0, +1) x (truth in -1, +1) over closes with a defined nonzero truth."""
    ok = np.isfinite(truth) & (truth != 0)
    out = np.zeros((3, 2))
    np.add.at(out, (reading[ok].astype(int) + 1, (truth[ok] > 0).astype(int)), 1)
    return out


def mutual_information(counts) -> float:
    """The plug-in mutual information (bits) of a joint count table."""
    c = np.asarray(counts, dtype=np.float64)
    total = c.sum()
    if total == 0:
        return float("nan")
    p = c / total
    px, py = p.sum(1, keepdims=True), p.sum(0, keepdims=True)
    nz = p > 0
    return float(np.sum(p[nz] * np.log2(p[nz] / (px @ py)[nz])))


def rank(a) -> np.ndarray:
    """Ranks (0-based) with ties given their mean rank."""
    a = np.asarray(a)
    order = np.argsort(a, kind="stable")
    sorted_a = a[order]
    first = np.concatenate([[True], sorted_a[1:] != sorted_a[:-1]])
    group = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    ends = np.concatenate([starts[1:], [len(a)]])
    mean_rank = (starts + ends - 1) / 2.0
    out = np.empty(len(a))
    out[order] = mean_rank[group]
    return out


def spearman(a, b) -> float:
    ra, rb = rank(a), rank(b)
    return float(np.corrcoef(ra, rb)[0, 1])


# --- one episode's statistics ----------------------------------------------------------------------------------

def rules(samples, clean, wall_direction):
    """{(rule, m): per-close reading} for one episode: first difference m = 1..8 (noisy and noise-free), the
    thesis's reading (forced 0 kept) and state, noisy and noise-free (m = None)."""
    n = len(samples)
    r, r_clean = window_means(samples), window_means(clean)
    close_ticks = WINDOW * np.arange(len(r)) + WINDOW - 1
    out = {}
    for m in WINDOWS:
        out[("first difference", m)] = first_difference(r, m)[0]
        out[("first difference, noise-free", m)] = first_difference(r_clean, m)[0]
    forced = forced_zero(wall_direction)[close_ticks] if n else np.zeros(0, bool)
    for name, rr in (("thesis", r), ("thesis, noise-free", r_clean)):
        state, flips = thesis_state(rr, close_ticks >= HALF_TICK)
        out[(name + " state", None)] = state
        out[(name, None)] = np.where(forced, 0.0, state)
        out[(name + " flips", None)] = flips
    return out


def episode_stats(ep) -> dict:
    """The per-episode counts and per-tick arrays every table of `report` sums."""
    col = {c: i for i, c in enumerate(ep.columns)}
    traj = ep.trajectory
    x, y, samples = traj[:, col["x"]], traj[:, col["y"]], traj[:, col["rssi"]]
    wall = traj[:, col["wall_direction"]]
    bx, by = ep.map.start[:2]
    d = np.hypot(x - bx, y - by)
    clean = noise_free_rssi(x, y, ep.map.segments, bx, by)
    dbar = window_means(d)
    n_closes = len(dbar)
    read = rules(samples, clean, wall)
    out = {"ticks": len(d), "closes": n_closes, "crashed": ep.metrics.get("crash_time") is not None,
           "check": (int(np.sum(thesis_reading_ticks(samples, wall) == traj[:, col["rssi_direction"]])), len(d)),
           "residual": (float(np.sum(samples - clean)), float(np.sum((samples - clean) ** 2)), len(d))}
    truth_past = {m: true_change(dbar, m) for m in WINDOWS}
    close_ticks = WINDOW * np.arange(n_closes) + WINDOW - 1
    d_close = d[close_ticks]
    truth_fut = {m: future_change(d_close, m) for m in WINDOWS}
    ret_close = close_ticks >= HALF_TICK
    parts = {"exploring": ~ret_close, "returning": ret_close}
    parts.update({band: (d_close >= lo) & (d_close < hi) for band, (lo, hi) in BANDS.items()})
    shifted = {s: shifted_change(dbar, s) for s in SHIFTS}
    sign = {}
    for (rule, m), reading in read.items():
        if rule.endswith("flips"):
            continue
        spans = WINDOWS if m is None else (m,)  # the thesis's rule against every span
        for span in spans:
            valid = np.arange(n_closes) >= (2 * span - 1 if m is not None else 0)
            rd = np.where(valid, reading, 0.0)
            tp = np.where(valid, truth_past[span], np.nan)
            tf = np.where(valid, truth_fut[span], np.nan)
            sign[(rule, m, span)] = {
                "past": agreement(rd, tp), "future": agreement(rd, tf),
                "joint_past": joint(rd, tp), "joint_future": joint(rd, tf),
                "nonzero": (int(np.sum(rd[valid] != 0)), int(valid.sum())),
                "next_1s": agreement(rd, np.where(valid, truth_fut[1], np.nan)),
                "next_1s_by": {p: agreement(rd, np.where(valid & mask, truth_fut[1], np.nan))
                               for p, mask in parts.items()},
                "shift": [agreement(rd, np.where(valid, shifted[s], np.nan)) for s in SHIFTS]}
    out["sign"] = sign
    # the thesis's flips per window while approaching / leaving (the 1 s change: window j against j-1)
    c1 = true_change(dbar, 1)
    returning = WINDOW * np.arange(n_closes) + WINDOW - 1 >= HALF_TICK
    flips = {}
    for name in ("thesis", "thesis, noise-free"):
        f = read[(name + " flips", None)]
        eligible = np.arange(n_closes) >= 3
        for phase, mask in (("all", eligible), ("exploring", eligible & ~returning),
                            ("returning", eligible & returning)):
            for way, t in (("approaching", 1.0), ("leaving", -1.0)):
                sel = mask & (c1 == t)
                flips[(name, phase, way)] = (int(f[sel].sum()), int(sel.sum()))
    out["flips"] = flips
    out["level"] = {m: rssi_level(samples, m) for m in WINDOWS}
    out["distance"] = d
    return out


# --- the flights and the tables ----------------------------------------------------------------------------------

def controllers() -> dict:
    from gebt.controllers import SGBAController

    follower = SGBAController()
    follower.name = "SGBA wall-follower"
    return {"sgba": "sgba", "SGBA wall-follower": follower, "baseline": "baseline"}


def fly_all(maps, crash=None):
    """{controller name: [episode statistics per map]}, flying each controller on each held-out map."""
    from gebt.sim.simulation import fly

    model = {} if crash is None else {"crash": crash}
    out = {}
    for name, ctl in controllers().items():
        out[name] = [episode_stats(fly(ctl, seed, task="navigation", duration=600, **model)) for seed in maps]
    return out


def _boot_share(counts_by_group, boot: int, rng) -> tuple[float, float, float]:
    """The pooled share sum(right) / sum(n) and its 95 % bootstrap interval over episodes, resampled within
    each group (controller). counts_by_group: a list of (E_g, 2) arrays of per-episode (right, n)."""
    total = sum(c.sum(0) for c in counts_by_group)
    share = total[0] / total[1] if total[1] else float("nan")
    if not boot or not total[1]:
        return share, float("nan"), float("nan")
    acc = np.zeros((boot, 2))
    for c in counts_by_group:
        idx = rng.integers(0, len(c), size=(boot, len(c)))
        acc += c[idx].sum(1)
    s = acc[:, 0] / np.maximum(acc[:, 1], 1)
    return share, float(np.percentile(s, 2.5)), float(np.percentile(s, 97.5))


def pct(v, digits=1) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{100 * v:.{digits}f} %"


def ci(share, lo, hi) -> str:
    if not np.isfinite(lo):
        return pct(share)
    return f"{100 * share:.1f} ({100 * lo:.1f}-{100 * hi:.1f})"


def table(header, rows) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                      *("| " + " | ".join(r) + " |" for r in rows)])


def sign_summary(stats: dict, key, names, boot: int, seed: int = 0) -> dict:
    """Pooled figures of one (rule, m, span) over the controllers `names`."""
    rng = np.random.default_rng(seed)
    groups = [stats[n] for n in names]
    out = {}
    for part in ("past", "future", "next_1s"):
        c = [np.array([e["sign"][key][part] for e in g], dtype=np.float64) for g in groups]
        out[part] = _boot_share(c, boot, rng)
    for part in ("past", "future"):
        out["mi_" + part] = mutual_information(sum(e["sign"][key]["joint_" + part] for g in groups for e in g))
    nz = np.sum([e["sign"][key]["nonzero"] for g in groups for e in g], axis=0)
    out["nonzero"] = nz[0] / nz[1] if nz[1] else float("nan")
    out["next_1s_by"] = {}
    for p in ("exploring", "returning", *BANDS):
        c = np.sum([e["sign"][key]["next_1s_by"][p] for g in groups for e in g], axis=0)
        out["next_1s_by"][p] = (c[0] / c[1] if c[1] else float("nan"), int(c[1]))
    shift = np.sum([e["sign"][key]["shift"] for g in groups for e in g], axis=0)  # (len(SHIFTS), 2)
    agree = shift[:, 0] / np.maximum(shift[:, 1], 1)
    best = int(np.argmax(agree))
    out["lag"] = SHIFTS[best] + 1.0  # s before the close: the centre of the best-matching 1 s change
    out["best_agree"] = agree[best]
    return out


def recommend(fd: dict, fd_clean: dict) -> tuple[int, str]:
    """The first-difference window to use: the m with the best sign-right against the next 1 s (the second
    the reading is held until the next close: a horizon common to every m, so a longer window's lag of m s
    costs it there while its averaging helps), the smallest m within 1 point of it when several are (less lag
    for no loss)."""
    nxt = {m: fd[m]["next_1s"][0] for m in WINDOWS}
    best_m = max(nxt, key=nxt.get)
    m = min(k for k, v in nxt.items() if v >= nxt[best_m] - 0.01)
    fut = {k: fd[k]["future"][0] for k in WINDOWS}
    fut_best = max(fut, key=fut.get)
    lo, hi = fd[m]["next_1s"][1:]
    interval = "" if not np.isfinite(lo) else f" (95 % interval {100 * lo:.1f}-{100 * hi:.1f})"
    near = "the best" if m == best_m else f"within 1 point of the best (m = {best_m}: {100 * nxt[best_m]:.1f} %)"
    mi = {k: fd[k]["mi_future"] for k in WINDOWS}
    mi_best = max(mi, key=mi.get)
    why = (f"Its reading agrees with the sign of the next second's change of distance {100 * nxt[m]:.1f} % of the "
           f"time{interval}, {near}, against {100 * nxt[1]:.1f} % at m = 1 (too noisy: R's 0.45 dB of noise against a "
           f"change of about 20 v / (d ln 10) dB a second) and {100 * nxt[max(WINDOWS)]:.1f} % at m = "
           f"{max(WINDOWS)} (too late: the difference is centred m s before the close, so it reads where the "
           f"drone was going m s ago; the past-span sign-right keeps rising with m, "
           f"{100 * fd[1]['past'][0]:.0f} % at m = 1 to {100 * fd[max(WINDOWS)]['past'][0]:.0f} % at m = "
           f"{max(WINDOWS)}, but the drone turns in the meantime). Against the next m s the best is m = "
           f"{fut_best} ({100 * fut[fut_best]:.1f} %{'' if fut_best == m else f'; m = {m}: {100 * fut[m]:.1f} %'}),"
           f" and the mutual information with the future change peaks at m = {mi_best} ({mi[mi_best]:.3f} bit"
           f"{'' if mi_best == m else f'; m = {m}: {mi[m]:.3f}'}). Noise-free the shortest window would be best "
           f"(m = 1: {100 * fd_clean[1]['next_1s'][0]:.1f} % against the next 1 s, see the table): the optimum is set "
           f"by the noise, the longer windows lose by their lag.")
    return m, why


def report(stats: dict, boot: int) -> str:
    names = list(stats)
    episodes = [e for n in names for e in stats[n]]
    lines = []
    chk = np.sum([e["check"] for e in episodes], axis=0)
    res = np.sum([e["residual"] for e in episodes], axis=0)
    mean = res[0] / res[2]
    sd = math.sqrt(res[1] / res[2] - mean ** 2)
    ticks = {n: sum(e["ticks"] for e in stats[n]) for n in names}
    crashed = {n: sum(e["crashed"] for e in stats[n]) for n in names}
    lines.append("ticks flown: " + ", ".join(f"{n} {ticks[n]:,} ({ticks[n] / (12000 * len(stats[n])):.0%} of "
                                              f"{len(stats[n])} x 600 s; {crashed[n]} ended by a crash)"
                                              for n in names))
    lines.append(f"cross-checks: the thesis's rssi_direction recomputed from the raw samples equals the recorded "
                 f"column on {chk[0]:,} of {chk[1]:,} ticks; recorded rssi minus the noise-free model: mean "
                 f"{mean:+.3f} dB, sd {sd:.3f} dB (the model's N(0, 2))")
    lines.append("")

    # 1. the first difference, noisy and noise-free
    fd, fd_clean = {}, {}
    rows = []
    for rule, store in (("first difference", fd), ("first difference, noise-free", fd_clean)):
        for m in WINDOWS:
            s = sign_summary(stats, (rule, m, m), names, boot)
            store[m] = s
            rows.append([rule, str(m), pct(s["nonzero"]), ci(*s["past"]), ci(*s["future"]), ci(*s["next_1s"]),
                         f"{s['mi_past']:.4f}", f"{s['mi_future']:.4f}", f"{s['lag']:.0f} ({pct(s['best_agree'])})"])
    for rule in ("thesis", "thesis state", "thesis, noise-free"):
        for span in (1, 3, 5):
            s = sign_summary(stats, (rule, None, span), names, boot)
            rows.append([rule + " (+1 = approaching)", f"{span} (truth span)", pct(s["nonzero"]), ci(*s["past"]),
                         ci(*s["future"]), ci(*s["next_1s"]), f"{s['mi_past']:.4f}", f"{s['mi_future']:.4f}",
                         f"{s['lag']:.0f} ({pct(s['best_agree'])})"])
    lines.append("### Sign right: the reading against the true change of distance to the beacon "
                 "(all controllers pooled)")
    lines.append("")
    lines.append("Over window closes with a nonzero reading (first difference: from window 2m-1 on); % with a 95 % "
                 "bootstrap interval over episodes. *past*: the true change over the ticks the reading covers (mean "
                 "distance over the last m windows minus over the m before); *future*: the distance m s after the "
                 "close minus at the close; *next 1 s*: the same over 1 s, until the next close; MI: bits between "
                 "the reading (-1/0/+1) and the sign of the true change; *lag*: the centre (s before the close) of "
                 "the 1 s true change (one window's mean distance minus the one before) the reading agrees with "
                 "most, with that agreement.")
    lines.append("")
    lines.append(table(["rule", "m (s)", "reading nonzero", "sign right, past", "sign right, future (next m s)",
                        "next 1 s", "MI past (bit)", "MI future (bit)", "lag (s)"], rows))
    lines.append("")

    # 1b. the first difference against the next second, by phase and distance
    rows = []
    for rule, store in (("first difference", fd), ("first difference, noise-free", fd_clean)):
        for m in WINDOWS:
            by = store[m]["next_1s_by"]
            rows.append([rule, str(m), pct(store[m]["next_1s"][0])] + [pct(by[p][0]) for p in ("exploring", "returning",
                                                                                            *BANDS)])
    counts = fd[1]["next_1s_by"]
    lines.append("### Sign right against the next 1 s, by phase and by distance to the beacon at the close")
    lines.append("")
    lines.append("Closes counted (m = 1): " + ", ".join(f"{p} {counts[p][1]:,}" for p in counts) + ".")
    lines.append("")
    lines.append(table(["rule", "m (s)", "all", "exploring", "returning", *(f"d {b}" for b in BANDS)], rows))
    lines.append("")

    # 2. per controller
    rows = []
    for m in WINDOWS:
        row = [f"first difference, m = {m}"]
        for n in names:
            s = sign_summary(stats, ("first difference", m, m), [n], 0)
            row += [pct(s["past"][0]), pct(s["future"][0]), pct(s["next_1s"][0])]
        rows.append(row)
    for rule in ("thesis", "thesis, noise-free"):
        row = [rule + " (truth span 1 s)"]
        for n in names:
            s = sign_summary(stats, (rule, None, 1), [n], 0)
            row += [pct(s["past"][0]), pct(s["future"][0]), pct(s["next_1s"][0])]
        rows.append(row)
    lines.append("### Sign right by controller (past / future / next 1 s, as above)")
    lines.append("")
    lines.append(table(["rule"] + [f"{n} {p}" for n in names for p in ("past", "future", "next 1 s")], rows))
    lines.append("")

    # 3. the thesis's flips
    rows = []
    for name in ("thesis", "thesis, noise-free"):
        for phase in ("all", "exploring", "returning"):
            a = np.sum([e["flips"][(name, phase, "approaching")] for e in episodes], axis=0)
            b = np.sum([e["flips"][(name, phase, "leaving")] for e in episodes], axis=0)
            rows.append([name, phase, f"{a[0] / max(a[1], 1):.3f}", f"{b[0] / max(b[1], 1):.3f}",
                         f"{a[1]:,}", f"{b[1]:,}"])
    lines.append("### The thesis's rule: flips of its state per window close (from window 3 on), while "
                 "approaching vs leaving")
    lines.append("")
    lines.append("Approaching: window j's mean true distance below window j-1's. The state reads +1 at the start "
                 "and is read as 'approaching' when +1 (how the baseline tree reads it: -1 = leave the wall); "
                 "the reading is 0 for 40 s after a wall_direction flip.")
    lines.append("")
    lines.append(table(["rule", "phase", "flips / window, approaching", "flips / window, leaving",
                        "closes approaching", "closes leaving"], rows))
    lines.append("")

    # 4. rssi_level as a distance estimate
    d_all = np.concatenate([e["distance"] for e in episodes])
    rows, near_rows = [], []
    for m in WINDOWS:
        lev = np.concatenate([e["level"][m] for e in episodes])
        est = free_space_distance(lev)
        err = est - d_all
        near = d_all < 2.5
        db = 20.0 * np.log10(est / np.maximum(d_all, 0.1))
        rows.append([str(m), f"{math.sqrt(np.mean(err ** 2)):.2f}", f"{math.sqrt(np.mean(err[near] ** 2)):.2f}",
                     f"{np.median(np.abs(err)):.2f}", f"{math.sqrt(np.mean(db ** 2)):.1f}",
                     f"{spearman(lev, d_all):+.3f}"])
        for thr in LEVEL_THRESHOLDS:
            above = lev > thr
            r1, r25, far = d_all < NEAR[0], d_all < NEAR[1], d_all >= NEAR[1]
            prec = np.mean(r25[above]) if above.any() else float("nan")
            near_rows.append([str(m), f"> {thr:g}", pct(np.mean(above[r1])), pct(np.mean(above[r25])),
                              pct(np.mean(above[far])), pct(prec)])
    lines.append("### rssi_level as a distance estimate (free-space inversion 10^((-40 - level) / 20), walls "
                 "ignored; every tick flown, all controllers)")
    lines.append("")
    lines.append(table(["m (s)", "RMS error (m)", "RMS error within 2.5 m (m)", "median abs error (m)",
                        "RMS error (dB)", "Spearman rho with true distance"], rows))
    lines.append("")
    n1, n25 = int(np.sum(d_all < NEAR[0])), int(np.sum(d_all < NEAR[1]))
    lines.append(f"### rssi_level thresholds as 'near home' ({n1:,} ticks within 1 m of the start, {n25:,} within "
                 f"2.5 m, {len(d_all) - n25:,} beyond)")
    lines.append("")
    lines.append(table(["m (s)", "rssi_level", "share of ticks within 1 m", "within 2.5 m",
                        "beyond 2.5 m (false alarms)", "precision: within 2.5 m when above"], near_rows))
    lines.append("")

    m, why = recommend(fd, fd_clean)
    lines.append(f"**Recommended first-difference window: m = {m} s.** {why}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=50, help="held-out maps [50]")
    parser.add_argument("--first", type=int, default=0, help="the first held-out map seed [0]")
    parser.add_argument("--crash", help="the crash model [default: the simulator's, stop]")
    parser.add_argument("--boot", type=int, default=1000, help="bootstrap resamples for the intervals [1000]; 0: none")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    stats = fly_all(range(args.first, args.first + args.maps), args.crash)
    t1 = time.perf_counter()
    print(f"held-out navigation maps {args.first}..{args.first + args.maps - 1} (wall start), 600 s, noise seed 0, "
          f"crash model {args.crash or 'default (stop)'}; controllers: {', '.join(stats)}")
    print(report(stats, args.boot))
    print(f"\n(flights {t1 - t0:.1f} s, analysis {time.perf_counter() - t1:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
