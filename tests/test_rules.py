"""The task rules, cell by cell, against DESIGN.md's counts."""
import pytest

from scenes.rules import TASKS, Action, BadState, get_task, parse_actions


@pytest.mark.parametrize("task,states,transitions", [
    ("box_manipulation", 126, 420), ("box_stacking", 12, 24), ("shelf_arrangement", 70, 320)])
def test_counts(task, states, transitions):
    rules = get_task(task)
    assert len(rules.states()) == states
    assert len(set(rules.states())) == states
    assert len(rules.transitions()) == transitions
    moves = rules.legal_moves()         # every move can be undone: two directed moves an unordered transition
    assert len(moves) == 2 * transitions and all(rules.is_legal(s, a) for s, a in moves)


def test_box_manipulation_moves_only_to_empty_4_neighbours():
    rules = get_task("box_manipulation")
    neighbours = {0: {1, 3}, 1: {0, 2, 4}, 2: {1, 5}, 3: {0, 4, 6}, 4: {1, 3, 5, 7}, 5: {2, 4, 8},
                  6: {3, 7}, 7: {4, 6, 8}, 8: {5, 7}}
    for state in rules.states():
        legal = set((a.pick, a.place) for a in rules.legal_actions(state))
        expected = {(a, b) for a in range(9) if state[a] == "1" for b in neighbours[a] if state[b] == "0"}
        assert legal == expected, state


def test_box_stacking_rules_cell_by_cell():
    rules = get_task("box_stacking")
    for state in rules.states():
        heights = [sum(state[level * 3 + col] == "1" for level in range(3)) for col in range(3)]
        assert sum(heights) == 4 and max(heights) <= 3
        expected = set()
        for a in range(3):
            for b in range(3):
                if a != b and heights[a] > 0 and heights[b] < 3:
                    expected.add(((heights[a] - 1) * 3 + a, heights[b] * 3 + b))
        legal = set((x.pick, x.place) for x in rules.legal_actions(state))
        assert legal == expected, state
        for action in rules.legal_actions(state):
            assert rules.is_state(rules.apply(state, action))


def test_shelf_moves_between_table_and_shelf_only():
    rules = get_task("shelf_arrangement")
    for state in rules.states():
        for a in rules.legal_actions(state):
            assert (a.pick < 4) != (a.place < 4)
            assert state[a.pick] == "1" and state[a.place] == "0"
        n_table = state[:4].count("1")
        assert len(rules.legal_actions(state)) == n_table ** 2 + (4 - n_table) ** 2


def test_apply_and_illegal_actions():
    rules = get_task("box_manipulation")
    assert rules.apply("110100100", Action(3, 4)) == "110010100"
    with pytest.raises(BadState):
        rules.apply("110100100", Action(0, 8))      # not a neighbour
    with pytest.raises(BadState):
        rules.apply("110100100", Action(0, 1))      # occupied target
    stacking = get_task("box_stacking")
    with pytest.raises(BadState):
        stacking.apply("110100100", Action(0, 2))   # cell 0 has a box on top


@pytest.mark.parametrize("task,state,words", [
    ("box_manipulation", "11010010", "9 characters"),
    ("box_manipulation", "111100100", "exactly 4"),
    ("box_manipulation", "11010010x", "'0' and '1'"),
    ("box_stacking", "100100001", "exactly 4"),
    ("box_stacking", "110100010", "floats"),
    ("shelf_arrangement", "1111000011", "8 characters"),
])
def test_bad_states(task, state, words):
    with pytest.raises(BadState, match=words):
        get_task(task).check_state(state)


def test_transitions_are_symmetric_single_moves():
    for rules in TASKS.values():
        for a, b in rules.transitions():
            diff = [k for k in range(rules.n_cells) if a[k] != b[k]]
            assert len(diff) == 2


def test_parse_actions():
    assert parse_actions("3-4,0-1") == [Action(3, 4), Action(0, 1)]
    with pytest.raises(BadState):
        parse_actions("3:4")
