"""Parameters as data, and the one error type that user input raises.

Every model and world parameter is a field of a frozen dataclass whose metadata holds the paper's
symbol, the units, a one-line meaning, a correct example, the brain area that reads it and which
presets read it. The same metadata drives validation (:func:`from_mapping`), the unknown-key
"did you mean" message, the warning for a parameter the chosen preset never reads
(:mod:`hcvstr.readers`), and the parameter tables in ``docs/model.md``, which are generated from
it.

**Where a rat's parameter values come from** is one rule, :func:`effective_params`: the value
the user gave, else the preset's own default (:attr:`hcvstr.rat.Preset.defaults`), else the
:class:`AgentParams` default. *Given* means a key of a mapping (a protocol's ``[agent]`` table
merged with a group's ``agent = {...}``, or ``Rat(..., params={...})``) or a keyword passed to
``AgentParams(...)`` (:attr:`AgentParams.given`), also when the value equals a default.

Examples
--------
>>> from hcvstr.params import AgentParams, from_mapping
>>> p = from_mapping(AgentParams, {"alpha": 0.2, "max_depth": 6}, source="my.toml")
>>> p.alpha, p.max_depth
(0.2, 6)
"""

from __future__ import annotations

# basic
import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, TypeVar

__all__ = [
    "ConfigError",
    "HcvstrWarning",
    "UnreadParameterWarning",
    "AREAS",
    "READ_BY",
    "REMOVED",
    "AgentParams",
    "RewardParams",
    "Settings",
    "from_mapping",
    "effective_params",
    "describe",
    "did_you_mean",
]


class ConfigError(ValueError):
    """Bad user input: one line naming the source, the key and what was expected.

    The command-line interface prints ``str(error)`` alone and exits with status 2, so the
    message must stand on its own: ``"<source>: <key>: expected <what>, got <value> (e.g. <ex>)"``.
    """


class HcvstrWarning(UserWarning):
    """Base class of every warning hcvstr issues (filter them all with this class)."""


class UnreadParameterWarning(HcvstrWarning):
    """A parameter was set where the chosen preset never reads it, so it has no effect.

    The message names the parameter, its value, the preset and the presets that do read it
    (:func:`hcvstr.readers.unread`). ``hcvstr run --strict`` and ``hcvstr validate --strict``
    make it an error; from Python, ``warnings.simplefilter("error", UnreadParameterWarning)``.
    """


def did_you_mean(word: str, candidates) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest candidate, or an empty string."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


#: The brain areas (and the world) that read parameters, in the order ``docs/model.md`` lists
#: them: the ``area`` entry of every parameter's metadata.
AREAS: dict[str, str] = {
    "hippocampus": "the map: the transition model, its forward sweeps and its replays",
    "ventral striatum": "the critic: the certainty of a decision, the stop rule and VTE",
    "dorsal striatum": "the habit values Q, their updates and the ε-greedy choice",
    "world": "the maze's rewards and episode length ([maze], or a [[phases]] override)",
}

#: Which presets read a parameter: the ``read_by`` entry of every parameter's metadata, one of
#: these mechanisms. :func:`hcvstr.readers.reads` maps a mechanism to the presets that have it
#: (from the fields of :class:`hcvstr.rat.Preset`), and ``tests/test_readers.py`` checks the
#: mapping against the model's behaviour: a parameter changed where it is not read leaves a run
#: bit-identical, and one changed where it is read changes it.
READ_BY: dict[str, str] = {
    "every": "every preset",
    "model": "the presets that read the hippocampal model (a sweep, replay or the model-based "
             "backup); the others only with a dorsal_striatum lesion (their decisions then read "
             "the model's r̂)",
    "model-news": "the presets that sweep or replay (they read the model's reward beliefs)",
    "replay": "the presets that replay (Dyna)",
    "replay-no-bonus": "the presets that replay without Dyna-Q+'s bonus",
    "sweep": "the presets that sweep",
    "sweep-vstr-lesion": "the presets that sweep, with a ventral_striatum lesion",
    "gate": "the presets whose certainty gates the choice (the sweep's, or, for gated-no-sweep "
            "and gated-dyna-q, their own Q(s_t, ·)'s)",
    "bonus": "the presets with Dyna-Q+'s exploration bonus",
}

#: Parameters that no longer exist, with the reason: a protocol or mapping that sets one gets
#: this message (:func:`from_mapping`, :mod:`hcvstr.protocol`) instead of "unknown parameter".
REMOVED: dict[str, str] = {
    "place_field_sigma": "removed: the width of the place fields changed no run "
                         "(only the readout Hippocampus.activity used it, which keeps its own "
                         "place_field_sigma); delete the key, no result depended on it",
}


