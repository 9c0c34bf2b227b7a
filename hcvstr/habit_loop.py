"""The compiled episode loop of the presets that decide on cached values, without a sweep.

``sarsa``, ``q-learning``, ``dyna-q`` and ``no-sweep`` choose ε-greedy on V(s_t, ·) (Algorithm 1
with sweep depth 0). Their loop is :func:`run_block_cached`: the same step as
:func:`hcvstr.rat.run_episode` (the same helpers of every brain area, in the same order, drawing
the same numbers from the generator), so a run is bit-identical through either loop, but without
the sweep's machinery, and with each mechanism only where a preset reads it:

- the hippocampal model is encoded only when something reads it (``encodes``: Dyna replay, the
  model-based backup of ``no-sweep``); SARSA and Q-learning never read it, so their rat's
  :class:`~hcvstr.hippocampus.Hippocampus` stays empty;
- the ventral striatum's certainty is computed at every decision, because every decision feeds
  the per-episode ``certainty_mean`` and ``deliberation_fraction``, but cheaply and exactly
  (:func:`~hcvstr.ventral_striatum.certainty` skips the exponentials it knows);
- the per-step record is written only in a recorded episode, the events only in choice cells.

:class:`hcvstr.rat.Rat` runs this loop for the presets of
:data:`~hcvstr.rat.CACHED_LOOP_PRESETS` when its wiring allows (``Rat.cached_loop``: no sweep,
dorsal striatum intact). Both loops are compiled with copy propagation
(:mod:`hcvstr._pipeline`). A mechanism added to :func:`hcvstr.rat.run_episode` must be added here
too before a preset that uses it joins ``CACHED_LOOP_PRESETS``.
"""

from __future__ import annotations

# framework
import numpy as np
from numba import njit

# hcvstr
from ._pipeline import Propagating
from .dorsal_striatum import choose, complete_sarsa, learn, learn_model_based, uses_model_backup
from .hippocampus import encode, forget, predict, replay, replay_full, volatility_update
from .ventral_striatum import certainty, deliberates, effective_beta, scale_update
from .worlds import (
    ACTION_SLOT,
    DX,
    DY,
    STAY_SLOT,
    choosable_now,
    resolve_move,
    step_reward,
    world_step,
)

__all__ = ["run_block_cached", "run_episode_cached"]

_SQRT2 = np.sqrt(2.0)


