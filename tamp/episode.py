"""The one episode loop: execute actions in the simulation, one at a time, until a stop rule ends it.

`execute`, `plan` (open and closed loop) and the benchmarks all run their
actions through `run_episode`.  What differs between them is plain data:

- a **policy** chooses the next action from what happened so far: a fixed
  sequence (`FixedSequence`, the open loop) or, in `pipeline.closed_loop`, a
  roadmap policy that compares what the camera saw with the plan and replans;
- an optional **observer** looks at the simulated world after every action
  (the closed loop's camera: render, encode, find the node);
- **disturbances** inject what a real lab does to a plan: someone moves an
  object (`perturb`), a grasp loses its object (`slip`), seeded;
- a **stop rule**: whether a failed verdict ends the episode (the open loop:
  acting on after a failure only compounds it) and a step budget.

The random draws come in a fixed order per step (slip, then perturbation,
then the observer's camera), so two policies facing the same seed face the
same first faults.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from core import defaults
from scenes.rules import Action


@dataclass(frozen=True)
class Disturbances:
    perturb: float = 0.0            # after each action, someone moves an object with this probability
    perturb_max: int = defaults.PERTURB_MAX
    slip: float = 0.0               # each grasp loses its object with this probability

    @property
    def active(self) -> bool:
        return self.perturb > 0 or self.slip > 0


@dataclass(frozen=True)
class StopRule:
    at_failure: bool = True         # a failed verdict ends the episode (open loop); the closed loop looks instead
    max_steps: int | None = None    # None: no budget beyond what the policy plans


@dataclass
class Step:
    action: Action
    verdict: dict                   # tamp.execute.Executor.step's verdict
    slipped: bool = False
    perturbation: dict | None = None
    observation: object = None      # what the observer returned after the action (closed loop)
    info: dict = field(default_factory=dict)    # what the policy noted about this step (nodes, replans)

    def as_dict(self) -> dict:
        return {"action": self.action.as_dict(), "verdict": self.verdict, "slipped": self.slipped,
                "perturbation": self.perturbation, **self.info}


@dataclass
class Episode:
    execution: object               # tamp.execute.Execution
    steps: list = field(default_factory=list)
    stop_reason: str = ""           # why it ended before the policy was done ("" when it was)

    @property
    def perturbations(self) -> list:
        return [s.perturbation for s in self.steps if s.perturbation]


class Policy(Protocol):
    stop_reason: str

    def next_action(self, last: Step | None) -> Action | None:
        """The next action after `last` (None at the start), or None when done (`stop_reason` says why)."""

    def is_last(self) -> bool:
        """Whether the action just given is the last one planned (the arm may then go home)."""

    def record(self, step: Step) -> None:
        """Called with every step as soon as it is simulated, before any stop rule."""


class FixedSequence:
    """The open loop: the planned actions in order, whatever happens."""

    def __init__(self, actions: list[Action]):
        self.actions = list(actions)
        self.given = 0
        self.stop_reason = ""

    def next_action(self, last: Step | None) -> Action | None:
        if self.given >= len(self.actions):
            return None
        self.given += 1
        return self.actions[self.given - 1]

    def is_last(self) -> bool:
        return self.given >= len(self.actions)

    def record(self, step: Step) -> None:
        pass


def run_episode(executor, policy: Policy, *, rng: np.random.Generator | None = None,
                disturbances: Disturbances = Disturbances(), stop: StopRule = StopRule(),
                observe: Callable[[str], object] | None = None) -> Episode:
    """Act until the policy is done or the stop rule ends it; then close the executor's books.

    The arm goes home after an action when someone may move objects next or a
    camera looks (it must be out of the way), and after the last; otherwise
    the next action starts from the retreat pose.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    steps: list[Step] = []
    reason, last = "", None
    while True:
        action = policy.next_action(last)
        if action is None:
            reason = policy.stop_reason
            break
        if stop.max_steps is not None and len(steps) >= stop.max_steps:
            reason = "step budget spent"
            break
        slipped = bool(rng.uniform() < disturbances.slip)
        home = observe is not None or disturbances.perturb > 0 or policy.is_last()
        verdict = executor.step(action, slip=slipped, home=home)
        last = Step(action, verdict, slipped)
        steps.append(last)
        policy.record(last)
        done_perturbing = sum(s.perturbation is not None for s in steps) >= disturbances.perturb_max
        if not done_perturbing and rng.uniform() < disturbances.perturb:
            last.perturbation = executor.perturb(rng)
        if stop.at_failure and not verdict["success"]:
            reason = f"action {len(steps)} ({action}) failed: {verdict['reason']}"
            break
        if observe is not None:
            if executor.state is None:
                reason = "an object toppled, fell or stands between cells: no valid state to observe"
                break
            last.observation = observe(executor.state)
    return Episode(executor.finish(), steps, reason)