def _p(default, *, symbol: str, units: str, doc: str, example: str, check: str, area: str,
       read_by: str = "every", note: str = "", **kw):
    """Declare one parameter: default plus the metadata used for docs, validation and warnings.

    ``check`` is a small spec string: ``"float"``, ``"float>0"``, ``"float<0"``,
    ``"float[0,1]"``, ``"float(0,1)"``, ``"float>=0"``, ``"int>=0"``, ``"int>0"``, ``"choice:a|b"``,
    ``"float>0|none"``. ``area`` (a key of :data:`AREAS`) is the brain area that reads the
    parameter, ``read_by`` (a key of :data:`READ_BY`) which presets read it, ``read_when``
    (optional) the values of other parameters without which no preset reads it, ``note`` the
    basis shown in ``docs/model.md`` (``"I"``: our interpretation of a gap in the paper).
    """
    if area not in AREAS or read_by not in READ_BY:
        raise ValueError(f"unknown area {area!r} or read_by {read_by!r}")
    meta = dict(symbol=symbol, units=units, doc=doc, example=example, check=check, area=area,
                read_by=read_by, note=note, **kw)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class AgentParams:
    """Learning and deliberation parameters shared by every agent preset.

    One instance is shared by all presets in a comparison (the paper's "same parameter settings
    for fairness"); a preset decides which mechanisms use which parameter: the metadata of each
    field names the brain area that reads it and the presets that do (``hcvstr params PRESET``,
    :mod:`hcvstr.readers`). :class:`~hcvstr.rat.Rat` warns once per value it is given that its
    preset never reads (:class:`UnreadParameterWarning`; ``Rat(..., warn_unread=False)`` for a
    deliberate shared instance). A field not given to the constructor (:attr:`given`) takes the
    preset's own default where the preset has one (``dyna-q``'s last-outcome model, say), the
    default below otherwise (:func:`effective_params`).

    The Parameters section below is generated from the fields' metadata (:func:`_numpydoc`), as
    are ``docs/model.md``'s tables: each parameter is documented once.

    Notes
    -----
    The default of ``kappa``, Dyna-Q+'s exploration bonus κ (Sutton 1990; Sutton & Barto 2018,
    §8.3), read by the ``dyna-q-plus`` preset only: in planning a modelled reward gains κ·√τ, τ
    the real steps since that (s, a) was last tried. In reward per √step, so it scales with the
    rewards: Sutton & Barto's mazes pay R_goal = 1 with no step cost and are usually run with κ
    = 1e-4 … 1e-3; hcvstr's rewards are ten times theirs (R_goal = 10, R_0 = −0.1 per step,
    R_obs = −1), so their 1e-4 … 1e-3 is 1e-3 … 1e-2 here. The default is the low end, 1e-3: an
    8-move maze has about twice the state-action pairs of their 4-move ones to keep fresh, and
    at 1e-2 (or at their 1e-3 in their units) the bonus out-earns the goal and the rat explores
    for ever (measured in an 11 × 5 room with ε = 0.1: about 280 steps per episode late in
    training, against 19 at 1e-3; in the 30 × 30 benchmark maze 1e-3 converges to 70–80 steps
    against Dyna-Q's 64). 0 leaves Dyna-Q with the untried actions in planning.
    """

    alpha: float = _p(0.1, area="dorsal striatum",
                      symbol="α", units="1", check="float(0,1]", example="0.1",
                      doc="learning rate of every TD update, real and replayed")
    gamma: float = _p(0.97, area="dorsal striatum",
                      symbol="γ", units="1", check="float[0,1)", example="0.97",
                      literal=0.9,
                      doc="discount factor of the value updates (0.97: every baseline learns "
                          "the obstacle mazes, moving obstacles included; 0.9 was the earlier "
                          "default)")
    epsilon_start: float = _p(0.5, area="dorsal striatum", note="I",
                              symbol="ε_0", units="1", check="float[0,1]", example="0.5",
                              doc="exploration probability at the first episode")
    epsilon_final: float = _p(0.01, area="dorsal striatum", note="I",
                              symbol="ε_f", units="1", check="float[0,1]", example="0.01",
                              doc="exploration probability approached at the last episode "
                                  "(ε_K; episode K−1 has ε_f + (ε_0 − ε_f)/K)")
    beta: float = _p(0.5, area="ventral striatum", note="I",
                     symbol="β", units="1/Q", check="float>0", example="0.5",
                     doc="inverse temperature of the ventral-striatal softmax (0.5: chosen by "
                         "the rerun tuning search; 1.0 was the earlier default)")
    max_depth: int = _p(8, area="hippocampus", read_by="sweep", note="I, Stoianov's value",
                        symbol="Max_depth", units="steps", check="int>=0", example="8",
                        doc="deepest forward sweep (0: no sweep, ε-greedy on Q(s_t, ·))")
    sweep_cert_thr: float = _p(0.2, area="ventral striatum", note="I",
                               symbol="SweepCertThr", units="1", check="float[0,1]",
                               example="0.2", doc="certainty p1 − p2 at which a sweep stops")
    sweep_gamma: float | None = _p(None, area="hippocampus", read_by="sweep", note="I",
                                   symbol="γ_j = sweep_gamma^(j−1)", units="1",
                                   check="float[0,1]|none", example="0.9",
                                   doc="base of the depth discount of sweep branch sums; "
                                       "unset: same as gamma")
    sweep_successor: str = _p("most-probable", area="hippocampus", read_by="sweep", note="I",
                              symbol="ŝ = argmax P(s'|s,a)", units="",
                              check="choice:most-probable|sample", example='"most-probable"',
                              doc="how a branch predicts its next state from the counts")
    sweep_branch_end: str = _p("absorbing", area="hippocampus", read_by="sweep", note="I",
                               read_when={"sweep_value": "q-sum"},
                               symbol="", units="", check="choice:absorbing|stop",
                               example='"absorbing"',
                               doc="a branch that ends (goal reached, or a state the model does "
                                   "not know) keeps adding its last step's value, or stops adding")
    sweep_value: str = _p("lookahead", area="hippocampus", read_by="sweep", note="I",
                          symbol="Q_i", units="", check="choice:q-sum|lookahead",
                          example='"lookahead"', literal="q-sum",
                          doc="branch value: the paper's sum of Q along the branch, or the "
                              "model's n-step return (predicted rewards plus the last Q)")
    n_plan: int = _p(20, area="hippocampus", read_by="replay", note="I",
                     symbol="N_plan", units="replays/step", check="int>=0", example="20",
                     doc="Dyna replays per real step of experience")
    plan_cadence: str = _p("auto", area="hippocampus", read_by="replay", note="I",
                           symbol="", units="", example='"per-episode"',
                           check="choice:auto|per-step|per-episode|after-goal",
                           doc="replay after every step, after every episode (n_plan × its "
                               "steps), or only after an episode that reached the goal; auto: "
                               "the preset's own")
    certainty_form: str = _p("entropy", area="ventral striatum", note="I", symbol="cert", units="1",
                             check="choice:margin|entropy", example='"entropy"', literal="margin",
                             doc="certainty of the softmax: p1 − p2 (the paper's, 0 at any tie), "
                                 "or 1 − H(p)/log n (tie-robust)")
    beta_scale: str = _p("td", area="ventral striatum", note="I",
                         symbol="β_eff", units="", check="choice:fixed|td",
                         example='"td"', literal="fixed",
                         doc="β as given (the paper's, in 1/units of Q), or β / max(ū, κ·ρ̄) "
                             "with ū the running mean |TD error| and ρ̄ the running mean |r| "
                             "(scale-free: invariant to the units of reward)")
    td_scale_rate: float = _p(0.05, area="ventral striatum",
                              symbol="η", units="1/step", check="float(0,1]",
                              example="0.05",
                              doc="rate of the running means ū (|δ|), ρ̄ (|r|) over real steps and "
                                  "m̄_T (terminal rewards) over trial ends")
    td_scale_floor: float = _p(0.01, area="ventral striatum", read_when={"beta_scale": "td"},
                               symbol="κ", units="1", check="float>0", example="0.01",
                               doc="floor of ū relative to the reward scale: ū ≥ κ·ρ̄ (keeps β_eff "
                                   "finite once values converge)")
    sweep_terminal: str = _p("model", area="hippocampus", read_by="sweep", note="I",
                             symbol="", units="", check="choice:cached|model",
                             example='"model"', literal="cached",
                             doc="value of a sweep step the model predicts to end the trial: the "
                                 "cached Q (literal), or the model's reward belief there")
    volatility_tau: float = _p(100.0, area="hippocampus", read_by="model-news",
                               symbol="τ_vol", units="steps", check="float>=0",
                               example="100.0", literal=0.0,
                               doc="reward beliefs at terminal sites regress toward the running "
                                   "mean terminal reward m̄_T with the time since last sampled, "
                                   "time constant τ; 0: off (literal)")
    model_memory: int = _p(0, area="hippocampus", read_by="model",
                           symbol="M", units="outcomes", check="int>=0", example="4",
                           literal=0,
                           doc="the transition model's memory: N(s, a) is kept at most M by "
                               "forgetting a count of the most frequent other outcome "
                               "(hippocampus.forget; a changed wall is believed "
                               "after about M/2 bumps; 1: the last outcome, tabular Dyna-Q's "
                               "model); 0: unbounded counts (literal), which a well-trained rat "
                               "needs as many bumps to overturn as it had passages")
    replay_backup: str = _p("full", area="hippocampus", read_by="replay",
                            symbol="", units="", check="choice:sample|full",
                            example='"full"', literal="sample",
                            doc="replay re-lives one outcome drawn from the counts (literal), or "
                                "backs up the full model expectation Σ_k P(k|s,a)[r_k + γ max Q]; "
                                "with α_r = 1 only the full backup is value iteration where "
                                "outcomes vary (moving obstacles: one drawn outcome at α_r = 1 "
                                "overwrites Q with that sample, and in huang2024_dynamic "
                                "vte-no-certainty then reached the goal in 19 % of its last 100 "
                                "episodes against 100 % with full backups); in a static maze the "
                                "two are identical")
    replay_alpha: float | None = _p(1.0, area="hippocampus", read_by="replay",
                                    symbol="α_r", units="1", check="float(0,1]|none",
                                    example="1.0", literal=None,
                                    doc="learning rate of replayed updates (1: each replay "
                                        "writes the model's backup outright, value iteration on "
                                        "the learned map, so the map's news, an emptied arm, "
                                        "reaches the habit values within one replay pass); "
                                        "unset: alpha")
    replay_order: str = _p("uniform", area="hippocampus", read_by="replay-no-bonus", note="I",
                           symbol="", units="", check="choice:uniform|prioritised",
                           example='"prioritised"', literal="uniform",
                           doc="which pairs a replay backs up: uniformly drawn experienced pairs "
                               "(Dyna, the paper's Algorithm 2: literal), or prioritised sweeping "
                               "(Moore & Atkeson 1993; Peng & Williams 1993; Sutton & Barto "
                               "2018, §8.4): each real step queues its pair with priority "
                               "P = |target − Q(s, a)| (the model's expected backup) if P > θ; a "
                               "replay pops the pair with the largest priority (ties: the lower "
                               "s·8 + a), backs it up as replay_backup says, and queues every "
                               "predecessor the model has seen lead to s whose P > θ; with "
                               "volatile beliefs (volatility_tau > 0) each replay first "
                               "re-measures every stored pair that ends a trial, whose belief "
                               "drifts with time; n_plan is a ceiling, the replay stops when the "
                               "queue is empty (the queue persists; Dyna-Q+ keeps uniform draws)")
    replay_nearness: str = _p("none", area="hippocampus", read_by="replay-no-bonus", note="I",
                              read_when={"replay_order": "prioritised"},
                              symbol="γ^d", units="", check="choice:none|discounted",
                              example='"discounted"', literal="none",
                              doc="weight of a queued pair's priority by its state's nearness to "
                                  "the rat: none, or γ^d with d the fewest steps the learned map "
                                  "knows from the rat's state (at a trial's end, its start) to "
                                  "that state, 0 where it knows no way, re-measured at each "
                                  "replay (a flavour of Mattar & Daw 2018's need, not their "
                                  "gain × need); a pair is replayed while P·γ^d > θ")
    priority_threshold: float = _p(0.001, area="hippocampus", read_by="replay-no-bonus",
                                   note="I", read_when={"replay_order": "prioritised"},
                                   symbol="θ", units="reward", check="float>=0",
                                   example="0.001",
                                   doc="priority a pair must exceed to be queued and replayed "
                                       "(prioritised replay; 0.001: a hundredth of the default "
                                       "step cost R_0)")
    certain_choice: str = _p("greedy-if-paid", area="ventral striatum", read_by="gate", note="I",
                             symbol="", units="",
                             check="choice:greedy|epsilon-greedy|greedy-if-paid|scaled-epsilon"
                                   "|scaled-epsilon-if-paid",
                             example='"greedy-if-paid"', literal="greedy",
                             doc="action once the certainty gate says certain (a sweep's, or a "
                                 "gated preset's own Q(s_t, ·)): greedy, the best branch "
                                 "(Algorithm 1); epsilon-greedy, ε_k as when uncertain "
                                 "(exploration survives certainty, so a rat sure of an empty "
                                 "arm still samples the others); greedy-if-paid, the best "
                                 "branch only if the last trial paid, else ε_k (win-stay / "
                                 "lose-shift: a trial pays when it ends in a place with a reward "
                                 "r > 0 and r ≥ m̄_T, the ventral striatum's running mean of the "
                                 "earlier trial-end rewards at rate td_scale_rate; a trial cut off "
                                 "at max_steps does not, and on the first trial nothing has paid "
                                 "yet); scaled-epsilon, ε_k·(1 − c), c the "
                                 "certainty; scaled-epsilon-if-paid, ε_k·(1 − c) only if the "
                                 "last trial paid, else ε_k. Default greedy-if-paid, chosen on "
                                 "the unshipped tuning tasks (reproduction/tuning/"
                                 "certain-choice.md: the tuning targets met at seeds 777-781 "
                                 "17/17/16/18/17 against 17/16/14/16/17 for epsilon-greedy; "
                                 "greedy alone traps serial-reversal sham rats on an empty arm)")
    vstr_lesion: str = _p("evaluation", area="ventral striatum", read_by="sweep-vstr-lesion",
                          note="I",
                          symbol="", units="",
                          check="choice:stop-rule|evaluation", example='"evaluation"',
                          literal="stop-rule",
                          doc="what a ventral-striatum lesion removes: the sweep's stop rule "
                              "only, or also the evaluation of the sweep (decisions fall back "
                              "to the habit values Q(s_t, ·))")
    vte_measure: str = _p("certainty", area="ventral striatum",
                          symbol="", units="", check="choice:certainty|sweep",
                          example='"sweep"', literal="certainty",
                          doc="a decision is VTE when its depth-1 certainty is below "
                              "SweepCertThr (any agent), or only when it also swept beyond "
                              "depth 1 (needs a hippocampal model)")
    kappa: float = _p(0.001, area="hippocampus", read_by="bonus",
                      symbol="κ", units="reward/√step", check="float>=0", example="0.001",
                      doc="Dyna-Q+'s exploration bonus (preset dyna-q-plus only): a replayed "
                          "(s, a) gains κ·√τ, τ the real steps since it was last tried "
                          "(0.001: Sutton & Barto's 1e-4 at R_goal = 1, scaled to R_goal = 10; "
                          "not the κ of td_scale_floor)")

    @classmethod
    def paper_literal(cls, **changes: Any) -> AgentParams:
        """The paper-literal reading of every revised mechanism (and the earlier γ = 0.9).

        Each field whose metadata has a ``literal`` value takes it; ``changes`` override.
        With these settings the loop is bit-identical to hcvstr before the revision.
        """
        kw = cls.literal_values()
        kw.update(changes)
        return cls(**kw)

    @classmethod
    def literal_values(cls) -> dict[str, Any]:
        """The ``literal`` entry of every field that has one: the paper as printed.

        The defaults of the ``vte-dyna-q-printed`` preset (:data:`hcvstr.rat.PRESETS`) and of
        :meth:`paper_literal`.
        """
        return {f.name: f.metadata["literal"] for f in dataclasses.fields(cls)
                if "literal" in f.metadata}

    @property
    def given(self) -> frozenset[str]:
        """The fields passed to the constructor (by keyword or position), defaults or not.

        What :func:`effective_params` counts as the user's: a preset's own default fills only
        the fields not given. ``AgentParams()`` gives none; :func:`from_mapping` gives the
        mapping's keys; ``dataclasses.replace`` passes every field, so its copy gives them all
        (it stands for itself: no preset default changes it).
        """
        return self._given

    @property
    def depth_gamma(self) -> float:
        """Base of the sweep's depth discount (``sweep_gamma`` or ``gamma``)."""
        return self.gamma if self.sweep_gamma is None else self.sweep_gamma


