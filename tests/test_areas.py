"""Exact values of the brain areas' maths on hand-computed cases.

Hippocampus: P(s'|s,a) from counts, the experience store, one forward sweep (branch sums, depth,
certainty, chosen action) on a tiny maze with a hand-set Q table and model. Ventral striatum: the
certainty formula. Dorsal striatum: the ε schedule, each TD rule, greedy ties.
"""

import math

import numpy as np
import pytest

from hcvstr import GridWorld
from hcvstr.dorsal_striatum import (
    argmax_random,
    epsilon_at,
    epsilon_greedy,
    initial_values,
    max_q,
    td_update,
)
from hcvstr.hippocampus import Hippocampus, expected_max_next
from hcvstr.params import AgentParams
from hcvstr.ventral_striatum import CERT_MARGIN, certainty, softmax, sweep_should_stop
from hcvstr.worlds import ACTIONS

N, NE, E, SE, S, SW, W, NW = range(8)

# c0 = A (1,1), c1 = (2,1), c2 = B (3,1), c3 = (2,2), c4 = S (2,3)
TEE = """
#####
#A.B#
##.##
##S##
#####
"""


# -- ventral striatum -----------------------------------------------------------------------------

#: The sweep these hand computations were written for: Algorithm 1's sum of Q along a branch,
#: the margin certainty p1 − p2 and cached values at terminal steps (the paper's reading; the
#: defaults are the rat's, AgentParams()).
LITERAL = AgentParams(sweep_value="q-sum", certainty_form="margin", sweep_terminal="cached",
                      volatility_tau=0.0)

def test_certainty_is_p1_minus_p2():
    v = np.array([1.0, 0.0, 0, 0, 0, 0, 0, 0])
    valid = np.zeros(8, bool)
    valid[:2] = True
    assert certainty(v, valid, 1.0, CERT_MARGIN) == pytest.approx(math.tanh(0.5))  # (e − 1)/(e + 1)
    p = softmax(np.array([2.0, 1.0, -1.0]), 0.5)
    valid[:3] = True
    v[:3] = [2.0, 1.0, -1.0]
    assert certainty(v, valid, 0.5, CERT_MARGIN) == pytest.approx(p[0] - p[1])
    assert certainty(v, valid, 0.5, CERT_MARGIN) == pytest.approx(
        (1 - math.exp(-0.5)) / (1 + math.exp(-0.5) + math.exp(-1.5)))


def test_certainty_edge_cases():
    v = np.array([3.0, 3.0, 1.0, 0, 0, 0, 0, 0])
    one = np.zeros(8, bool)
    one[2] = True
    assert certainty(v, one, 1.0, CERT_MARGIN) == 1.0  # a single branch is certain
    two = np.zeros(8, bool)
    two[:2] = True
    assert certainty(v, two, 1.0, CERT_MARGIN) == 0.0  # the best two tie
    assert certainty(v, np.zeros(8, bool), 1.0, CERT_MARGIN) == 0.0
    assert sweep_should_stop(0.2, 0.2) and not sweep_should_stop(0.19, 0.2)


# -- dorsal striatum ------------------------------------------------------------------------------

def test_epsilon_schedule_is_linear_from_start_to_final():
    assert epsilon_at(0, 100, 0.5, 0.01) == 0.5
    assert epsilon_at(50, 100, 0.5, 0.01) == pytest.approx(0.255)
    assert epsilon_at(100, 100, 0.5, 0.01) == pytest.approx(0.01)
    assert epsilon_at(3, 0, 0.3, 0.1) == 0.3


def test_td_update_and_targets():
    Q = np.array([[0.5, 2.0, -np.inf, 1.0, -np.inf, 0.0, 1.5, -3.0]])      # a row: 8 moves
    delta = td_update(Q, 0, 0, 1.0, 0.1)
    assert delta == 0.5 and Q[0, 0] == pytest.approx(0.55)
    assert max_q(Q, 0) == 2.0                                # −∞ (never choosable) never wins


def test_initial_values_mask_unchoosable_actions():
    w = GridWorld(TEE)
    q = initial_values(w.choosable)
    assert np.all(q[w.choosable] == 0.0) and np.all(q[~w.choosable] == -np.inf)


