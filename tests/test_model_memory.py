"""The transition model's bounded memory (``model_memory`` = M): exact counts on hand-made
sequences, and a rat that believes a newly blocked corridor after a few bumps."""

from __future__ import annotations

import numpy as np
import pytest

from hcvstr import AgentParams, GridWorld
from hcvstr.cohort import run_protocol
from hcvstr.hippocampus import Hippocampus
from hcvstr.protocol import parse_protocol
from hcvstr.rat import Rat
from hcvstr.worlds import ACTION_SLOT, STAY_SLOT
from tests.test_protocol_keys import DETOUR

E = 2
CORRIDOR = """\
#####
#S.A#
#####"""


def _pair(memory):
    w = GridWorld(CORRIDOR)
    h = Hippocampus(w, model_memory=memory)
    return h, w.state(w.cell("S")), w.state(w.cell((2, 1)))


def test_unbounded_counts_need_as_many_bumps_as_passages():
    h, s, s2 = _pair(0)
    for _ in range(3):
        h.observe(s, E, s2, -0.1, False)
    for _ in range(3):
        h.observe(s, E, s, -1.0, False)
    fwd = ACTION_SLOT[E]
    assert h.total[s, E] == 6
    assert h.counts[s, E, fwd] == 3 and h.counts[s, E, STAY_SLOT] == 3
    assert h.best_slot[s, E] == fwd          # a tie keeps the old belief
    assert h.r_hat[s, E] == pytest.approx(-0.55)


def test_memory_two_forgets_the_old_outcome_after_two_bumps():
    h, s, s2 = _pair(2)
    fwd = ACTION_SLOT[E]
    for _ in range(3):
        h.observe(s, E, s2, -0.1, False)
    assert h.total[s, E] == 2 and h.counts[s, E, fwd] == 2 and not h.multi[s, E]
    h.observe(s, E, s, -1.0, False)             # one bump: one passage forgotten
    assert list(h.counts[s, E, [fwd, STAY_SLOT]]) == [1, 1]
    assert h.best_slot[s, E] == fwd and h.multi[s, E]
    assert h.r_hat[s, E] == pytest.approx(-0.55)
    h.observe(s, E, s, -1.0, False)             # two: the corridor is believed blocked
    assert list(h.counts[s, E, [fwd, STAY_SLOT]]) == [0, 2]
    assert h.best_slot[s, E] == STAY_SLOT and not h.multi[s, E]
    assert h.r_hat[s, E] == -1.0
    assert h.transition_probabilities(s, E) == {s: 1.0}


def test_memory_one_is_the_last_outcome_model():
    h, s, s2 = _pair(1)
    h.observe(s, E, s2, -0.1, False)
    h.observe(s, E, s, -1.0, False)
    assert h.transition_probabilities(s, E) == {s: 1.0} and h.r_hat[s, E] == -1.0
    h.observe(s, E, s2, -0.1, False)
    assert h.transition_probabilities(s, E) == {s2: 1.0} and h.r_hat[s, E] == -0.1
    assert h.n_experienced == 1                   # the store holds the pair once


def _detour(memory, subjects=8):
    """The mini detour of tests/test_protocol_keys.py, 40 training trials, sham rats only."""
    text = DETOUR.replace("[cohort]\nsubjects = 2", f"[cohort]\nsubjects = {subjects}")
    text = text.replace('[[groups]]\nname = "sham"',
                        f'[agent]\nmodel_memory = {memory}\nplan_cadence = "per-step"\n\n'
                        '[[groups]]\nname = "sham"', 1)
    text = text.replace('episodes = 10\ngoal = "A"\n\n[[phases]]\nname = "test"',
                        'episodes = 40\ngoal = "A"\n\n[[phases]]\nname = "test"')
    text = text.split('[[groups]]\nname = "post-lesion"')[0] + "[cohort]" + \
        text.split("[cohort]")[1]
    ds = run_protocol(parse_protocol(text, source="detour.toml"))
    return ds.collisions.values[:, ds.phase.values == "test"]