@dataclass(frozen=True)
class RewardParams:
    """The world's reward function and episode length.

    ``r = r_goal`` on entering the goal (the episode ends); ``r = r_obs`` on a collision (the
    robot stays); otherwise ``r = r_0 + shaping_gamma·Φ(s') − Φ(s)`` with
    ``Φ = lam·exp(−d²/(2·sigma²))`` (``reward_form = "potential"``, the default: Ng, Harada &
    Russell 1999) or ``r = r_0 + lam·exp(−d(s')²/(2·sigma²))`` (``"gaussian"``, the paper's
    literal form, under which loops beside the goal out-earn reaching it in mazes of the
    paper's size at γ = 0.9; see ``docs/reproduction.md``).
    """

    r_goal: float = _p(10.0, area="world", note="I value",
                       symbol="R_goal", units="reward", check="float", example="10.0",
                       doc="reward on entering the rewarded place (ends the episode)")
    r_obs: float = _p(-1.0, area="world", note="I value",
                      symbol="R_obs", units="reward", check="float", example="-1.0",
                      doc="reward of a collision with a wall or obstacle (the robot stays)")
    r_0: float = _p(-0.1, area="world", note="I value",
                    symbol="R_0", units="reward", check="float", example="-0.1",
                    doc="base reward of every other step (negative: every step costs)")
    lam: float = _p(0.08, area="world", note="I value",
                    symbol="λ", units="reward", check="float", example="0.08",
                    doc="amplitude of the Gaussian goal-distance term")
    sigma: float | None = _p(None, area="world", note="I",
                             symbol="σ", units="cells", check="float>0|none",
                             example="10.0",
                             doc="width of the Gaussian goal-distance term; unset: a third "
                                 "of the maze's larger side")
    reward_form: str = _p("potential", area="world", note="I, tuned",
                          symbol="", units="", check="choice:gaussian|potential",
                          example='"potential"',
                          doc="potential-based shaping of the Gaussian term (default), or the "
                              "paper's Gaussian term added to each step")
    shaping_gamma: float | None = _p(None, area="world",
                                     symbol="γ_Φ", units="1", check="float[0,1]|none",
                                     example="0.9",
                                     doc="γ of the potential-based form; unset: the agent's gamma "
                                         "(the only policy-neutral choice)")
    r_wrong: float = _p(0.0, area="world",
                        symbol="R_wrong", units="reward", check="float", example="0.0",
                        doc="reward on entering a non-rewarded place that ends a single-choice "
                            "trial")
    max_steps: int = _p(500, area="world", symbol="", units="steps", check="int>0", example="500",
                        doc="steps after which an episode is cut off")

    def shaping_gamma_for(self, gamma: float) -> float:
        """γ_Φ for an agent discounting with ``gamma`` (``shaping_gamma`` or ``gamma``)."""
        return float(gamma) if self.shaping_gamma is None else float(self.shaping_gamma)

    def sigma_for(self, width: int, height: int) -> float:
        """σ for a maze of this size (``sigma`` or a third of the larger side)."""
        return float(self.sigma) if self.sigma is not None else max(width, height) / 3.0