def test_greedy_breaks_ties_at_random_from_the_generator():
    v = np.array([1.0, 3.0, 3.0, 0, 3.0, 0, 0, 0])
    valid = np.ones(8, bool)
    rng = np.random.default_rng(0)
    picks = [argmax_random(v, valid, rng) for _ in range(3000)]
    counts = np.bincount(picks, minlength=8)
    assert set(np.nonzero(counts)[0]) == {1, 2, 4}
    assert np.all(np.abs(counts[[1, 2, 4]] / 3000 - 1 / 3) < 0.04)
    rng1, rng2 = np.random.default_rng(5), np.random.default_rng(5)
    assert [argmax_random(v, valid, rng1) for _ in range(50)] == \
        [argmax_random(v, valid, rng2) for _ in range(50)]


def test_epsilon_greedy_explores_at_rate_epsilon_over_valid_actions():
    v = np.array([5.0, 0, 0, 0, 0, 0, 0, 0])
    valid = np.zeros(8, bool)
    valid[[0, 2, 4, 6]] = True
    rng = np.random.default_rng(1)
    picks = np.array([epsilon_greedy(v, valid, 0.4, rng) for _ in range(20000)])
    assert set(np.unique(picks)) == {0, 2, 4, 6}
    # P(greedy) = 1 − ε + ε/4 = 0.7
    assert abs(np.mean(picks == 0) - 0.7) < 0.015


# -- hippocampus: the count model -----------------------------------------------------------------

def test_transition_probabilities_from_counts():
    w = GridWorld(TEE)
    hc = Hippocampus(w)
    s4, s3 = w.state(4), w.state(3)
    for _ in range(3):
        hc.observe(s4, N, s3, -0.1, False)
    hc.observe(s4, N, s4, -1.0, False)                       # once blocked (a moving obstacle)
    assert hc.transition_probabilities(s4, N) == {s3: 0.75, s4: 0.25}
    assert hc.transition_probabilities(s4, E) == {}
    assert hc.r_hat[s4, N] == pytest.approx(0.75 * -0.1 + 0.25 * -1.0)
    assert hc.predicted_table()[s4, N] == s3
    assert hc.n_experienced == 1 and hc.exp_pair[0] == s4 * 8 + N


def test_expected_backup_weights_next_state_values_by_p():
    w = GridWorld(TEE)
    hc = Hippocampus(w)
    s4, s3 = w.state(4), w.state(3)
    Q = initial_values(w.choosable)
    Q[s3] = np.where(w.choosable[s3], [2.0, -9, 0, -9, 1.0, -9, 0.5, -9], -np.inf)
    Q[s4, N] = 4.0
    for _ in range(3):
        hc.observe(s4, N, s3, -0.1, False)
    hc.observe(s4, N, s4, -1.0, False)
    got = expected_max_next(s4, N, hc.counts, hc.total, hc.best_slot, hc.multi, hc.done, w.succ, Q)
    assert got == pytest.approx(0.75 * 2.0 + 0.25 * 4.0)
    hc.observe(s3, N, w.state(1), -0.1, True)               # a terminal outcome counts 0
    got = expected_max_next(s3, N, hc.counts, hc.total, hc.best_slot, hc.multi, hc.done, w.succ, Q)
    assert got == 0.0


def _open_room(side):
    rows = ["#" * side] + ["#" + "." * (side - 2) + "#" for _ in range(side - 2)] + ["#" * side]
    rows[1] = "#S" + rows[1][2:]
    return GridWorld("\n".join(rows))


def _model_bytes(hc):
    return sum(a.nbytes for a in (hc.counts, hc.total, hc.best_slot, hc.multi, hc.reward,
                                  hc.done, hc.r_hat, hc.exp_pair))


def test_model_memory_is_states_times_actions():
    small, big = _open_room(12), _open_room(100)
    hs, hb = Hippocampus(small), Hippocampus(big)
    assert hb.counts.shape == (big.n_states, 8, 9)
    # bytes per state do not grow with the maze: O(S × A), not O(S² × A)
    assert _model_bytes(hs) / small.n_states == _model_bytes(hb) / big.n_states
    assert _model_bytes(hb) < 12e6                                # a 100 × 100 maze: ~11 MB