@njit(cache=True, pipeline_class=Propagating)
def run_episode_cached(maze, movers, rewards, phi, terminal_r, start_cell, context, goal_cell,
                       values, model, st, encodes, epsilon, rng, record, rec, ev0, out):
    """One episode without a sweep; the arguments as :func:`hcvstr.rat.run_episode`'s.

    ``encodes``: whether the hippocampal model is encoded (something reads it). The summary
    indices of ``out`` are :mod:`hcvstr.rat`'s ``S_*``.
    """
    cell_x, cell_y, cell_of, choosable_cell, succ, n_cells, place_id, choice_cells = maze
    mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off, mv_dir, mv_acc, occ = movers
    Q, V, scale = values
    counts, total, best_slot, multi, reward_m, done_m, r_hat, exp_pair, n_exp, alive_cell, \
        last_seen, vol, pred_next, pred_reward = model
    rec_state = rec.state
    rec_action = rec.action
    rec_reward = rec.reward
    rec_depth = rec.depth
    rec_cert1 = rec.certainty_first
    rec_cert = rec.certainty
    rec_collided = rec.collided
    rec_branch = rec.branch_states
    ev_step = rec.ev_step
    ev_cell = rec.ev_cell
    ev_depth = rec.ev_depth
    ev_cert1 = rec.ev_certainty_first
    ev_cert = rec.ev_certainty
    ev_action = rec.ev_action
    ev_vte = rec.ev_vte
    max_steps = rewards.max_steps
    rate = st.scale_rate
    has_movers = mv_len.shape[0] > 0
    valid = np.zeros(8, dtype=np.bool_)
    sums = np.zeros(8)
    offset = context * n_cells
    cell = start_cell
    s = offset + cell
    ret = 0.0
    collisions = 0
    path = 0.0
    cert_sum = 0.0
    n_cert = 0
    n_ev = 0
    n_delib = 0
    first_place = -1
    reached = False
    steps = 0
    pending = False          # SARSA: the last transition waits for the next action
    ps = 0
    pa = 0
    pr = 0.0
    for t in range(max_steps + 1):
        if t == max_steps and not pending:
            break
        # -- Algorithm 1 at depth 0: ε-greedy on V(s_t, ·), its certainty recorded ---------------
        beta = st.beta
        if st.beta_td:
            beta = effective_beta(st.beta, scale, st.scale_floor, True)
        if has_movers:
            choosable_now(cell, choosable_cell, cell_x, cell_y, occ, valid)
        else:
            for i in range(8):
                valid[i] = choosable_cell[cell, i]
        for i in range(8):
            sums[i] = V[s, i]
        c = certainty(sums, valid, beta, st.cert_form) if st.vstr_on else np.nan
        a = choose(sums, valid, False, epsilon, rng)
        if pending:
            delta = complete_sarsa(Q, ps, pa, pr, s, a, st)
            if st.beta_td:
                scale_update(scale, delta, pr, rate)
            pending = False
        if t == max_steps:
            break            # cut off: that decision only completed SARSA's last update
        delib = deliberates(c, 0, st.vstr_on, st.sweep_cert_thr, st.vte_sweep)
        if not np.isnan(c):
            cert_sum += c
            n_cert += 1
        if delib:
            n_delib += 1
        if choice_cells[cell]:
            i = ev0 + n_ev
            ev_step[i] = t
            ev_cell[i] = cell
            ev_depth[i] = 0
            ev_cert1[i] = c
            ev_cert[i] = c
            ev_action[i] = a
            ev_vte[i] = delib
            n_ev += 1
        # -- the world: obstacles move, the move is resolved, the reward given ------------------
        if has_movers:
            new_cell, hit, r, done = world_step(cell, a, cell_x, cell_y, cell_of, mv_origin,
                                                mv_unit, mv_len, mv_size, mv_speed, mv_off,
                                                mv_dir, mv_acc, occ, phi, terminal_r, rewards)
        else:                # world_step without obstacles to move: its two other parts
            new_cell, hit = resolve_move(cell, a, cell_x, cell_y, cell_of, occ)
            r, done = step_reward(cell, new_cell, hit, phi, terminal_r, rewards)
        if record:
            rec_state[t] = s
            rec_action[t] = a
            rec_depth[t] = 0
            rec_cert1[t] = c
            rec_cert[t] = c
            rec_reward[t] = r
            rec_collided[t] = hit
            rec_branch[t] = -1
        s2 = offset + new_cell
        ret += r
        if hit:
            collisions += 1
        elif DX[a] != 0 and DY[a] != 0:
            path += _SQRT2
        else:
            path += 1.0
        if first_place < 0 and not hit and place_id[new_cell] >= 0 and new_cell != start_cell:
            first_place = place_id[new_cell]          # entered: not bumped in, not the start
        steps = t + 1
        # -- hippocampus: encode the transition, if anything reads the model --------------------
        if encodes:
            k = STAY_SLOT if hit else ACTION_SLOT[a]
            encoded = encode(s, a, k, r, done, cell, new_cell, counts, total, best_slot, multi,
                             reward_m, done_m, r_hat, exp_pair, n_exp, alive_cell)
            if st.model_memory > 0 and encoded:
                forget(s, a, k, counts, total, best_slot, multi, reward_m, r_hat,
                       st.model_memory)
            if encoded:
                predict(s, a, succ, best_slot, multi, reward_m, done_m, pred_next, pred_reward)
            if st.volatile:
                if encoded:
                    volatility_update(s, a, r, done, last_seen, vol, rate)
                vol[0] += 1.0              # the model's clock: real steps
        # -- dorsal striatum: learn ----------------------------------------------------------------
        if uses_model_backup(s, a, multi, st):
            delta = learn_model_based(Q, s, a, r, succ, counts, total, best_slot, multi,
                                      done_m, st)
            if st.beta_td:
                scale_update(scale, delta, r, rate)
        else:
            defer, delta = learn(Q, s, a, r, done, s2, st)
            if defer:
                pending = True
                ps = s
                pa = a
                pr = r
            elif st.beta_td:
                scale_update(scale, delta, r, rate)
        if st.plan_per_step:
            if st.full_backup:
                replay_full(st.n_plan, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                            pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau,
                            st.replay_alpha, st.gamma, rng)
            else:
                replay(st.n_plan, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                       pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau,
                       st.replay_alpha, st.gamma, rng)
        cell = new_cell
        s = s2
        if done:
            reached = new_cell == goal_cell
            break
    if st.plan_per_episode or (st.plan_after_goal and reached):
        if st.full_backup:
            replay_full(st.n_plan * steps, Q, succ, counts, total, best_slot, multi, reward_m,
                        done_m, pred_next, pred_reward, exp_pair, n_exp, last_seen, vol,
                        st.vol_tau, st.replay_alpha, st.gamma, rng)
        else:
            replay(st.n_plan * steps, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                   pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau,
                   st.replay_alpha, st.gamma, rng)
    out[0] = steps
    out[1] = 1.0 if reached else 0.0
    out[2] = ret
    out[3] = collisions
    out[4] = path
    out[5] = 0.0
    out[6] = cert_sum
    out[7] = n_cert
    out[8] = n_ev
    out[9] = first_place
    out[10] = cell
    out[11] = n_delib


@njit(cache=True, pipeline_class=Propagating)
def run_block_cached(maze, movers, rewards, phi_tab, term_tab, table, start_cells, contexts,
                     goal_cells, values, model, st, encodes, epsilons, rng, record, rec,
                     summaries):
    """Consecutive episodes in one compiled call, as :func:`hcvstr.rat.run_block`."""
    n_ev = 0
    cap = rec.ev_step.shape[0]
    for e in range(start_cells.shape[0]):
        if n_ev + rewards.max_steps > cap:
            return e, n_ev
        g = table[e]
        run_episode_cached(maze, movers, rewards, phi_tab[g], term_tab[g], start_cells[e],
                           contexts[e], goal_cells[e], values, model, st, encodes, epsilons[e],
                           rng, record and e == 0, rec, n_ev, summaries[e])
        n_ev += np.int64(summaries[e, 8])
    return start_cells.shape[0], n_ev