def _numpydoc(cls: type) -> str:
    """The numpydoc ``Parameters`` section of a parameter dataclass, from its fields' metadata."""
    import textwrap

    lines = ["Parameters", "----------"]
    for f in dataclasses.fields(cls):
        m = f.metadata
        check = m["check"]
        if check.startswith("choice:"):
            kind = "{" + ", ".join(f'"{c}"' for c in check[len("choice:"):].split("|")) + "}"
        else:
            kind = "int" if check.startswith("int") else "float"
            kind += " or None" if check.endswith("|none") else ""
        default = "None" if f.default is None else repr(f.default).replace("'", '"')
        lines.append(f"{f.name} : {kind}, default={default}")
        units = {"": "", "1": "dimensionless"}.get(m["units"], m["units"])
        about = ", ".join(x for x in (m["symbol"], units) if x)
        reader = "a world parameter" if m["area"] == "world" else f"read by the {m['area']}"
        doc = m["doc"]
        doc = doc[0].upper() + doc[1:] if doc[0].isascii() else doc
        text = f"{doc} ({about + '; ' if about else ''}{reader})."
        lines += textwrap.wrap(text, 92, initial_indent="    ", subsequent_indent="    ")
    return "\n".join("    " + ln if ln else ln for ln in lines) + "\n"


