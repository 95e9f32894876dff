"""The three tasks' rules as pure Python: state strings, legal actions, transitions.

A state is a string of '0'/'1', one character a cell, exactly four '1's (the
objects are interchangeable).  An action is a (pick, place) pair of cell
indices.  Nothing here knows about Drake; the worlds in `scenes.world` place
objects from these strings.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

from core.errors import BadInput

N_OBJECTS = 4


class BadState(BadInput):
    """A state string that breaks the task's rules (message says which rule)."""


@dataclass(frozen=True)
class Action:
    pick: int
    place: int

    def as_dict(self) -> dict:
        return {"pick": self.pick, "place": self.place}

    def __str__(self) -> str:
        return f"{self.pick}-{self.place}"


@dataclass(frozen=True)
class TaskRules:
    name: str
    n_cells: int
    views: tuple[str, ...]
    cell_names: tuple[str, ...]

    # -- states -------------------------------------------------------------
    def check_state(self, state: str) -> str:
        """Return `state` if legal, else raise BadState saying what is wrong."""
        if not isinstance(state, str) or len(state) != self.n_cells:
            raise BadState(f"state {state!r} of task {self.name} must have {self.n_cells} characters, "
                           f"got {len(state) if isinstance(state, str) else 'none'}")
        if set(state) - {"0", "1"}:
            raise BadState(f"state {state!r} may only contain '0' and '1'")
        if state.count("1") != N_OBJECTS:
            raise BadState(f"state {state!r} must hold exactly {N_OBJECTS} objects, got {state.count('1')}")
        if self.name == "box_stacking":
            for level in (1, 2):
                for col in range(3):
                    if state[level * 3 + col] == "1" and state[(level - 1) * 3 + col] == "0":
                        raise BadState(f"state {state!r}: the box in cell {level * 3 + col} "
                                       f"(column {col}, level {level}) floats over an empty cell")
        return state

    def is_state(self, state: str) -> bool:
        try:
            self.check_state(state)
            return True
        except BadState:
            return False

    def states(self) -> list[str]:
        return list(_enumerate_states(self))

    # -- actions ------------------------------------------------------------
    def legal_actions(self, state: str) -> list[Action]:
        self.check_state(state)
        occupied = [k for k, c in enumerate(state) if c == "1"]
        free = [k for k, c in enumerate(state) if c == "0"]
        return [Action(a, b) for a in occupied for b in free if self._move_allowed(state, a, b)]

    def legal_moves(self) -> list[tuple[str, Action]]:
        """Every legal directed transition: (state, action) for each state and each action legal in it."""
        return [(s, a) for s in self.states() for a in self.legal_actions(s)]

    def why_illegal(self, state: str, action: Action) -> str:
        """The rule `action` breaks in `state`, in words; "" when it is legal."""
        self.check_state(state)
        a, b = action.pick, action.place
        for k in (a, b):
            if not 0 <= k < self.n_cells:
                return f"cell {k} does not exist (cells 0-{self.n_cells - 1})"
        if a == b:
            return "pick and place are the same cell"
        if state[a] == "0":
            return f"cell {a} is empty: nothing to pick"
        if state[b] == "1":
            return f"cell {b} is occupied: nothing can be placed there"
        if self._move_allowed(state, a, b):
            return ""
        if self.name == "box_manipulation":
            return f"cells {a} and {b} are not neighbours: a box moves to a 4-neighbour tile"
        if self.name == "box_stacking":
            if a % 3 == b % 3:
                return "pick and place are in the same column"
            if a < 6 and state[a + 3] == "1":
                return f"the box in cell {a} is not on top of its column (cell {a + 3} holds a box)"
            return f"cell {b} has no box below it to stand on"
        return "objects move between the table (slots 0-3) and the shelves (slots 4-7) only"

    def is_legal(self, state: str, action: Action) -> bool:
        return self.is_state(state) and action in self.legal_actions(state)

    def apply(self, state: str, action: Action) -> str:
        """The state after `action`; raises BadState when the action is illegal."""
        if not self.is_legal(state, action):
            raise BadState(f"action {action} is not legal in state {state} of task {self.name}")
        cells = list(state)
        cells[action.pick], cells[action.place] = "0", "1"
        return "".join(cells)

    def transitions(self) -> list[tuple[str, str]]:
        """Unordered pairs of states one action apart, each pair once (sorted)."""
        return list(_enumerate_transitions(self))

    def _move_allowed(self, state: str, a: int, b: int) -> bool:
        if self.name == "box_manipulation":
            (ra, ca), (rb, cb) = divmod(a, 3), divmod(b, 3)
            return abs(ra - rb) + abs(ca - cb) == 1
        if self.name == "box_stacking":
            level_a, col_a = divmod(a, 3)
            level_b, col_b = divmod(b, 3)
            if col_a == col_b:
                return False
            top_a = level_a == 2 or state[a + 3] == "0"
            lands_on_support = level_b == 0 or state[b - 3] == "1"
            return top_a and lands_on_support
        if self.name == "shelf_arrangement":
            return (a < 4) != (b < 4)  # table <-> shelf only
        raise AssertionError(self.name)


@lru_cache(maxsize=None)
def _enumerate_states(rules: TaskRules) -> tuple[str, ...]:
    out = []
    for cells in itertools.combinations(range(rules.n_cells), N_OBJECTS):
        s = "".join("1" if k in cells else "0" for k in range(rules.n_cells))
        if rules.is_state(s):
            out.append(s)
    return tuple(out)


@lru_cache(maxsize=None)
def _enumerate_transitions(rules: TaskRules) -> tuple[tuple[str, str], ...]:
    pairs = set()
    for s in _enumerate_states(rules):
        for act in rules.legal_actions(s):
            pairs.add(tuple(sorted((s, rules.apply(s, act)))))
    return tuple(sorted(pairs))


TASKS: dict[str, TaskRules] = {
    "box_manipulation": TaskRules(
        "box_manipulation", 9, ("top", "side"),
        tuple(f"tile r{k // 3} c{k % 3}" for k in range(9))),
    "box_stacking": TaskRules(
        "box_stacking", 9, ("front", "left", "right"),
        tuple(f"column {k % 3} level {k // 3}" for k in range(9))),
    "shelf_arrangement": TaskRules(
        "shelf_arrangement", 8, ("front",),
        tuple([f"table slot {k}" for k in range(4)] + [f"shelf slot {k}" for k in range(4, 8)])),
}


def get_task(name: str) -> TaskRules:
    if name not in TASKS:
        raise BadState(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]


def parse_actions(text: str) -> list[Action]:
    """'3-4,0-1' -> [Action(3, 4), Action(0, 1)]."""
    out = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        try:
            a, b = part.split("-")
            out.append(Action(int(a), int(b)))
        except ValueError:
            raise BadState(f"action {part!r} must be PICK-PLACE with cell numbers, e.g. 3-4") from None
    return out


def reaches(task: str, start: str, goal: str, actions: list[dict]) -> bool:
    """Whether plan.json-style actions ({"pick", "place"}), applied from `start` by the rules, are all legal
    and end in `goal` (how the benchmarks score a plan against the true states only they hold)."""
    rules, state = get_task(task), start
    for a in actions:
        action = Action(a["pick"], a["place"])
        if not rules.is_legal(state, action):
            return False
        state = rules.apply(state, action)
    return state == goal
