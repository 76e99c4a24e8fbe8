"""Tabular agents as ``territory-policy/v1`` documents, the form the server stores,
seats and ranks (``upload_policy``).

A document holds one role's action distribution for every *live* position of a game
(a position where play goes on: the invader is not on the territory and not captured),
the game's spec, where the table came from, and a content hash the server checks:

.. code-block:: json

    {"format": "territory-policy/v1", "role": "invader", "game": {...the game spec...},
     "algorithm": "q-learning", "parameters": {}, "iterations": 3000, "seed": 0,
     "actions": ["up", "down", "left", "right"],
     "states": [{"invader": [0, 0], "defender": [0, 5], "probs": [0, 0, 0, 1]}, ...],
     "hash": "sha256:..."}

Positions are numbered as the server's observations number them (``state_id``):
``(invader cell) * cells + (defender cell)``, a cell being ``y * width + x`` and
``cells = width * height``. :func:`policy_document` builds a document from a table of
action probabilities, or from Q-values (played greedily), indexed by that state id.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from decimal import Decimal
from typing import Any, Mapping, Optional, Sequence, Union

from .types import Cell

__all__ = [
    "FORMAT",
    "content_hash",
    "greedy",
    "is_live",
    "live_states",
    "num_states",
    "policy_document",
    "position",
    "rust_float",
    "state_id",
]

#: The format tag of a policy document.
FORMAT = "territory-policy/v1"

_GAME_KEYS = (
    "width",
    "height",
    "territory",
    "invader_start",
    "defender_start",
    "capture",
    "invader_actions",
    "defender_actions",
    "invasion_reward",
    "discount",
    "max_steps",
)
# The spec's fields that the server holds as floating-point numbers.
_FLOAT_KEYS = frozenset({"invasion_reward", "discount"})

#: A row of a table: one number per action of the role (in the game's order), or a
#: mapping action name -> number.
Row = Union[Sequence[float], Mapping[str, float]]
#: A table: rows by state id, as a mapping or a sequence (a list, a NumPy array).
Table = Union[Mapping[int, Row], Sequence[Row], Any]


def _spec(game: Mapping[str, Any]) -> Mapping[str, Any]:
    missing = [k for k in _GAME_KEYS if k not in game]
    if missing:
        raise ValueError(
            f"the game spec lacks {', '.join(missing)}: give the spec as the server returns "
            "it (get_preset(name).game, or a match's game)"
        )
    return game


def _cell(c: Any) -> tuple[int, int]:
    if isinstance(c, Mapping):
        return int(c["x"]), int(c["y"])
    x, y = c
    return int(x), int(y)


def num_states(game: Mapping[str, Any]) -> int:
    """The number of state ids of a game: ``cells ** 2`` (live or not)."""
    cells = int(game["width"]) * int(game["height"])
    return cells * cells


def state_id(game: Mapping[str, Any], invader: Any, defender: Any) -> int:
    """The dense id of a position, as in the server's observations (cells as ``(x, y)``,
    :class:`~territory_client.Cell` or ``[x, y]``)."""
    w, cells = int(game["width"]), int(game["width"]) * int(game["height"])
    (ix, iy), (dx, dy) = _cell(invader), _cell(defender)
    return (iy * w + ix) * cells + (dy * w + dx)


def position(game: Mapping[str, Any], state: int) -> tuple[Cell, Cell]:
    """The (invader, defender) cells of a state id."""
    w, cells = int(game["width"]), int(game["width"]) * int(game["height"])
    i, d = divmod(int(state), cells)
    return Cell(i % w, i // w), Cell(d % w, d // w)


def is_live(game: Mapping[str, Any], invader: Any, defender: Any) -> bool:
    """Whether play goes on in a position: the invader is neither on the territory nor
    inside the defender's capture region (the 3x3 block for ``neighbourhood``, the
    defender's cell for ``same_cell``)."""
    (ix, iy), (dx, dy) = _cell(invader), _cell(defender)
    if (ix, iy) == _cell(game["territory"]):
        return False
    if game["capture"] == "neighbourhood":
        return abs(ix - dx) > 1 or abs(iy - dy) > 1
    return (ix, iy) != (dx, dy)


def live_states(game: Mapping[str, Any]) -> list[int]:
    """The state ids of the live positions, in increasing order (the document's order)."""
    out = []
    for s in range(num_states(game)):
        i, d = position(game, s)
        if is_live(game, i, d):
            out.append(s)
    return out


def greedy(values: Sequence[float]) -> list[float]:
    """The greedy distribution of a row of Q-values: the best actions share the
    probability evenly (an unvisited row of equal values gives the uniform one)."""
    row = [float(v) for v in values]
    if not row or not all(math.isfinite(v) for v in row):
        raise ValueError(f"a row of Q-values needs finite numbers, got {row!r}")
    best = max(row)
    winners = [k for k, v in enumerate(row) if v == best]
    return [1.0 / len(winners) if k in winners else 0.0 for k in range(len(row))]


def _row(table: Table, s: int) -> Optional[Row]:
    if isinstance(table, Mapping):
        return table.get(s)
    try:
        return table[s]
    except (IndexError, KeyError):
        return None


def _numbers(row: Row, actions: Sequence[str], s: int) -> list[float]:
    if isinstance(row, Mapping):
        unknown = sorted(set(row) - set(actions))
        if unknown:
            raise ValueError(f"state {s}: {unknown[0]!r} is not one of the actions {actions}")
        return [float(row.get(a, 0.0)) for a in actions]
    values = [float(v) for v in row]
    if len(values) != len(actions):
        raise ValueError(
            f"state {s}: {len(values)} numbers for the {len(actions)} actions {list(actions)}"
        )
    return values


