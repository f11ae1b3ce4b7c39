"""Grammars of grammatical evolution (SPEC 6, thesis Table I): the parser, the checks, and the questions a
mapping asks of a grammar (shortest choices, first and last terminals, which terminal strings it derives).

A grammar is a set of production rules over five terminals: `sequence`, `selector` (composites), `greater`,
`less` (conditions) and `speed&yaw` (action). The genotype <-> tree mapping over a grammar is gebt.mapping's
`Mapper` (as PonyGE2 keeps representation/grammar.py apart from its mapper); its names still import from here.

Grammar file format (the SPEC's own notation), one rule a line:

    # comments start with '#'
    SS       -> sequences | selectors
    sequences -> sequence execution | SS SS | sequence

The first rule's left side is the start symbol; symbols are separated by spaces, choices by `|`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from . import trees
from .errors import GebtError

TERMINALS = {"sequence": trees.SEQUENCE, "selector": trees.SELECTOR, "less": trees.LESS, "greater": trees.GREATER,
             "speed&yaw": trees.ACTION}
TERMINAL_NAMES = {v: k for k, v in TERMINALS.items()}
N_TERMINALS = len(TERMINALS)

TABLE_I = """\
# The grammar of the thesis's Table I (SPEC 6): the default of gebt.
SS         -> sequences | selectors
sequences  -> sequence execution | SS SS | sequence
selectors  -> selector execution | SS SS | selector
execution  -> conditions | conditions action
conditions -> condition conditions | condition
condition  -> greater | less
action     -> speed&yaw
"""


@dataclass(frozen=True)
class Grammar:
    """Rules by non-terminal, in file order; each choice is a tuple of symbol names."""

    rules: dict  # name -> tuple[tuple[str, ...], ...]
    start: str

    @classmethod
    def parse(cls, text: str, source: str = "<grammar>") -> "Grammar":
        rules: dict[str, tuple] = {}
        lines: dict[str, int] = {}
        for lineno, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            if "->" not in line:
                raise GebtError(f"{source}:{lineno}: a rule is written 'name -> choice | choice'")
            lhs, rhs = (part.strip() for part in line.split("->", 1))
            if not lhs or len(lhs.split()) != 1:
                raise GebtError(f"{source}:{lineno}: the left side of a rule must be one symbol")
            if lhs in TERMINALS:
                raise GebtError(f"{source}:{lineno}: '{lhs}' is a terminal and cannot have a rule")
            if lhs in rules:
                raise GebtError(f"{source}:{lineno}: a second rule for '{lhs}' (line {lines[lhs]})")
            choices = tuple(tuple(alt.split()) for alt in rhs.split("|"))
            for i, choice in enumerate(choices, 1):
                if not choice:
                    raise GebtError(f"{source}:{lineno}: choice {i} of '{lhs}' is empty")
            rules[lhs], lines[lhs] = choices, lineno
        if not rules:
            raise GebtError(f"{source}: the grammar has no rules")
        for lhs, choices in rules.items():
            for choice in choices:
                for sym in choice:
                    if sym not in rules and sym not in TERMINALS:
                        raise GebtError(
                            f"{source}:{lines[lhs]}: '{sym}' is neither a terminal "
                            f"({', '.join(TERMINALS)}) nor a non-terminal with a rule")
        grammar = cls(rules, next(iter(rules)))
        grammar._check(source)
        return grammar

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Grammar":
        from .fileio import read_text

        text = read_text(path, "grammar file")
        return cls.parse(text, source=str(path))

    # -- analysis -----------------------------------------------------------------------------------------

    def min_terminals(self) -> dict:
        """Fewest terminals each non-terminal can derive (inf when it cannot terminate)."""
        cost = {nt: float("inf") for nt in self.rules}
        sym_cost = lambda s: 1 if s in TERMINALS else cost[s]  # noqa: E731
        changed = True
        while changed:
            changed = False
            for nt, choices in self.rules.items():
                best = min(sum(sym_cost(s) for s in ch) for ch in choices)
                if best < cost[nt]:
                    cost[nt], changed = best, True
        return cost

    def shortest_choice(self) -> dict:
        """The choice each non-terminal takes under forced completion: fewest terminals, first on a tie."""
        cost = self.min_terminals()
        sym_cost = lambda s: 1 if s in TERMINALS else cost[s]  # noqa: E731
        out = {}
        for nt, choices in self.rules.items():
            totals = [sum(sym_cost(s) for s in ch) for ch in choices]
            out[nt] = totals.index(min(totals))
        return out

    def first_terminals(self) -> dict:
        """FIRST sets: the terminals a symbol's derivations can begin with."""
        return self._edge_terminals(0)

    def last_terminals(self) -> dict:
        """LAST sets: the terminals a symbol's derivations can end with."""
        return self._edge_terminals(-1)

    def _edge_terminals(self, edge: int) -> dict:
        """The terminals at one edge (0: first, -1: last) of each non-terminal's derivations, by fixpoint.
        Every choice is non-empty, so a choice's edge symbol alone decides its edge terminal."""
        out = {nt: set() for nt in self.rules}
        changed = True
        while changed:
            changed = False
            for nt, choices in self.rules.items():
                for ch in choices:
                    s = ch[edge]
                    add = {s} if s in TERMINALS else out[s]
                    if not add <= out[nt]:
                        out[nt] |= add
                        changed = True
        return out

    def viable_prefix(self, names: list) -> int:
        """How many leading terminals of `names` some derivation can begin with (an Earley recognizer; the
        grammar has no empty choices, so completion only looks back at finished sets)."""
        start = ("<start>", (self.start,), 0, 0)
        chart = [{start}]
        self._close(chart, 0)
        for k, name in enumerate(names):
            scanned = {(lhs, rhs, dot + 1, org) for lhs, rhs, dot, org in chart[k]
                       if dot < len(rhs) and rhs[dot] == name}
            if not scanned:
                return k
            chart.append(scanned)
            self._close(chart, k + 1)
        return len(names)

    def _close(self, chart: list, k: int) -> None:
        todo = list(chart[k])
        while todo:
            lhs, rhs, dot, org = todo.pop()
            if dot == len(rhs):
                new = [(l2, r2, d2 + 1, o2) for l2, r2, d2, o2 in chart[org] if d2 < len(r2) and r2[d2] == lhs]
            elif rhs[dot] in self.rules:
                new = [(rhs[dot], ch, 0, k) for ch in self.rules[rhs[dot]]]
            else:
                new = []
            for item in new:
                if item not in chart[k]:
                    chart[k].add(item)
                    todo.append(item)

    def _check(self, source: str) -> None:
        cost = self.min_terminals()
        reachable, todo = {self.start}, [self.start]
        while todo:
            for ch in self.rules[todo.pop()]:
                for s in ch:
                    if s in self.rules and s not in reachable:
                        reachable.add(s)
                        todo.append(s)
        stuck = sorted(nt for nt in reachable if cost[nt] == float("inf"))
        if stuck:
            raise GebtError(f"{source}: the grammar cannot terminate: {', '.join(stuck)} never derive only terminals")
        # forced completion (SPEC 6.5) follows the shortest choices; tied unit choices can form a cycle that
        # never reaches a terminal (A -> B with B -> A first), and decoding would then never end
        shortest = self.shortest_choice()
        for nt in sorted(reachable):
            chain = [nt]
            while True:
                choice = self.rules[chain[-1]][shortest[chain[-1]]]
                if len(choice) != 1 or choice[0] not in self.rules:
                    break
                if choice[0] in chain:
                    loop = " -> ".join(chain[chain.index(choice[0]):] + [choice[0]])
                    raise GebtError(f"{source}: forced completion cannot terminate: the shortest choices loop "
                                    f"({loop}); put a choice that reaches a terminal first")
                chain.append(choice[0])
        leaves = self.first_terminals()[self.start] - {"sequence", "selector"}
        if leaves:
            raise GebtError(
                f"{source}: derivations can begin with the leaf '{sorted(leaves)[0]}'; the first terminal "
                "must be a composite (the root)")

    def to_text(self) -> str:
        """The grammar in its file format, one rule a line (`parse` reads it back)."""
        width = max(len(nt) for nt in self.rules)
        return "".join(f"{nt:<{width}} -> {' | '.join(' '.join(ch) for ch in chs)}\n" for nt, chs in self.rules.items())

    def derivation(self, terms: list[int]):
        """A leftmost derivation of the terminal string `terms` (node kinds, gebt.trees' codes) as events:
        ("choice", n_choices, index) for every rule application and ("terminal",) for every emitted node, in
        the order decoding reads codons (a memoised split search; `viable_prefix` says where one fails). None
        when the grammar cannot derive it."""
        g = self
        names = [TERMINAL_NAMES[t] for t in terms]
        n = len(names)
        first, last, cost = g.first_terminals(), g.last_terminals(), g.min_terminals()
        memo: dict = {}

        def emit(sym, i, j, events):
            if sym in TERMINALS:
                events.append(("terminal",))
                return
            ci, split = memo[(sym, i, j)]
            events.append(("choice", len(g.rules[sym]), ci))
            for s, (a, b) in zip(g.rules[sym][ci], split):
                emit(s, a, b, events)

        def can(sym, i, j) -> bool:
            if sym in TERMINALS:
                return j == i + 1 and names[i] == sym
            if names[i] not in first[sym] or names[j - 1] not in last[sym] or cost[sym] > j - i:
                return False
            key = (sym, i, j)
            if key in memo:
                return memo[key] is not None
            memo[key] = None  # in progress: a unit cycle back to here derives nothing new
            for ci, ch in enumerate(g.rules[sym]):
                split = seq(ch, 0, i, j)
                if split is not None:
                    memo[key] = (ci, split)
                    return True
            return False

        def seq(ch, k, i, j):
            if k == len(ch) - 1:
                return [(i, j)] if can(ch[k], i, j) else None
            rest_min = sum(1 if s in TERMINALS else cost[s] for s in ch[k + 1:])
            for mid in range(i + 1, j - rest_min + 1):
                if can(ch[k], i, mid):
                    tail = seq(ch, k + 1, mid, j)
                    if tail is not None:
                        return [(i, mid)] + tail
            return None

        import sys

        old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old, 40 * n + 1000))  # nested `SS SS` chains recurse once per level
        try:
            if n == 0 or not can(g.start, 0, n):
                return None
            events: list = []
            emit(g.start, 0, n, events)
            return events
        finally:
            sys.setrecursionlimit(old)


DEFAULT_GRAMMAR = Grammar.parse(TABLE_I, source="Table I")


def __getattr__(name):
    # the mapping's names, imported from here before gebt.mapping held them
    if name in ("Mapper", "Decoded", "param_value", "read_genotype", "read_genotype_file", "check_genotype_length",
                "format_genotype"):
        from . import mapping

        return getattr(mapping, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
