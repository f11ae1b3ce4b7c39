"""The genotype <-> tree mapping of grammatical evolution (SPEC 6, thesis Fig. 2) over a gebt.grammar.Grammar.

`Mapper` binds a grammar to a sensor set and a genome layout (genome bits, codon bits) and turns bit strings
into trees (`decode`) and trees back into bit strings (`encode`). Decoding runs in a numba kernel over the
codon array and yields the tree's flat pre-order form; encoding asks the grammar for a derivation of the
tree's nodes (`Grammar.derivation`) and writes the codons that choose it. Genotype files are read and written
here too.
"""

from __future__ import annotations

import functools
import os
import random
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from . import trees
from .errors import GebtError
from .grammar import DEFAULT_GRAMMAR, N_TERMINALS, TERMINAL_NAMES, TERMINALS, Grammar
from .sensors import SPEED_RANGE, WALL_FOLLOWING, YAW_RANGE, SensorSet
from .sim import numba_cache


# --- the decoding kernel ---------------------------------------------------------------------------------

@numba.njit(cache=True)
def _decode_kernel(codons, rule_start, rule_count, choice_start, choice_len, choice_syms, shortest, start_sym,
                   n_sensors, thresholds, speeds, yaws, max_wraps, max_nodes, capacity):
    """Leftmost derivation with wrapping (SPEC 6). Returns (n_nodes, reads, forced, arrays...); n_nodes is -1
    when `capacity` was too small (the caller retries with more)."""
    m = codons.shape[0]
    limit = m * (max_wraps + 1)
    kind = np.empty(capacity, np.int8)
    depth = np.empty(capacity, np.int32)
    sensor = np.full(capacity, -1, np.int32)
    a = np.zeros(capacity, np.float64)
    b = np.zeros(capacity, np.float64)
    stack = np.empty(capacity, np.int32)
    stack[0] = start_sym
    top = 1
    pos = 0
    n = 0
    d = 0
    forced = False
    has_action = False
    while top > 0:
        top -= 1
        sym = stack[top]
        if sym >= N_TERMINALS:  # non-terminal (numbered after the terminals)
            nt = sym - N_TERMINALS
            if not forced and (pos >= limit or n >= max_nodes):
                forced = True
            if forced:
                ch = rule_start[nt] + shortest[nt]
            else:
                ch = rule_start[nt] + codons[pos % m] % rule_count[nt]
                pos += 1
            length = choice_len[ch]
            if top + length > capacity:
                return -1, pos, forced, kind, depth, sensor, a, b
            for j in range(length):  # push right to left, so the leftmost symbol is on top
                stack[top + j] = choice_syms[choice_start[ch] + length - 1 - j]
            top += length
            continue
        if n >= capacity - 1:
            return -1, pos, forced, kind, depth, sensor, a, b
        kind[n] = sym
        depth[n] = d
        if sym <= trees.SELECTOR:  # composite
            d += 1
        elif sym <= trees.GREATER:  # condition
            s = codons[pos % m] % n_sensors
            sensor[n] = s
            a[n] = thresholds[s, codons[(pos + 1) % m]]
            pos += 2
        else:  # action
            a[n] = speeds[codons[pos % m]]
            b[n] = yaws[codons[(pos + 1) % m]]
            d -= codons[(pos + 2) % m] % d
            pos += 3
            has_action = True
        n += 1
    if not has_action:  # SPEC 6.6: append one as the last child of the root
        kind[n] = trees.ACTION
        depth[n] = 1
        a[n] = speeds[codons[pos % m]]
        b[n] = yaws[codons[(pos + 1) % m]]
        pos += 2
        n += 1
    return n, pos, forced, kind, depth, sensor, a, b


class Decoded(NamedTuple):
    flat: trees.FlatTree
    codons_used: int  # codon reads, wraps included
    wraps: int  # how many times reading went past the last codon back to the first
    forced: bool  # the bounds forced shortest-choice completion

    @property
    def tree(self) -> trees.Node:
        return trees.from_flat(self.flat)