def _document(cls: type) -> None:
    """Put the generated ``Parameters`` section into ``cls.__doc__`` (before its ``Notes``)."""
    doc = cls.__doc__ or ""
    section = _numpydoc(cls)
    at = doc.find("    Notes\n")
    cls.__doc__ = (doc[:at] + section + "\n" + doc[at:]) if at >= 0 else \
        doc.rstrip() + "\n\n" + section


_document(AgentParams)
_document(RewardParams)


def _track_given(cls: type) -> None:
    """Make ``cls(...)`` remember which fields it was given (:attr:`AgentParams.given`).

    The dataclass's generated ``__init__`` is wrapped; the names are kept in the instance's
    ``__dict__`` (not a field: equality, hashing, ``fields()`` and the docs are unchanged; a
    pickled copy keeps them).
    """
    init = cls.__init__
    names = tuple(f.name for f in dataclasses.fields(cls))

    def __init__(self, *args, **kwargs):
        init(self, *args, **kwargs)
        object.__setattr__(self, "_given", frozenset(names[:len(args)]) | frozenset(kwargs))

    __init__.__doc__, __init__.__wrapped__ = init.__doc__, init
    cls.__init__ = __init__


_track_given(AgentParams)


class Settings(NamedTuple):
    """One rat's rule, switches and parameters, as the compiled code reads them.

    Built by keyword (:meth:`hcvstr.rat.Rat._settings`) from the preset, the lesions and
    :class:`AgentParams`, so that no two flags or floats can be swapped silently. Scalars only:
    numba passes it into the hot loop's helpers for free.
    """

    rule: int                 #: RULE_Q, RULE_SARSA or RULE_EXPECTED (hcvstr.dorsal_striatum)
    sweeping: bool            #: forward sweeps choose the action
    gate: bool                #: certainty may stop the sweep and commit to its best branch
    vstr_on: bool             #: a certainty signal exists (ventral striatum intact)
    learn_q: bool             #: habit values are learned and replayed (dorsal striatum intact)
    mode: int                 #: sweep successor: 0 most probable, 1 sampled (hcvstr.hippocampus)
    absorbing: bool           #: sweep_branch_end == "absorbing"
    lookahead: bool           #: sweep_value == "lookahead"
    max_depth: int            #: Max_depth (>= 1)
    alpha: float              #: α
    gamma: float              #: γ of the TD targets
    depth_gamma: float        #: γ of the sweep's depth discount
    beta: float               #: softmax inverse temperature β
    sweep_cert_thr: float     #: SweepCertThr
    n_plan: int               #: replays per step taken
    plan_per_step: bool       #: replay n_plan times after every step
    plan_per_episode: bool    #: replay n_plan × steps after every episode
    plan_after_goal: bool     #: ... only after an episode that reached the goal
    # -- revised readings: how certainty is read and how decisions read the model's news -------
    cert_form: int            #: certainty_form: 0 margin p1 − p2, 1 entropy
    beta_td: bool             #: beta_scale == "td": β_eff = β / max(ū, κ·ρ̄)
    scale_rate: float         #: η, rate of the running means ū, ρ̄ and m̄_T
    scale_floor: float        #: κ, floor of ū relative to ρ̄
    terminal_model: bool      #: sweep_terminal == "model"
    volatile: bool            #: the model's clock and m̄_T are tracked (τ_vol > 0, or Dyna-Q+)
    vol_tau: float            #: τ_vol (0: off)
    full_backup: bool         #: replay_backup == "full"
    replay_alpha: float       #: α_r (replay_alpha, or α)
    read_sweep: bool          #: decisions read the sweep (False: VStr lesion, "evaluation")
    certain_greedy: bool      #: certain_choice "greedy[-if-paid]": commit to the best branch
    vte_sweep: bool           #: vte_measure == "sweep": VTE only with a sweep beyond depth 1
    # -- changing worlds: Dyna-Q+ (defaults: off, so callers building Settings need not know) --
    model_memory: int = 0     #: M, the counts' memory (0: unbounded; hcvstr.hippocampus.forget)
    dyna_plus: bool = False   #: Dyna-Q+ planning: κ·√τ bonus, untried actions of visited states
    kappa: float = 0.0        #: κ of the Dyna-Q+ bonus (reward/√step)
    # -- outcome-confirmed and uncertainty-scaled choice, the gate without a sweep (off) ------
    certain_paid: bool = False    #: certain_choice "...-if-paid": certain counts after paid trials
    certain_scaled: bool = False  #: certain_choice "scaled-epsilon...": ε_k·(1 − c) when certain
    gate_q: bool = False      #: a preset without sweeps gated on the certainty of V(s_t, ·)
    # -- prioritised replay (off: uniform draws) -----------------------------------------------
    prioritised: bool = False     #: replay_order "prioritised": prioritised sweeping
    nearness: bool = False        #: replay_nearness "discounted": priority × γ^d to the rat
    priority_thr: float = 0.0     #: θ, the priority a pair must exceed to be queued and replayed