def test_place_cells_read_out_and_decode():
    w = GridWorld(TEE)
    hc = Hippocampus(w, place_field_sigma=0.5, silenced=np.array([0, 0, 1, 0, 0], bool))
    act = hc.activity([4, -1])
    assert act.shape == (2, 5)
    assert act[0, 4] == 1.0 and act[0, 3] == pytest.approx(math.exp(-1 / 0.5))
    assert act[0, 2] == 0.0 and np.all(act[1] == 0)       # silenced cell; no position
    xy = hc.decode(hc.activity([0, 1, 3]))
    np.testing.assert_allclose(xy[1], [2.0, 1.0], atol=0.3)     # near its own field centre
    assert np.isnan(hc.decode(act[1:])).all()


# -- hippocampus: the forward sweep ---------------------------------------------------------------

def _tee_with_model():
    """A hand-set Q table and model on the T maze (goal A terminal)."""
    w = GridWorld(TEE)
    hc = Hippocampus(w)
    c = {i: w.state(i) for i in range(5)}
    for a, nxt in ((N, 3), (E, 4), (S, 4), (W, 4)):
        hc.observe(c[4], a, c[nxt], 0.0, False)
    for a, nxt in ((N, 1), (S, 4), (E, 3), (W, 3)):
        hc.observe(c[3], a, c[nxt], 0.0, False)
    hc.observe(c[1], W, c[0], 10.0, True)
    for a, nxt in ((E, 2), (S, 3), (N, 1), (SE, 1), (SW, 1)):
        hc.observe(c[1], a, c[nxt], 0.0, False)
    Q = initial_values(w.choosable)
    Q[c[4], [N, E, S, W]] = [1.0, -1.0, -1.5, -2.0]
    Q[c[3], [N, E, S, W]] = [2.0, -1.0, 0.5, -1.0]
    Q[c[1], [N, E, S, W, SE, SW]] = [-1.0, 3.0, 0.2, 5.0, -1.0, -1.0]
    return w, hc, Q, c


def test_sweep_stops_at_depth_one_when_certain():
    w, hc, Q, c = _tee_with_model()
    out = hc.sweep(c[4], Q, LITERAL, max_depth=8, sweep_gamma=0.5, beta=1.0,
                   sweep_cert_thr=0.2)
    e = math.exp
    cert = (1 - e(-2)) / (1 + e(-2) + e(-2.5) + e(-3))
    assert out["depth"] == 1
    assert out["cert_first"] == pytest.approx(cert) == pytest.approx(out["cert"])
    np.testing.assert_allclose(out["sums"][[N, E, S, W]], [1.0, -1.0, -1.5, -2.0])


def test_sweep_to_depth_three_by_hand():
    """Depth j adds γ^(j−1)·max_{a ≠ reverse} Q(s_i^(j−1), a) along each branch."""
    w, hc, Q, c = _tee_with_model()
    out = hc.sweep(c[4], Q, LITERAL, max_depth=3, sweep_gamma=0.5, beta=1.0,
                   sweep_cert_thr=0.99)
    # N: c4 -N-> c3 (+0.5·Q[c3,N]=1) -N-> c1 (+0.25·Q[c1,W]=1.25) -W-> A (terminal)
    # E: collides (stays c4); not reversing (W): N (+0.5·1) -> c3; then N (+0.25·2) -> c1
    # S: stays c4; excluding N: E (+0.5·−1) stays c4; excluding W: N (+0.25·1) -> c3
    # W: stays c4; excluding E: N (+0.5·1) -> c3; N (+0.25·2) -> c1
    expected = {N: 1 + 1 + 1.25, E: -1 + 0.5 + 0.5, S: -1.5 - 0.5 + 0.25, W: -2 + 0.5 + 0.5}
    for a, v in expected.items():
        assert out["sums"][a] == pytest.approx(v), ACTIONS[a]
    assert out["depth"] == 3
    vals = np.array(list(expected.values()))
    p = softmax(vals, 1.0)
    p.sort()
    assert out["cert"] == pytest.approx(p[-1] - p[-2])
    np.testing.assert_array_equal(out["branch"][N], [c[3], c[1], c[0]])
    np.testing.assert_array_equal(out["branch"][S], [c[4], c[4], c[3]])
    assert np.all(out["branch"][NE] == -1)                    # not a branch (corner rule)


