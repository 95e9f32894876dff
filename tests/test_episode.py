"""The one episode loop's stop rules, budget, disturbances and draw order, on a scripted executor (no Drake)."""
import numpy as np

from scenes.rules import Action
from tamp.episode import Disturbances, FixedSequence, StopRule, run_episode


class FakeExecutor:
    """Steps succeed unless scripted to fail; `perturb` moves nothing but is counted."""

    def __init__(self, failing=(), state="s0", perturb_result=None):
        self.failing, self.state, self.perturb_result = set(failing), state, perturb_result
        self.calls, self.homes, self.perturbs, self.finished = [], [], 0, False

    def step(self, action, slip=False, home=True):
        n = len(self.calls)
        self.calls.append((action, slip))
        self.homes.append(home)
        ok = n not in self.failing and not slip
        self.state = f"s{n + 1}" if ok else self.state
        return {"action": action.as_dict(), "success": ok, "reason": "" if ok else "scripted failure"}

    def perturb(self, rng):
        self.perturbs += 1
        return self.perturb_result

    def finish(self):
        self.finished = True
        return {"final": self.state}


ACTIONS = [Action(0, 1), Action(1, 2), Action(2, 3)]


class Script:
    """uniform() returns the scripted values in order, then 1.0 (no fault)."""

    def __init__(self, values):
        self.values = list(values)

    def uniform(self, *args):
        return self.values.pop(0) if self.values else 1.0

    def integers(self, *args, **kwargs):
        return 0


def test_open_loop_runs_every_action_and_goes_home_only_after_the_last():
    ex = FakeExecutor()
    episode = run_episode(ex, FixedSequence(ACTIONS))
    assert [a for a, _ in ex.calls] == ACTIONS and episode.stop_reason == "" and ex.finished
    assert ex.homes == [False, False, True]


def test_open_loop_stops_at_the_first_failed_verdict():
    ex = FakeExecutor(failing={1})
    episode = run_episode(ex, FixedSequence(ACTIONS), stop=StopRule(at_failure=True))
    assert len(ex.calls) == 2 and len(episode.steps) == 2
    assert "action 2" in episode.stop_reason and "scripted failure" in episode.stop_reason


def test_without_the_failure_rule_it_goes_on_and_the_budget_ends_it():
    ex = FakeExecutor(failing={1})
    episode = run_episode(ex, FixedSequence(ACTIONS), stop=StopRule(at_failure=False))
    assert len(ex.calls) == 3 and episode.stop_reason == ""
    ex = FakeExecutor()
    episode = run_episode(ex, FixedSequence(ACTIONS * 3), stop=StopRule(at_failure=False, max_steps=4))
    assert len(ex.calls) == 4 and episode.stop_reason == "step budget spent"


def test_perturbations_are_capped_and_count_only_when_something_moved():
    ex = FakeExecutor(perturb_result={"from": 0, "to": 1, "state": "x"})
    # per step: slip draw, then perturbation draw (while under the cap)
    episode = run_episode(ex, FixedSequence(ACTIONS), rng=Script([1.0, 0.0, 1.0, 0.0, 1.0, 0.0]),
                          disturbances=Disturbances(perturb=0.5, perturb_max=1))
    assert ex.perturbs == 1 and len(episode.perturbations) == 1 and episode.steps[0].perturbation
    assert ex.homes == [True, True, True]        # someone may move objects: the arm always gets out of the way
    nothing = FakeExecutor(perturb_result=None)  # no free cell: tried every step, never counted
    episode = run_episode(nothing, FixedSequence(ACTIONS), rng=Script([1.0, 0.0] * 3),
                          disturbances=Disturbances(perturb=0.5, perturb_max=1))
    assert nothing.perturbs == 3 and episode.perturbations == []


def test_a_slip_is_drawn_per_step_and_fails_that_step():
    ex = FakeExecutor()     # per step: the slip draw, then the perturbation draw (taken even at p = 0)
    episode = run_episode(ex, FixedSequence(ACTIONS), rng=Script([0.9, 1.0, 0.1]), disturbances=Disturbances(slip=0.5),
                          stop=StopRule(at_failure=True))
    assert [s for _, s in ex.calls] == [False, True] and episode.steps[1].slipped
    assert "action 2" in episode.stop_reason


class Watcher:
    """A closed-loop-like policy: stops when the observer reports 'lost'."""

    def __init__(self, n):
        self.n, self.seen, self.recorded, self.stop_reason = n, [], [], ""

    def next_action(self, last):
        if last is not None:
            self.seen.append(last.observation)
            if last.observation == "lost":
                self.stop_reason = "lost"
                return None
        return Action(0, 1) if len(self.seen) < self.n else None

    def is_last(self):
        return True

    def record(self, step):
        self.recorded.append(step.verdict["success"])


def test_the_observer_looks_after_every_action_and_the_policy_decides():
    ex = FakeExecutor(failing={0})
    looks = iter(["a", "lost", "b"])
    policy = Watcher(5)
    episode = run_episode(ex, policy, stop=StopRule(at_failure=False), observe=lambda state: next(looks))
    assert policy.seen == ["a", "lost"] and episode.stop_reason == "lost"
    assert policy.recorded == [False, True]            # every step is booked, failed ones too


def test_no_valid_state_to_observe_ends_the_episode():
    ex = FakeExecutor(failing={0}, state=None)
    episode = run_episode(ex, Watcher(5), stop=StopRule(at_failure=False), observe=lambda state: "never")
    assert "no valid state" in episode.stop_reason and len(episode.steps) == 1


def test_the_same_seed_gives_the_same_faults():
    runs = []
    for _ in range(2):
        ex = FakeExecutor(perturb_result={"from": 0, "to": 1, "state": "x"})
        run_episode(ex, FixedSequence(ACTIONS), rng=np.random.default_rng(7),
                    disturbances=Disturbances(perturb=0.5, perturb_max=3, slip=0.3), stop=StopRule(at_failure=False))
        runs.append((ex.calls, ex.perturbs))
    assert runs[0] == runs[1]
