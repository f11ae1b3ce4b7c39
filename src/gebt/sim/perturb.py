"""The reality-gap perturbation model: its parameters, their checks, the presets, the text and TOML forms, and
the one flat array the kernel reads (docs/simulator.md#perturbations).

A `Perturbation` gives every parameter a range (lo, hi): lo == hi is a fixed value, lo < hi is drawn per
episode, uniformly (latencies: a whole number of ticks, each equally likely), from the episode's own
perturbation stream, so every controller on a map meets the same perturbation. Every parameter at its
nominal value is today's simulator, bit for bit (the kernel then gets an empty array and skips the model).

Forms a user writes:
- a preset name (`crazyflie`, `none`);
- a TOML file: `name = value` (fixed) or `name = [lo, hi]` (drawn), at the top or in a `[perturb]` table;
- the text a run's config.toml records: `name=value` or `name=lo:hi`, comma-separated (`to_text`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .drone import K_R, K_V
from ..errors import GebtError

LATENCY_MAX = 20  # ticks: the kernel's latency ring buffers hold this many past ticks


@dataclass(frozen=True)
class Param:
    name: str
    nominal: float
    lo: float  # the smallest value allowed
    hi: float  # the largest
    unit: str
    integer: bool
    help: str


# kernel order: the array holds (lo, hi) of each, in this order (gebt.sim.kernel reads them by index)
PARAMS = (
    Param("command_latency", 0, 0, LATENCY_MAX, "ticks", True,
          "ticks between the controller's command and the drone acting on it"),
    Param("sensing_latency", 0, 0, LATENCY_MAX, "ticks", True,
          "age in ticks of the readings the controller sees"),
    Param("ranger_bias", 0.0, -1.0, 1.0, "m", False, "added to every range reading"),
    Param("ranger_scale_error", 0.0, -0.5, 0.5, "", False, "a reading is (1 + e) x the true range (+ bias, noise)"),
    Param("ranger_dropout", 0.0, 0.0, 1.0, "", False, "probability that a fresh reading is a max-range (4 m) one"),
    Param("yaw_gain", 1.0, 0.0, 5.0, "", False, "the yaw rate the drone aims for is gain x the commanded one"),
    Param("speed_gain", 1.0, 0.0, 5.0, "", False, "the speed the drone aims for is gain x the commanded one"),
    Param("k_v", K_V, 0.01, 100.0, "1/s", False, f"speed response constant (nominal {K_V:g}; k_v dt <= 1)"),
    Param("k_r", K_R, 0.01, 100.0, "1/s", False, f"yaw-rate response constant (nominal {K_R:g}; k_r dt <= 1)"),
    Param("position_drift", 0.0, 0.0, 1.0, "m/sqrt(s)", False,
          "random walk added to the motion: N(0, drift^2 dt) per axis and tick"),
)
NAMES = tuple(p.name for p in PARAMS)
BY_NAME = {p.name: p for p in PARAMS}

# The crazyflie preset: the gap section IV-A of the thesis saw, as ranges drawn per episode. The reasons for
# every value are in docs/simulator.md#the-crazyflie-preset.
PRESETS = {
    "none": {},
    "crazyflie": {
        "command_latency": (2, 5),
        "sensing_latency": (1, 3),
        "ranger_bias": (-0.02, 0.02),
        "ranger_scale_error": (-0.03, 0.03),
        "ranger_dropout": (0.0, 0.05),
        "yaw_gain": (0.5, 1.0),
        "speed_gain": (0.9, 1.1),
        "k_v": (1.0, 2.0),
        "k_r": (5.0, 10.0),
        "position_drift": (0.0, 0.03),
    },
}

# the sizes `gebt robustness` flies each perturbation alone at (nominal included)
SWEEPS = {
    "command_latency": (0, 2, 4, 6, 8),
    "sensing_latency": (0, 2, 4, 6, 8),
    "ranger_bias": (-0.1, -0.05, 0.0, 0.05, 0.1),
    "ranger_scale_error": (-0.2, -0.1, 0.0, 0.1, 0.2),
    "ranger_dropout": (0.0, 0.02, 0.05, 0.1, 0.2),
    "yaw_gain": (0.25, 0.5, 0.75, 1.0, 1.5, 2.0),
    "speed_gain": (0.5, 0.75, 1.0, 1.25, 1.5),
    "k_v": (0.5, 1.0, 2.0, 4.0, 8.0),
    "k_r": (2.5, 5.0, 10.0, 15.0, 20.0),
    "position_drift": (0.0, 0.01, 0.02, 0.05, 0.1),
}


def _number(value, where: str, p: Param) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise GebtError(f"{where}: '{p.name}' must be a finite number, not {value!r}")
    if p.integer and value != int(value):
        raise GebtError(f"{where}: '{p.name}' is a whole number of {p.unit}, not {value!r}")
    if not p.lo <= value <= p.hi:
        raise GebtError(f"{where}: '{p.name}' must be in [{p.lo:g}, {p.hi:g}]{' ' + p.unit if p.unit else ''}, "
                        f"not {value:g}")
    return float(value)


@dataclass(frozen=True)
class Perturbation:
    """A range (lo, hi) per parameter, in PARAMS order; build one with `Perturbation.of(...)` or `resolve`."""

    ranges: tuple

    @classmethod
    def of(cls, values: dict | None = None, where: str = "perturbation") -> "Perturbation":
        """From {name: value or (lo, hi)}; anything else is refused naming the key."""
        values = values or {}
        if not isinstance(values, dict):
            raise GebtError(f"{where}: a perturbation is a table of parameters, not {type(values).__name__}")
        for key in values:
            if key not in BY_NAME:
                raise GebtError(f"{where}: unknown perturbation '{key}' (known: {', '.join(NAMES)})")
        ranges = []
        for p in PARAMS:
            v = values.get(p.name, p.nominal)
            if isinstance(v, (list, tuple)):
                if len(v) != 2:
                    raise GebtError(f"{where}: '{p.name}' is a value or a [lo, hi] range, not {len(v)} numbers")
                lo, hi = _number(v[0], where, p), _number(v[1], where, p)
                if lo > hi:
                    raise GebtError(f"{where}: '{p.name}' range [{lo:g}, {hi:g}] has lo > hi")
            else:
                lo = hi = _number(v, where, p)
            ranges.append((lo, hi))
        return cls(tuple(ranges))

    def __getitem__(self, name: str) -> tuple:
        return self.ranges[NAMES.index(name)]

    @property
    def nominal(self) -> bool:
        return all(lo == hi == p.nominal for p, (lo, hi) in zip(PARAMS, self.ranges))

    def changed(self) -> dict:
        """{name: value or (lo, hi)} of the parameters off their nominal value."""
        out = {}
        for p, (lo, hi) in zip(PARAMS, self.ranges):
            if not lo == hi == p.nominal:
                out[p.name] = (_plain(p, lo), _plain(p, hi)) if lo < hi else _plain(p, lo)
        return out

    def to_text(self) -> str:
        """The one-line form a run's config.toml records ('' when nominal); `resolve` reads it back."""
        return ", ".join(f"{k}={v[0]!r}:{v[1]!r}" if isinstance(v, tuple) else f"{k}={v!r}"
                         for k, v in self.changed().items())

    def to_dict(self) -> dict:
        """JSON/TOML-ready: fixed values as numbers, ranges as [lo, hi]."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.changed().items()}

    def scaled(self, s: float) -> "Perturbation":
        """Every range moved a share s of the way from nominal (s = 0: nominal, 1: this one); latencies rounded
        to whole ticks, values clipped to what is allowed."""
        out = []
        for p, (lo, hi) in zip(PARAMS, self.ranges):
            a, b = (p.nominal + s * (lo - p.nominal), p.nominal + s * (hi - p.nominal))
            if p.integer:
                a, b = math.floor(a + 0.5), math.floor(b + 0.5)
            a, b = min(max(a, p.lo), p.hi), min(max(b, p.lo), p.hi)
            out.append((float(min(a, b)), float(max(a, b))))
        return Perturbation(tuple(out))

    def array(self, dt: float) -> np.ndarray:
        """The kernel's argument: (lo, hi) of every parameter, flat, float64; empty when nominal (the kernel
        then flies exactly as without the model). Refuses response constants too fast for the time step."""
        for name in ("k_v", "k_r"):
            hi = self[name][1]
            if hi * dt > 1.0:
                raise GebtError(f"perturbation: '{name}' of {hi:g}/s with a {dt:g} s tick overshoots "
                                f"(k dt must be at most 1: {name} <= {1.0 / dt:g})")
        if self.nominal:
            return np.zeros(0, np.float64)
        return np.array(self.ranges, np.float64).ravel()

    def __str__(self) -> str:
        return self.to_text() or "none"


def _plain(p: Param, v: float):
    return int(v) if p.integer else float(v)


NOMINAL = Perturbation.of({})


def from_text(text: str, where: str = "perturbation") -> Perturbation:
    """`name=value, name=lo:hi, ...` (the form `to_text` writes)."""
    values = {}
    for part in filter(None, (s.strip() for s in text.split(","))):
        key, eq, value = part.partition("=")
        key = key.strip()
        if not eq:
            raise GebtError(f"{where}: '{part}' is not name=value or name=lo:hi")
        try:
            nums = [float(x) for x in value.split(":")]
        except ValueError:
            raise GebtError(f"{where}: '{key}' must be a number or lo:hi, not {value.strip()!r}") from None
        if key in values:
            raise GebtError(f"{where}: '{key}' is given twice")
        values[key] = nums[0] if len(nums) == 1 else nums
    return Perturbation.of(values, where)


def read_file(path: str | os.PathLike, table: str = "perturb") -> Perturbation:
    """A perturbation TOML file: parameters at the top or in a `[perturb]` table."""
    from ..fileio import read_toml

    data = read_toml(path, "perturbation file")
    if isinstance(data.get(table), dict):
        others = sorted(set(data) - {table})
        if others:
            raise GebtError(f"{path}: only a [{table}] table is read; '{others[0]}' is not part of it")
        data = data[table]
    return Perturbation.of(data, str(path))


def resolve(spec) -> Perturbation:
    """None / '' (nominal), a Perturbation, a dict of parameters, a preset name, the text form, or a TOML file."""
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        return NOMINAL
    if isinstance(spec, Perturbation):
        return spec
    if isinstance(spec, dict):
        return Perturbation.of(spec)
    if isinstance(spec, (str, os.PathLike)):
        text = str(spec).strip()
        if text in PRESETS:
            return Perturbation.of(PRESETS[text], f"preset {text}")
        if "=" in text:
            return from_text(text)
        if Path(text).suffix == ".toml" or Path(text).exists():
            return read_file(text)
        raise GebtError(f"unknown perturbation {text!r}: a preset ({', '.join(PRESETS)}), a .toml file, or "
                        f"name=value / name=lo:hi pairs")
    raise GebtError(f"a perturbation is a preset name, a file, a dict or a Perturbation, not {type(spec).__name__}")


def draw(p: Perturbation, uniform) -> list[float]:
    """The episode's parameter values, drawn as the kernel draws them: one uniform (from `uniform()`, the
    perturbation stream) per ranged parameter, in PARAMS order; a latency range [a, b] gives a + floor(u (b -
    a + 1)). The pure-Python side of `kernel._perturb_value` (gebt.sim.reference uses it)."""
    out = []
    for prm, (lo, hi) in zip(PARAMS, p.ranges):
        if hi > lo:
            u = uniform()
            v = math.floor(lo + u * (hi - lo + 1.0)) if prm.integer else lo + u * (hi - lo)
            out.append(min(v, hi))
        else:
            out.append(lo)
    return out