def test_absorbing_terminal_branch_keeps_its_value_and_wins():
    """Beyond the goal a branch adds its last step's value again; "stop" adds nothing."""
    w, hc, Q, c = _tee_with_model()
    kw = dict(max_depth=4, sweep_gamma=0.5, beta=1.0, sweep_cert_thr=0.99)
    out = hc.sweep(c[4], Q, LITERAL, **kw)
    assert out["sums"][N] == pytest.approx(3.25 + 0.125 * 5.0)
    assert out["sums"][E] == pytest.approx(0.0 + 0.125 * 5.0)   # E reaches c1 then goes W
    assert out["branch"][N][3] == c[0]                           # stays in A
    stop = hc.sweep(c[4], Q, LITERAL, sweep_branch_end="stop", **kw)
    assert stop["sums"][N] == pytest.approx(3.25)


def test_branch_through_the_goal_beats_a_detour_that_keeps_adding():
    """Corridor with the goal two steps ahead and positive values everywhere (the pitfall)."""
    w = GridWorld("#######\n#S.G..#\n#######")
    hc = Hippocampus(w)
    s = {x: w.state(w.cell((x, 1))) for x in range(1, 6)}
    for x in range(1, 6):
        if x + 1 <= 5:
            hc.observe(s[x], E, s[x + 1], 10.0 if x + 1 == 3 else 1.0, x + 1 == 3)
        hc.observe(s[x], W, s[max(x - 1, 1)], 1.0, False)     # x = 1: bumps the wall
        for a in (N, S):
            hc.observe(s[x], a, s[x], 1.0, False)
    Q = initial_values(w.choosable)
    for x in range(1, 6):
        Q[s[x], [N, E, S, W]] = [4.0, 4.0, 4.0, 4.0]
    Q[s[2], E] = 10.0
    Q[s[1], E] = 9.0
    Q[s[1], W] = 4.5                 # bumping the wall looks good and keeps growing
    kw = dict(max_depth=6, sweep_gamma=0.9, beta=1.0, sweep_cert_thr=0.99, gate=False)
    good = hc.sweep(s[1], Q, LITERAL, **kw)
    assert np.argmax(good["sums"]) == E
    bad = hc.sweep(s[1], Q, LITERAL, sweep_branch_end="stop", **kw)
    assert np.argmax(bad["sums"]) != E


def test_untried_branch_stops_growing():
    w, hc, Q, c = _tee_with_model()
    hc2 = Hippocampus(w)                                         # a model that knows nothing
    out = hc2.sweep(c[4], Q, LITERAL, max_depth=8, sweep_gamma=0.5, beta=1.0,
                    sweep_cert_thr=0.99)
    assert out["depth"] == 1
    assert np.all(out["branch"] == -1)


def test_lookahead_branch_value_is_the_models_n_step_return():
    """sweep_value = "lookahead": Σ_j γ^(j−1)·r̂ along the branch + γ^(d−1)·Q at its last step."""
    w, hc, Q, c = _tee_with_model()          # rewards 0 except entering A (10)
    kw = dict(sweep_gamma=0.5, beta=1.0, sweep_cert_thr=0.99, sweep_value="lookahead")
    out = hc.sweep(c[4], Q, LITERAL, max_depth=3, **kw)
    expected = {N: 0 + 0.25 * 5.0, E: 0.25 * 2.0, S: 0.25 * 1.0, W: 0.25 * 2.0}
    for a, v in expected.items():
        assert out["sums"][a] == pytest.approx(v), ACTIONS[a]
    deeper = hc.sweep(c[4], Q, LITERAL, max_depth=4, **kw)
    assert deeper["sums"][N] == pytest.approx(1.25)          # ended in A: keeps its value
    assert deeper["sums"][E] == pytest.approx(0.125 * 5.0)


def test_learned_model_scored_against_the_true_transition_table():
    from hcvstr import Rat
    w = GridWorld(TEE)
    rat = Rat(w, "vte-dyna-q", rng=np.random.default_rng(0))
    assert np.isnan(rat.hippocampus.model_accuracy())          # nothing experienced yet
    rat.train(20, goal="A")
    assert rat.hippocampus.model_accuracy() == 1.0              # a static maze: every pair right
