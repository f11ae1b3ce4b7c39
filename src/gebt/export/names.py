"""Identifiers the export targets accept: one conservative rule that BehaviorTree.CPP, Groot2, C and Python
all take (an ASCII letter, then letters, digits and underscores), so a tree name means the same everywhere."""

from __future__ import annotations

import re

from ..errors import GebtError

_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
# BehaviorTree.CPP reserves these: "Root" as a model name; the rest as port (attribute) names.
BTCPP_RESERVED = frozenset({
    "Root", "ID", "name", "_description", "_skipIf", "_successIf", "_failureIf", "_while", "_onSuccess",
    "_onFailure", "_onHalted", "_post", "_autoremap", "__shared_blackboard",
})


def is_identifier(text: str) -> bool:
    return bool(_IDENTIFIER.match(text)) and text not in BTCPP_RESERVED


def identifier(text: str, fallback: str = "gebt_tree") -> str:
    """`text` made into an identifier: other characters become '_', a leading digit or '_' gets a 'T'
    prefix; an empty or reserved result becomes `fallback`."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    if name and not name[0].isalpha():
        name = "T" + name
    return name if is_identifier(name) else fallback


def check_identifier(text: str, what: str) -> str:
    if not is_identifier(text):
        raise GebtError(f"{what} '{text}' is not an identifier (a letter, then letters, digits or '_'; "
                        f"not one of {', '.join(sorted(BTCPP_RESERVED))})")
    return text
