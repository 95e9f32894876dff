"""plan.json as one typed report: every key always present, written once, at the end (docs/formats.md)."""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

from scenes.robots import DEFAULT_ROBOT


@dataclass
class PlanReport:
    task: str
    run: str
    start_node: int
    goal_node: int
    start_state: dict               # {"state": believed state or None, "source": "believed (start node)" | "undetermined ..."}
    goal_state: dict
    paths_found: int
    nodes: list                     # the chosen path's nodes (the first path until one is executed)
    states: list                    # their believed states
    actions: list                   # [{"pick", "place"}] planned, or executed in the closed loop
    support: list                   # action pairs behind each edge
    confidence: dict
    closed_loop: bool = False
    verdict: str = "not simulated"  # "success" | "failed" | "refused" | "not simulated"
    paths_tried: list = field(default_factory=list)
    motion: list = field(default_factory=list)
    simulation: dict = field(default_factory=lambda: {"ran": False, "final_state": None, "success": False})
    final_observation: dict | None = None
    steps: list = field(default_factory=list)
    perturbations: list = field(default_factory=list)
    replans: int = 0
    observed_nodes: list = field(default_factory=list)
    executed_nodes: list = field(default_factory=list)
    stop_reason: str = ""
    robot: str = DEFAULT_ROBOT           # the arm the trajectories were timed for
    trajectory_file: str | None = None
    ros2_files: list = field(default_factory=list)      # per action, the ROS 2 goals (inside the plan folder)
    html_file: str | None = None
    storyboard_file: str | None = None
    repairs_file: str | None = None
    notes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["timings"] = {k: round(v, 3) for k, v in self.timings.items()}
        return d


class Timings(dict):
    """Seconds per phase, in the order the phases ran."""

    @contextmanager
    def phase(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self[name] = self.get(name, 0.0) + time.perf_counter() - t0