def test_a_bounded_memory_meets_a_new_block_with_fewer_bumps():
    # Seeded (cohort seed 1, 8 rats). Measured: first test trial 34.8 collisions with unbounded
    # counts, 9.5 with M = 4 (and planning after every step in both). Tolerance: M = 4 must
    # at least halve the unbounded model's bumps in the first test trial.
    unbounded, bounded = _detour(0), _detour(4)
    assert bounded[:, 0].mean() < 0.5 * unbounded[:, 0].mean()


def test_memory_zero_is_the_default_count_model():
    from hcvstr.params import AgentParams
    assert AgentParams().model_memory == 0
    assert AgentParams.paper_literal().model_memory == 0


# -- the compact copy the replay reads (pred_next, pred_reward) follows the model -----------------

def _derived(h):
    """pred_next / pred_reward as defined from the full model, where a pair was tried."""
    tried = h.total > 0
    b = np.maximum(h.best_slot, 0)
    s = np.arange(h.total.shape[0])[:, None]
    a = np.arange(8)[None, :]
    nxt = np.where(h.multi, -2, np.where(h.done[s, a, b], -1, h.world.succ[s, b]))
    return tried, nxt, h.reward[s, a, b]


def _assert_copy_exact(h):
    tried, nxt, r = _derived(h)
    np.testing.assert_array_equal(h.pred_next[tried], nxt[tried])
    np.testing.assert_array_equal(h.pred_reward[tried], r[tried])


def test_the_compact_copy_follows_encode_forget_and_silence_exactly():
    h, s, s2 = _pair(1)                       # M = 1: the last outcome only
    h.observe(s, E, s2, -0.1, False)
    assert (h.pred_next[s, E], h.pred_reward[s, E]) == (s2, -0.1)
    h.observe(s, E, s, -1.0, False)           # bumped: the passage is forgotten
    assert (h.pred_next[s, E], h.pred_reward[s, E]) == (s, -1.0)
    h2, s, s2 = _pair(0)
    h2.observe(s, E, s2, -0.1, False)
    h2.observe(s, E, s, -1.0, False)          # two outcomes held: the replay reads the counts
    assert h2.pred_next[s, E] == -2
    a_state = h2.world.state(h2.world.cell("A"))
    h2.observe(s2, E, a_state, 10.0, True)    # ends the episode
    assert (h2.pred_next[s2, E], h2.pred_reward[s2, E]) == (-1, 10.0)
    _assert_copy_exact(h2)
    silenced = np.zeros(h2.world.n_cells, dtype=bool)
    silenced[h2.world.cell((2, 1))] = True    # the passage's cell: (s, E) keeps only the bump
    h2.silence(silenced)
    assert (h2.pred_next[s, E], h2.pred_reward[s, E]) == (s, -1.0)
    _assert_copy_exact(h2)


@pytest.mark.parametrize("memory", [0, 2])
@pytest.mark.parametrize("preset", ["dyna-q", "vte-dyna-q"])
def test_compiled_runs_keep_the_compact_copy_equal_to_the_model(preset, memory):
    """Moving obstacles (several outcomes per pair), bounded memory, a lesion from mid-run."""
    w = GridWorld("##########\n#S.......#\n#........#\n#........#\n#......G.#\n##########",
                  rewards={"max_steps": 60},
                  movers=[{"size": [1, 1], "track": [[3, 2], [7, 2]], "speed": 0.5}])
    rat = Rat(w, preset, AgentParams(model_memory=memory), {"hippocampus": 0.3},
              rng=np.random.default_rng(5), lesion_active=False)
    rat.train(20, "G")
    assert rat.hippocampus.multi.any()
    _assert_copy_exact(rat.hippocampus)
    rat.activate_lesion()
    _assert_copy_exact(rat.hippocampus)
    rat.train(10, "G")
    _assert_copy_exact(rat.hippocampus)
