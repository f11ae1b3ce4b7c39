"""Decode benchmark: how long one genotype -> tree mapping takes (the issue's target: median <= 100 us for
a 2,000-bit genotype, since one 100 x 100 evolution decodes 10,000 of them).

`decode_figures` times `Mapper.decode` (bits -> codons -> numba derivation -> flat tree) one call at a time,
after a warm-up that compiles the kernel, on three kinds of genotype:
- `random`: uniformly random bits (trees of every size, forced completion included);
- `baseline`: distinct genotypes that all decode to the baseline tree (an initial population);
- `baseline_mutated`: those with each bit flipped with probability 0.002 (SPEC 8), like offspring.
`python -m gebt.bench` prints the figures.
"""

from __future__ import annotations

import time

import numpy as np

MUTATION_RATE = 0.002  # SPEC 8's per-bit flip probability
N_ENCODED = 100  # distinct baseline genotypes, reused round-robin (encoding is slow Python)


def _time_decodes(mapper, genotypes) -> np.ndarray:
    """Microseconds per decode, one call each."""
    out = np.empty(len(genotypes))
    clock = time.perf_counter_ns
    for i, bits in enumerate(genotypes):
        start = clock()
        mapper.decode(bits)
        out[i] = (clock() - start) / 1000.0
    return out


def _summary(us: np.ndarray) -> dict:
    return {"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90))}


def decode_figures(n: int = 2000, genome_bits: int = 2000, codon_bits: int = 8, seed: int = 0) -> dict:
    """Median and 90th-percentile microseconds per decode for `n` genotypes of each kind."""
    from .grammar import Mapper
    from .trees import load_tree

    if n < 1:
        from .errors import GebtError

        raise GebtError(f"the benchmark needs at least one genotype, not {n}")
    mapper = Mapper(genome_bits=genome_bits, codon_bits=codon_bits)
    rng = np.random.default_rng(seed)
    baseline = load_tree("baseline")
    encoded = [mapper.encode(baseline, seed=seed + k) for k in range(min(n, N_ENCODED))]
    kinds = {
        "random": rng.integers(0, 2, (n, genome_bits), dtype=np.uint8),
        "baseline": np.array([encoded[i % len(encoded)] for i in range(n)]),
    }
    flips = rng.random((n, genome_bits)) < MUTATION_RATE
    kinds["baseline_mutated"] = kinds["baseline"] ^ flips.astype(np.uint8)
    for genotypes in kinds.values():  # warm-up: kernel compilation, caches, branch predictors
        _time_decodes(mapper, genotypes[: min(n, 200)])
    figures = {"n": n, "genome_bits": genome_bits, "codon_bits": codon_bits, "seed": seed}
    for name, genotypes in kinds.items():
        figures[name] = _summary(_time_decodes(mapper, genotypes))
    return figures


def format_figures(figures: dict) -> str:
    lines = [f"decode of {figures['genome_bits']}-bit genotypes, {figures['codon_bits']}-bit codons, "
             f"{figures['n']} each (seed {figures['seed']}), microseconds per decode:"]
    for name in ("random", "baseline", "baseline_mutated"):
        f = figures[name]
        lines.append(f"  {name:<17} median {f['median_us']:7.1f}   p90 {f['p90_us']:7.1f}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_figures(decode_figures()))
