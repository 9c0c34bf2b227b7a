"""Run every preset through a matrix of short experiments, for ``test_memory_safety.py``.

Meant to run in its own process with ``NUMBA_BOUNDSCHECK=1`` (and a ``NUMBA_CACHE_DIR`` of its
own, so that the bounds-checked machine code never lands in the normal cache): every array
index of the compiled loops is then checked, and an index out of range raises ``IndexError``
instead of reading or writing beside the array. numba's check lets a negative index wrap
around first (``x[-1]`` is the last element), so a slip that indexes with a ``-1`` sentinel
(an untried pair's ``best_slot``, a wall's ``succ``) would still pass; unless
``--allow-wraparound`` is given, the compiler's index fix-up is replaced before anything is
compiled, so that every negative index is out of range too (hcvstr's compiled code never
indexes from the end on purpose).

The matrix: every preset × {the default parameters, every choice flipped} × {8, 4 moves} ×
{a static maze, a maze with a moving obstacle, a phase that changes the layout} ×
``model_memory`` {0, 1, 2} × {no lesion, a hippocampal lesion of half and of all the place
cells, a ventral-striatum lesion, a dorsal-striatum lesion, each also from the second phase}
(the flipped parameters with no lesion, half the place cells and the ventral striatum only):
one protocol per (moves, maze, memory), one group per (preset, parameters, lesion), one rat
each, two phases of five episodes of up to 150 steps (the second cued, single-choice trials, in
the static and moving mazes), the first episode of each phase recorded step by step. The runs
take seconds; compiling the loops under the check is the cost. The machine code compiled with
negative indices refused differs from numba's own check: give each its own cache directory.

Prints one line per failed combination (and per loop compiled for more than one signature)
and ``checked N runs``; exit status 1 if any failed.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

MAZE = """
########
#A....G#
#.##.#.#
#......#
#...S..#
########
"""
#: The second phase's layout in the ``layout`` maze: the middle passage closed.
CLOSED = """
########
#A....G#
#.####.#
#......#
#...S..#
########
"""
MOVER = """
[[maze.movers]]
size = [1, 1]
track = [[1, 3], [6, 3]]
speed = 0.5
"""
#: Every choice of AgentParams away from its default (and a per-step cadence, a shallow sweep).
FLIPPED = {"sweep_successor": '"sample"', "sweep_branch_end": '"stop"', "sweep_value": '"q-sum"',
           "certainty_form": '"margin"', "beta_scale": '"fixed"', "sweep_terminal": '"cached"',
           "volatility_tau": "0.0", "replay_backup": '"sample"', "certain_choice": '"greedy"',
           "vstr_lesion": '"stop-rule"', "vte_measure": '"sweep"', "plan_cadence": '"per-step"',
           "max_depth": "3", "n_plan": "3", "replay_order": '"prioritised"',
           "replay_nearness": '"discounted"'}
#: The lesions the flipped parameters meet (the ventral-striatum lesion reads ``vstr_lesion``).
FLIPPED_LESIONS = ("none", "hc-half", "vstr")
LESIONS = {"none": None, "hc-half": "{ hippocampus = 0.5 }", "hc-all": "{ hippocampus = 1.0 }",
           "vstr": "{ ventral_striatum = true }", "dstr": "{ dorsal_striatum = true }"}


def protocol_text(presets, moves: int, maze: str, memory: int) -> str:
    """One protocol of the matrix: a group per (preset, parameters, lesion, when)."""
    second = ('cued_goals = ["A", "G"]\ntrial_ends = "at-choice"\n' if maze != "layout"
              else f'goal = "G"\nlayout = """{CLOSED}"""\n')
    lines = [f'[protocol]\nname = "bounds-{moves}-{maze}-{memory}"\n',
             f'[maze]\nlayout = """{MAZE}"""\nmoves = {moves}\nmax_steps = 150\n',
             MOVER if maze == "movers" else "",
             f"[agent]\nn_plan = 2\nmodel_memory = {memory}\n",
             '[[phases]]\nname = "a"\nepisodes = 5\ngoal = "G"\n',
             f'[[phases]]\nname = "b"\nepisodes = 5\n{second}',
             "[record]\nepisodes = [0, 5]\n", "[cohort]\nsubjects = 1\nseed = 3\n"]
    when = [(k, False) for k in LESIONS] + [(k, True) for k in LESIONS if LESIONS[k]]
    groups = [(preset, flipped, lesion, from_b) for preset in presets
              for flipped in (False, True) for lesion, from_b in when
              if not flipped or lesion in FLIPPED_LESIONS]
    for preset, flipped, lesion, from_b in groups:
        agent = {"algorithm": f'"{preset}"', **(FLIPPED if flipped else {})}
        lines.append(f'[[groups]]\nname = "{preset}{"-flipped" if flipped else ""}-{lesion}'
                     f'{"-from-b" if from_b else ""}"\n'
                     f"agent = {{ {', '.join(f'{k} = {v}' for k, v in agent.items())} }}\n")
        if LESIONS[lesion]:
            lines.append(f"lesion = {LESIONS[lesion]}\n")
        if from_b:
            lines.append('lesion_from = "b"\n')
    return "\n".join(lines)


def strict_negative_indices() -> bool:
    """Make numba's bounds check refuse negative indices (no wraparound); False if it cannot.

    Replaces ``numba.np.arrayobj.fix_integer_index``, which basic indexing calls on every
    integer index before the bounds check, by a version that only casts the index.
    """
    try:
        from numba.core import types
        from numba.np import arrayobj
    except ImportError:
        return False
    if not callable(getattr(arrayobj, "fix_integer_index", None)):
        return False

    def no_wraparound(context, builder, idxty, idx, size):
        return context.cast(builder, idx, idxty, types.intp if idxty.signed else types.uintp)

    arrayobj.fix_integer_index = no_wraparound
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--allow-wraparound", action="store_true",
                    help="numba's own check: negative indices wrap around before it")
    ap.add_argument("--presets", nargs="*", help="a subset of the presets (default: all)")
    args = ap.parse_args(argv)
    from numba.core import config

    if not config.BOUNDSCHECK:
        print("NUMBA_BOUNDSCHECK=1 is not set: nothing would be checked", file=sys.stderr)
        return 2
    strict = not args.allow_wraparound and strict_negative_indices()
    from hcvstr.protocol import parse_protocol
    from hcvstr.rat import PRESETS
    from hcvstr.task import run_subject

    presets = args.presets or list(PRESETS)
    started = time.perf_counter()
    runs, failed = 0, []
    for moves, maze, memory in itertools.product((8, 4), ("static", "movers", "layout"),
                                                 (0, 1, 2)):
        p = parse_protocol(protocol_text(presets, moves, maze, memory),
                           source=f"bounds-{moves}-{maze}-{memory}")
        for g, spec in enumerate(p.groups):
            runs += 1
            try:
                run_subject(p, g, 0)
            except (IndexError, AssertionError) as err:
                failed.append(f"moves {moves}, maze {maze}, model_memory {memory}, "
                              f"group {spec.name}: {type(err).__name__}: {err}")
                print(failed[-1], flush=True)
    # Compiled here from an empty cache, each loop must have been compiled for one signature:
    # a second one (a literal argument typed on the way, say) doubles the first compilation.
    from hcvstr import rat
    for name in ("run_block", "run_episode", "run_block_habit", "run_episode_habit"):
        signatures = getattr(rat, name).signatures
        if len(signatures) != 1:
            failed.append(f"{name} compiled for {len(signatures)} signatures, expected 1: "
                          f"{signatures}")
            print(failed[-1], flush=True)
    print(f"checked {runs} runs ({'no wraparound' if strict else 'numba wraparound'}) in "
          f"{time.perf_counter() - started:.0f} s; {len(failed)} failed", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