def param_value(c: int, lo: float, hi: float, signed: bool, bits: int) -> float:
    """The value a codon maps to (SPEC 6): unsigned lo..hi in 2**b - 1 steps; signed hi*(c - n/2)/(n/2).
    Rounded to 12 decimals so the thesis's centimetre grid reads 0.1, not 0.09999999999999999."""
    n = 1 << bits
    v = hi * (c - n / 2) / (n / 2) if signed else lo + (hi - lo) * c / (n - 1)
    return round(v, 12) + 0.0  # + 0.0 turns -0.0 into 0.0


@functools.lru_cache(maxsize=None)
def _value_table(lo: float, hi: float, signed: bool, bits: int) -> np.ndarray:
    """The values of all 2**bits codons, shared (read-only) by every Mapper: 16-bit tables take a second."""
    table = np.array([param_value(c, lo, hi, signed, bits) for c in range(1 << bits)])
    table.flags.writeable = False
    return table


class Mapper:
    """Genotype <-> tree for one grammar, sensor set and genome layout."""

    def __init__(self, grammar: Grammar = DEFAULT_GRAMMAR, sensors: SensorSet = WALL_FOLLOWING,
                 genome_bits: int = 2000, codon_bits: int = 8, max_wraps: int = 2, max_nodes: int = 250):
        if not 1 <= codon_bits <= 16:
            raise GebtError(f"codon size must be 1 to 16 bits, not {codon_bits}")
        if genome_bits < codon_bits:
            raise GebtError(f"a genome of {genome_bits} bits is shorter than one {codon_bits}-bit codon")
        if max_wraps < 0:
            raise GebtError(f"max wraps must be 0 or more, not {max_wraps}")
        if max_nodes < 1:
            raise GebtError(f"max nodes must be at least 1, not {max_nodes}")
        self.grammar, self.sensors = grammar, sensors
        self.genome_bits, self.codon_bits = genome_bits, codon_bits
        self.n_codons = genome_bits // codon_bits
        self.max_wraps, self.max_nodes = max_wraps, max_nodes
        self.thresholds = np.array([_value_table(s.lo, s.hi, s.signed, codon_bits) for s in sensors.sensors])
        self.speeds = _value_table(*SPEED_RANGE, False, codon_bits)
        self.yaws = _value_table(*YAW_RANGE, True, codon_bits)
        self._compile_grammar()
        self._weights = (1 << np.arange(codon_bits - 1, -1, -1)).astype(np.int64)
        self._capacity = 4 * max_nodes + 64
        self._plans_cache: dict = {}

    def _compile_grammar(self) -> None:
        g = self.grammar
        nts = list(g.rules)
        sym_id = {name: i for name, i in TERMINALS.items()} | {nt: N_TERMINALS + i for i, nt in enumerate(nts)}
        rule_start, rule_count, choice_start, choice_len, syms = [], [], [], [], []
        for nt in nts:
            rule_start.append(len(choice_start))
            rule_count.append(len(g.rules[nt]))
            for ch in g.rules[nt]:
                choice_start.append(len(syms))
                choice_len.append(len(ch))
                syms.extend(sym_id[s] for s in ch)
        shortest = g.shortest_choice()
        i64 = lambda x: np.array(x, np.int64)  # noqa: E731
        self._tables = (i64(rule_start), i64(rule_count), i64(choice_start), i64(choice_len), i64(syms),
                        i64([shortest[nt] for nt in nts]), sym_id[g.start])

    # -- genotype handling --------------------------------------------------------------------------------

    def codons(self, bits) -> np.ndarray:
        """The codon values of a bit string (MSB first); trailing bits that fill no codon are unused."""
        bits = np.asarray(bits)
        if bits.shape != (self.genome_bits,):
            raise GebtError(f"genotype has {bits.size} bits, expected {self.genome_bits}")
        used = self.n_codons * self.codon_bits
        return bits[:used].reshape(self.n_codons, self.codon_bits).astype(np.int64) @ self._weights

    def decode(self, bits) -> Decoded:
        """The tree a genotype (genome_bits 0/1 values) maps to, with how many codons it read and whether the
        bounds forced its completion (SPEC 6)."""
        return self._decode(self.codons(bits))

    def decode_codons(self, codons) -> Decoded:
        """Decode a codon list directly (each value in 0 .. 2**codon_bits - 1)."""
        codons = np.ascontiguousarray(codons, dtype=np.int64)
        # the kernel indexes the value tables with codons unchecked, so refuse what it cannot read
        if codons.ndim != 1 or codons.size == 0:
            raise GebtError("a codon list must be a non-empty flat list")
        if codons.min() < 0 or codons.max() >= 1 << self.codon_bits:
            raise GebtError(f"codon values must lie in 0..{(1 << self.codon_bits) - 1} for "
                            f"{self.codon_bits}-bit codons")
        return self._decode(codons)

    def _decode(self, codons: np.ndarray) -> Decoded:
        capacity = self._capacity
        while True:
            n, pos, forced, kind, depth, sensor, a, b = _decode_kernel(
                codons, *self._tables, len(self.sensors), self.thresholds, self.speeds, self.yaws,
                self.max_wraps, self.max_nodes, capacity)
            if n >= 0:
                break
            capacity *= 2
        flat = trees.FlatTree(kind[:n].copy(), depth[:n].copy(), sensor[:n].copy(), a[:n].copy(), b[:n].copy())
        wraps = max(0, (pos - 1) // len(codons))
        return Decoded(flat, pos, wraps, bool(forced))

    # -- encoding -----------------------------------------------------------------------------------------

    def quantize(self, tree: trees.Node) -> trees.Node:
        """The tree with every parameter moved to the nearest value of the codon grid."""
        def q(node):
            if isinstance(node, trees.Condition):
                return trees.Condition(node.sensor, node.op, self.thresholds[node.sensor][self._nearest(
                    self.thresholds[node.sensor], node.threshold)])
            if isinstance(node, trees.Action):
                return trees.Action(self.speeds[self._nearest(self.speeds, node.speed)],
                                self.yaws[self._nearest(self.yaws, node.yaw)])
            return type(node)(tuple(q(c) for c in node.children))
        return q(tree)

    @staticmethod
    def _nearest(table: np.ndarray, value: float) -> int:
        return int(np.argmin(np.abs(table - value)))

    def encode(self, tree: trees.Node, seed: int = 0) -> np.ndarray:
        """A genotype (uint8 array of 0/1) that decodes to `tree` (quantised to the codon grid). Redundant
        choice values and the unused tail come from `seed`. Raises GebtError naming the node and the reason
        when the grammar cannot derive the tree or the genome is too small for it."""
        nodes = list(trees.walk(tree))
        for i, (node, _) in enumerate(nodes):
            if isinstance(node, trees.Condition) and not 0 <= node.sensor < len(self.sensors):
                raise GebtError(f"node {i + 1} ({self._describe(node)}): no sensor {node.sensor} in "
                                f"{self.sensors.name}")
        if not isinstance(nodes[0][0], trees.Composite):
            raise GebtError(f"node 1 ({self._describe(nodes[0][0])}): the root must be a sequence or a selector")
        if not any(isinstance(node, trees.Action) for node, _ in nodes):
            # decoding appends an action to such a tree (SPEC 6.6), so no genotype decodes to it
            raise GebtError(f"node 1 ({self._describe(nodes[0][0])}): the tree has no action, and the mapping "
                            "gives every tree one")
        shape = tuple((self._terminal(node), d) for node, d in nodes)  # all a plan depends on
        plans = self._plans_cache.get(shape)
        if plans is None:
            plans = self._encoding_plans(nodes)
            if len(self._plans_cache) > 256:
                self._plans_cache.clear()
            self._plans_cache[shape] = plans
        if isinstance(plans, GebtError):
            raise plans
        errors = []
        for _, derivation, appended in plans:
            if appended is not None:  # the plan is shared by trees of one shape: take this tree's action
                appended = nodes[-1][0]
            try:
                return self._genotype(nodes, derivation, appended, random.Random(seed))
            except GebtError as e:
                errors.append(e)
        raise errors[0]

    def _encoding_plans(self, nodes):
        """The ways to derive the tree, cheapest first, as (codons needed, derivation, appended action or
        None); or the GebtError saying why there is none. Depends on the tree alone, so `encode` keeps it."""
        plans = []  # (codons needed, derivation, appended action or None)
        try:
            plans.append(self._planned(nodes, None))
        except GebtError as e:
            direct_error = e
        else:
            direct_error = None
        # a decoded tree without actions got one appended as the root's last child (SPEC 6.6): that tree can
        # also be encoded as the rest plus the appended action's two codons, which may need fewer codons
        last, last_depth = nodes[-1]
        if (isinstance(last, trees.Action) and last_depth == 1 and len(nodes) > 1
                and not any(isinstance(nd, trees.Action) for nd, _ in nodes[:-1])):
            try:
                plans.append(self._planned(nodes[:-1], last))
            except GebtError:
                pass
        if not plans:
            return direct_error
        plans.sort(key=lambda p: p[0])  # stable: the direct plan wins a tie
        return plans

    def _planned(self, nodes, appended):
        derivation = self._plan(nodes)
        n_codons = sum(1 for e in derivation if e[0] == "choice") + (2 if appended is not None else 0)
        n_codons += sum(2 if isinstance(nd, trees.Condition) else 3 if isinstance(nd, trees.Action) else 0
                        for nd, _ in nodes)
        return n_codons, derivation, appended

    def _genotype(self, nodes, derivation, appended, rng) -> np.ndarray:
        n_levels = 1 << self.codon_bits
        values: list[int] = []
        node_i = 0

        def put(value: int, what: str):
            if value >= n_levels:
                raise GebtError(f"node {node_i + 1} ({what}): needs a codon value of {value}, but "
                                f"{self.codon_bits}-bit codons stop at {n_levels - 1}")
            values.append(value)

        def redundant(choice: int, n_choices: int) -> int:
            return choice + n_choices * rng.randrange(max(1, (n_levels - 1 - choice) // n_choices + 1))

        n_planned = len(nodes) - (appended is not None)
        for event in derivation:
            if event[0] == "choice":
                _, n_choices, choice = event
                if node_i >= self.max_nodes:
                    raise GebtError(f"the tree is too large: past {self.max_nodes} nodes the mapping forces "
                                    "completion")
                put(redundant(choice, n_choices), "grammar choice")
                continue
            node, depth = nodes[node_i]
            if isinstance(node, trees.Condition):
                put(redundant(node.sensor, len(self.sensors)), f"sensor of {self._describe(node)}")
                put(self._nearest(self.thresholds[node.sensor], node.threshold), self._describe(node))
            elif isinstance(node, trees.Action):
                put(self._nearest(self.speeds, node.speed), self._describe(node))
                put(self._nearest(self.yaws, node.yaw), self._describe(node))
                if node_i + 1 < n_planned:
                    put(redundant(depth - nodes[node_i + 1][1], depth), f"jump after {self._describe(node)}")
                else:  # no node follows, so the jump is free
                    put(rng.randrange(n_levels), "jump")
            node_i += 1
        if appended is not None:
            put(self._nearest(self.speeds, appended.speed), self._describe(appended))
            put(self._nearest(self.yaws, appended.yaw), self._describe(appended))
        if len(values) > self.n_codons:
            raise GebtError(f"the tree is too large for the genome: it needs {len(values)} codons, the genome "
                            f"has {self.n_codons} ({self.genome_bits} bits of {self.codon_bits})")
        values += [rng.randrange(n_levels) for _ in range(self.n_codons - len(values))]
        bits = [(v >> (self.codon_bits - 1 - k)) & 1 for v in values for k in range(self.codon_bits)]
        bits += [rng.randrange(2) for _ in range(self.genome_bits - len(bits))]
        return np.array(bits, dtype=np.uint8)

    def _describe(self, node) -> str:
        return trees.describe(node, self.sensors)

    @staticmethod
    def _terminal(node) -> int:
        if isinstance(node, trees.Sequence):
            return trees.SEQUENCE
        if isinstance(node, trees.Selector):
            return trees.SELECTOR
        if isinstance(node, trees.Action):
            return trees.ACTION
        return trees.LESS if node.op == "<" else trees.GREATER

    def _plan(self, nodes) -> list:
        self._check_depths(nodes)
        derivation = self.grammar.derivation([self._terminal(node) for node, _ in nodes])
        if derivation is None:
            names = [TERMINAL_NAMES[self._terminal(node)] for node, _ in nodes]
            i = self.grammar.viable_prefix(names)
            if i < len(nodes):
                raise GebtError(f"node {i + 1} ({self._describe(nodes[i][0])}): the grammar cannot derive a "
                                f"'{names[i]}' after the {i} node(s) before it")
            raise GebtError(f"node {len(nodes)} ({self._describe(nodes[-1][0])}): the grammar cannot end the "
                            "tree here, it needs more nodes")
        return derivation

    def _check_depths(self, nodes) -> None:
        """The mapping places a composite's first child one level down, a condition's successor beside it,
        and an action's successor at its own level or closer to the root (never the root's)."""
        for i in range(1, len(nodes)):
            (prev, pd), (node, d) = nodes[i - 1], nodes[i]
            if isinstance(prev, trees.Composite):
                ok, rule = d == pd + 1, "after a composite the next node is its first child"
            elif isinstance(prev, trees.Condition):
                ok, rule = d == pd, "after a condition the next node is its sibling (a composite cannot end with a condition unless it is the tree's last node)"
            else:
                ok, rule = 1 <= d <= pd, "after an action the next node stands at the action's depth or closer to the root"
            if not ok:
                raise GebtError(f"node {i + 1} ({self._describe(node)}, depth {d}) cannot follow node {i} "
                                f"({self._describe(prev)}, depth {pd}): {rule}")



def read_genotype(path: str | os.PathLike, genome_bits: int | None = None) -> np.ndarray:
    """A genotype file (`-`: standard input): 0/1 characters, whitespace and `#` comment lines ignored."""
    return read_genotype_file(path, genome_bits)[0]


def read_genotype_file(path: str | os.PathLike, genome_bits: int | None = None) -> tuple[np.ndarray, str | None]:
    """(bits, sensor set) of a genotype file: the sensor set its `# sensors NAME` line names (as `gebt
    encode` writes for a task other than wall-following), else None."""
    from .fileio import read_text

    if str(path) == "-":
        import sys

        path, raw = "<stdin>", sys.stdin.read()
    else:
        path = Path(path)
        raw = read_text(path, "genotype file")
    sensors = None
    lines = []
    for line in raw.splitlines():
        if line.lstrip().startswith("#"):
            words = line.lstrip()[1:].split()
            if len(words) == 2 and words[0] == "sensors":
                sensors = words[1]
            continue
        lines.append(line)
    text = "".join("".join(lines).split())
    bad = set(text) - {"0", "1"}
    if bad:
        raise GebtError(f"{path}: a genotype holds only 0 and 1, found {sorted(bad)[0]!r}")
    if not text:
        raise GebtError(f"{path}: the genotype file is empty")
    check_genotype_length(path, len(text), genome_bits)
    return np.frombuffer(text.encode(), dtype=np.uint8) - ord("0"), sensors


def check_genotype_length(where, n_bits: int, genome_bits: int | None) -> None:
    """Refuse a genotype of another length than `genome_bits` (None: any), naming where it came from."""
    if genome_bits is not None and n_bits != genome_bits:
        raise GebtError(f"{where}: genotype has {n_bits} bits, expected {genome_bits}")


def format_genotype(bits, width: int = 80) -> str:
    """A genotype as a file's text: 0/1 characters, `width` a line (`read_genotype` reads it back)."""
    s = "".join("1" if b else "0" for b in np.asarray(bits).tolist())
    return "\n".join(s[i:i + width] for i in range(0, len(s), width)) + "\n"


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