T = TypeVar("T")


def _expected(check: str) -> str:
    """Human wording of a check spec."""
    parts = []
    for c in check.split("|") if not check.startswith("choice:") else [check]:
        if c == "none":
            continue
        if c.startswith("choice:"):
            opts = c[len("choice:"):].split("|")
            parts.append("one of " + ", ".join(f'"{o}"' for o in opts))
        elif c.startswith("int"):
            rest = c[3:]
            parts.append("an integer" + (f" {rest}" if rest else ""))
        elif c.startswith("float"):
            rest = c[5:]
            if rest.startswith(("[", "(")):
                parts.append(f"a number in {rest}")
            else:
                parts.append("a number" + (f" {rest}" if rest else ""))
    return " or ".join(parts)


def _check_value(check: str, value: Any) -> bool:
    """Whether ``value`` satisfies the check spec."""
    if check.startswith("choice:"):
        return isinstance(value, str) and value in check[len("choice:"):].split("|")
    specs = check.split("|")
    if value is None:
        return "none" in specs
    for spec in specs:
        if spec.startswith("int"):
            if isinstance(value, bool) or not isinstance(value, int):
                continue
            rest = spec[3:]
            if rest == "" or (rest == ">=0" and value >= 0) or (rest == ">0" and value > 0):
                return True
        elif spec.startswith("float"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            v = float(value)
            if not math.isfinite(v):
                continue
            rest = spec[5:]
            if rest == "":
                return True
            if rest == ">0" and v > 0:
                return True
            if rest == ">=0" and v >= 0:
                return True
            if rest == "<0" and v < 0:
                return True
            if rest[:1] in "[(":
                lo, hi = (float(x) for x in rest[1:-1].split(","))
                ok_lo = v >= lo if rest[0] == "[" else v > lo
                ok_hi = v <= hi if rest[-1] == "]" else v < hi
                if ok_lo and ok_hi:
                    return True
    return False


def from_mapping(cls: type[T], values: Mapping[str, Any] | None, *, source: str = "parameters",
                 prefix: str = "") -> T:
    """Build a parameter dataclass from a mapping, validating every key and value.

    Parameters
    ----------
    cls : type
        :class:`AgentParams` or :class:`RewardParams`.
    values : mapping or None
        User values by public name; missing keys take their documented defaults.
    source : str
        Where the values came from (a file name), for error messages.
    prefix : str
        Table name shown before each key in messages, e.g. ``"agent."``.

    Raises
    ------
    ConfigError
        For an unknown key (with a suggestion) or a value of the wrong type or range.
    """
    values = dict(values or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if key not in fields and cls is AgentParams and key in REMOVED:
            raise ConfigError(f"{source}: {prefix}{key}: {REMOVED[key]}")
        if key not in fields:
            msg = (f"{source}: {prefix}{key}: unknown parameter{did_you_mean(key, fields)}; "
                   f"valid: {', '.join(fields)}")
            raise ConfigError(msg)
    kwargs = {}
    for key, value in values.items():
        meta = fields[key].metadata
        if not _check_value(meta["check"], value):
            msg = (f"{source}: {prefix}{key}: expected {_expected(meta['check'])}, "
                   f"got {value!r} (e.g. {key} = {meta['example']})")
            raise ConfigError(msg)
        if meta["check"].startswith("float") and value is not None:
            value = float(value)
        kwargs[key] = value
    return cls(**kwargs)


def effective_params(given: AgentParams | Mapping[str, Any] | None,
                     defaults: Mapping[str, Any] | None = None, *,
                     source: str = "parameters", prefix: str = "") -> AgentParams:
    """The parameters a rat runs with: the one rule for where each value comes from.

    For every field of :class:`AgentParams`, in this order of precedence:

    1. the value the user **gave** — a key of the mapping ``given`` (a protocol's ``[agent]``
       table merged with its group's ``agent = {...}``, or ``Rat(..., params={...})``), or a
       keyword of the ``AgentParams(...)`` passed as ``given`` (:attr:`AgentParams.given`),
       also when it equals a default;
    2. else the **preset's default** (``defaults``: :attr:`hcvstr.rat.Preset.defaults`; e.g.
       ``dyna-q``'s last-outcome model, Sutton & Barto's);
    3. else the :class:`AgentParams` default (the field's documented default).

    So ``AgentParams()`` and a protocol without an ``[agent]`` key take every preset default,
    and writing a key (``replay_backup = "full"``) always wins.

    Parameters
    ----------
    given : AgentParams, mapping or None
        The user's values; a mapping is validated as :func:`from_mapping` does.
    defaults : mapping, optional
        The preset's own defaults, by field name (validated values).
    source, prefix : str
        For the messages of a bad mapping (:func:`from_mapping`).

    Returns
    -------
    AgentParams
        Given the fields set by the user or the preset (:attr:`AgentParams.given`), so that
        resolving it again for the same preset changes nothing.

    Examples
    --------
    >>> p = effective_params({"alpha": 0.2}, {"model_memory": 1, "alpha": 0.5})
    >>> p.alpha, p.model_memory, p.n_plan       # given, the preset's, AgentParams'
    (0.2, 1, 20)
    """
    if given is None:
        values: dict[str, Any] = {}
    elif isinstance(given, AgentParams):
        values = {name: getattr(given, name) for name in given.given}
    else:
        parsed = from_mapping(AgentParams, given, source=source, prefix=prefix)
        values = {name: getattr(parsed, name) for name in given}
    return AgentParams(**{**dict(defaults or {}), **values})


def describe(cls: type) -> list[dict[str, str]]:
    """One row per parameter: name, symbol, default, units, meaning (for docs and ``--help``)."""
    rows = []
    for f in dataclasses.fields(cls):
        m = f.metadata
        rows.append(dict(name=f.name, symbol=m["symbol"], default=repr(f.default),
                         units=m["units"], doc=m["doc"], expected=_expected(m["check"])))
    return rows