def _normalised(values: list[float], s: int) -> list[float]:
    if any(not math.isfinite(v) or v < 0 for v in values):
        raise ValueError(f"state {s}: probabilities must be finite and not negative: {values}")
    total = math.fsum(values)
    if total <= 0:
        raise ValueError(f"state {s}: the probabilities sum to {total}")
    # A row that sums to 1 but for rounding is kept as it is (its numbers, and so the
    # hash, stay those of the table); others are scaled to sum to 1.
    return values if abs(total - 1.0) <= 1e-9 else [v / total for v in values]


def policy_document(
    game: Mapping[str, Any],
    role: str,
    *,
    probabilities: Optional[Table] = None,
    q_values: Optional[Table] = None,
    algorithm: str = "tabular",
    parameters: Optional[Mapping[str, Any]] = None,
    iterations: int = 0,
    seed: int = 0,
) -> dict[str, Any]:
    """A ``territory-policy/v1`` document of a tabular agent, ready for ``upload_policy``.

    Args:
        game: the game spec as the server gives it (``client.get_preset(name).game``, a
            match's ``game``, ``PlaySession.match.game``).
        role: ``"invader"`` or ``"defender"``: the seat the table plays.
        probabilities: the action distribution per state id: a mapping ``state_id ->
            row`` or a sequence (a NumPy array of shape ``(states, actions)`` works),
            each row one number per action of the role in the game's order (or a
            mapping action -> number). A row that does not sum to 1 is scaled to
            (counts work too).
        q_values: instead of ``probabilities``: Q-values in the same shape, played
            greedily (ties share the probability evenly).
        algorithm, parameters, iterations, seed: where the table came from (stored and
            shown with the policy; not part of its hash).

    A live state the table has no row for (a state the agent never saw) gets the
    uniform distribution; rows of positions that end the game are not part of a
    document and are ignored. The document's ``hash`` is the one the server computes
    (:func:`content_hash`), so the server accepts it as it is.
    """
    if role not in ("invader", "defender"):
        raise ValueError(f"role is 'invader' or 'defender', got {role!r}")
    if (probabilities is None) == (q_values is None):
        raise ValueError("give exactly one of probabilities= and q_values=")
    spec = _spec(game)
    actions = list(spec[f"{role}_actions"])
    uniform = [1.0 / len(actions)] * len(actions)
    table = probabilities if probabilities is not None else q_values
    states = []
    for s in live_states(spec):
        row = _row(table, s)
        if row is None:
            probs = uniform
        elif q_values is not None:
            probs = greedy(_numbers(row, actions, s))
        else:
            probs = _normalised(_numbers(row, actions, s), s)
        i, d = position(spec, s)
        states.append({"invader": [i.x, i.y], "defender": [d.x, d.y], "probs": probs})
    document: dict[str, Any] = {
        "format": FORMAT,
        "role": role,
        "game": {k: spec[k] for k in _GAME_KEYS},
        "algorithm": algorithm,
        "parameters": dict(parameters or {}),
        "iterations": int(iterations),
        "seed": int(seed),
        "actions": actions,
        "states": states,
    }
    document["hash"] = content_hash(document)
    return document


def content_hash(document: Mapping[str, Any]) -> str:
    """The content hash of a policy document, as the server computes it: SHA-256 over
    the format tag, the role, the game spec (compact JSON, keys sorted) and every state
    id's probabilities as little-endian 64-bit floats (the live states' from the
    document, the uniform distribution for the others); ``sha256:<hex>``."""
    game = _spec(document["game"])
    role = document["role"]
    n = len(game[f"{role}_actions"])
    uniform = [1.0 / n] * n
    rows: dict[int, Sequence[float]] = {}
    for entry in document["states"]:
        rows[state_id(game, entry["invader"], entry["defender"])] = entry["probs"]
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    h.update(role.encode())
    h.update(_json(game).encode())
    pack = struct.Struct(f"<{n}d").pack
    for s in range(num_states(game)):
        h.update(pack(*(float(p) for p in rows.get(s, uniform))))
    return "sha256:" + h.hexdigest()


def _json(value: Any, key: Optional[str] = None) -> str:
    """Compact JSON as the server writes it (keys sorted, floats in its notation)."""
    if isinstance(value, Mapping):
        items = sorted(value.items())
        return "{" + ",".join(f"{json.dumps(k)}:{_json(v, k)}" for k, v in items) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_json(v) for v in value) + "]"
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float) or key in _FLOAT_KEYS:
        return rust_float(float(value))
    return str(int(value))


def rust_float(x: float) -> str:
    """A 64-bit float as the server's JSON writes it: the shortest digits that read back
    as ``x``, in plain notation for exponents -5 to 15 (``10.0``, ``0.9``, ``0.00001``),
    else ``1.5e-7`` / ``1e+16``."""
    if not math.isfinite(x):
        raise ValueError(f"JSON has no {x}")
    if x == 0:
        return "-0.0" if math.copysign(1.0, x) < 0 else "0.0"
    sign = "-" if x < 0 else ""
    _, digit_tuple, exp = Decimal(repr(abs(x))).as_tuple()
    digits = "".join(map(str, digit_tuple)).rstrip("0")
    exp += len(digit_tuple) - len(digits)
    n = len(digits)
    e = n - 1 + int(exp)  # the exponent of the first digit
    if -5 <= e <= 15:
        if n - 1 <= e:
            text = digits + "0" * (e - n + 1) + ".0"
        elif e >= 0:
            text = digits[: e + 1] + "." + digits[e + 1 :]
        else:
            text = "0." + "0" * (-e - 1) + digits
    else:
        mantissa = digits[0] + ("." + digits[1:] if n > 1 else "")
        text = f"{mantissa}e{'-' if e < 0 else '+'}{abs(e)}"
    return sign + text
