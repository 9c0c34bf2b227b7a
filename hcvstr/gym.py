"""Gymnasium adapter: any hcvstr grid maze as a ``gymnasium.Env`` (optional extra ``hcvstr[gym]``).

Importing this module registers ``hcvstr/GridMaze-v0`` (``docs/gym.md``); so does Gymnasium's
``module:id`` form, ``gymnasium.make("hcvstr.gym:hcvstr/GridMaze-v0", ...)``, with nothing imported
first::

    import gymnasium
    import hcvstr.gym  # noqa: F401  (registers the environment)

    env = gymnasium.make("hcvstr/GridMaze-v0", layout=MAZE, goal="A", max_steps=200)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(2)   # E
    info["action_mask"]                                      # uint8, shape (8,)

The environment is a thin wrapper around :class:`hcvstr.worlds.GridWorld`: the world's own
step function (the one the compiled agents use) makes every transition, so an agent trained
through Gymnasium sees exactly the world the paper's agents see.
"""

from __future__ import annotations

# basic
import inspect
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any, ClassVar

# framework
import gymnasium
import numpy as np
from gymnasium import spaces

# hcvstr
from .params import ConfigError, RewardParams, did_you_mean
from .worlds import ACTIONS, GridWorld

__all__ = ["ENV_ID", "DEFAULT_LAYOUT", "CELL_PIXELS", "COLOURS", "GridMazeEnv"]

#: The registered environment id.
ENV_ID = "hcvstr/GridMaze-v0"

#: The maze used when no ``layout`` is given: a small T-maze, rewarded arm ``A``.
DEFAULT_LAYOUT = """\
#######
#A...B#
###C###
###.###
###S###
#######"""

#: Keys :meth:`GridMazeEnv.reset` accepts in ``options``.
RESET_OPTIONS = ("goal", "start", "context", "terminals", "reset_movers")

#: Characters the ``"ansi"`` rendering uses on top of the layout's own.
ROBOT_CHAR = "@"
MOVER_CHAR = "m"

#: Pixels per cell side in the ``"rgb_array"`` rendering.
CELL_PIXELS = 16
#: Colours of the ``"rgb_array"`` rendering (RGB, 0-255).
COLOURS = {"wall": (40, 40, 40), "free": (245, 245, 245), "place": (140, 180, 230),
           "goal": (90, 190, 110), "mover": (240, 150, 40), "robot": (220, 40, 40)}

_RP = RewardParams  # class attributes of a dataclass are its field defaults


def _place_arg(where: Any) -> Any:
    """Accept ``[x, y]`` lists (as JSON and TOML give them) where the world wants a tuple."""
    if isinstance(where, list):
        return tuple(where)
    if isinstance(where, tuple):
        return tuple(int(v) for v in where)
    return where


class GridMazeEnv(gymnasium.Env):
    """A rat in an ASCII grid maze, as in Huang, Zhang & Ruan (2024).

    ## Description

    The robot moves one cell per step through a maze drawn in ASCII (``#`` obstacle, ``.``
    free, ``S`` start, ``C`` choice point, other capital letters named places; rows are y,
    columns x, origin top-left). One named place is the goal: entering it is rewarded and ends
    the episode. Optional k×k moving obstacles go back and forth along straight tracks, and an
    optional cue context (for cue-guided tasks) is part of the state. Within a step the order is
    fixed: the moving obstacles move (never onto the robot), then the robot's move is resolved
    against the new occupancy, then the reward is given.

    The world is deterministic. ``np_random`` is seeded by :meth:`reset` as Gymnasium requires
    but is used for nothing: no transition, reward or start position is random.

    ## Action Space

    ``Discrete(8)``, one cell in a compass direction:

    ===  ====  ==========
    0    N     (0, −1)
    1    NE    (+1, −1)
    2    E     (+1, 0)
    3    SE    (+1, +1)
    4    S     (0, +1)
    5    SW    (−1, +1)
    6    W     (−1, 0)
    7    NW    (−1, −1)
    ===  ====  ==========

    (dx, dy) with y growing southwards. With ``moves=4`` (the von Neumann grid) the action space
    is ``Discrete(4)``: 0 N, 1 E, 2 S, 3 W (the world's actions 0, 2, 4, 6, as
    ``env.unwrapped.actions`` maps them), and the mask has four entries. A diagonal is *not
    choosable* when either orthogonal cell it passes is a wall or is covered by a moving
    obstacle at decision time (the corner rule of the paper's Figure 8).
    ``info["action_mask"]`` (``uint8``, one entry per action, 1 = choosable) gives the
    choosable actions after every :meth:`reset` and :meth:`step`. Taking an unchoosable action
    is allowed and counts as a collision. The mask is computed before the obstacles' next move,
    so a choosable action can still collide if an obstacle moves into its way.

    ## Observation Space

    ``Discrete(n_states)``: the state index ``context * n_cells + cell``, where cells are the
    free cells numbered row by row from the top left (``env.unwrapped.world.cell_x`` and
    ``cell_y`` give their coordinates). Moving obstacles are not part of the observation.

    ## Rewards

    - ``r_goal`` on entering the goal (the episode terminates);
    - ``r_wrong`` on entering one of ``terminals`` (the episode terminates);
    - ``r_obs`` on a collision with a wall, the maze edge or a moving obstacle, or on taking an
      unchoosable action (the robot stays);
    - otherwise ``r_0 + lam·exp(−d²/(2·sigma²))`` with d the Euclidean distance (in cells) from
      the new cell to the goal (``reward_form="gaussian"``, the paper's), or
      ``r_0 + shaping_gamma·Φ(s') − Φ(s)`` with Φ that Gaussian term
      (``reward_form="potential"``); the default is listed under Arguments.

    ## Starting State

    The ``start`` cell (default ``S``) in cue context ``context`` (default 0). Both, and the
    goal, can be changed for one episode through ``reset(options=...)``.

    Moving obstacles keep their clock across episodes (the paper's protocol) when
    :meth:`reset` is called without a seed. A seeded reset, ``reset(seed=...)``, also puts them
    back at the start of their tracks, so that the same seed always gives the same episode.
    ``options["reset_movers"]`` overrides either default.

    ## Episode End

    - Termination: the robot enters the goal (or one of ``terminals``).
    - Truncation: ``max_steps`` steps have been taken without termination.

    Stepping after the end of an episode is undefined (as in every Gymnasium environment):
    call :meth:`reset`.

    ## Arguments

    Every argument is keyword-only and may be passed to ``gymnasium.make``. The reward
    arguments and their defaults are those of :class:`~hcvstr.params.RewardParams` (this list
    is generated from its fields).

    Parameters
    ----------
    layout : str, optional
        The ASCII maze. Default: :data:`DEFAULT_LAYOUT`, a small T-maze (and then ``goal``
        defaults to ``"A"``).
    goal : str or int or tuple of int, optional
        The rewarded place: a place letter, a cell index or an ``(x, y)`` pair. May be omitted
        when the layout names exactly one place.
    start : str or int or tuple of int, default="S"
        The start cell, in the same forms as ``goal``.
    context : int, default=0
        The cue context of every episode, in ``0 .. n_contexts - 1``.
    n_contexts : int, default=1
        Number of cue contexts; ``n_states = n_contexts * n_cells``.
    terminals : sequence of str or int or tuple of int, optional
        Further places that end the episode unrewarded (``r_wrong``), as in single-choice
        trials.
    moves : {8, 4}, default=8
        The move set: 8 (with the diagonals, the paper's) or 4 (N, E, S, W).
    movers : sequence of mapping, optional
        Moving obstacles, each ``{"size": [3, 3], "track": [[x0, y0], [x1, y1]],
        "speed": 0.5}`` (top-left cell of the block at the two ends of a horizontal, vertical
        or 45° track; speed in cells per step, in (0, 1]). Tracks must lie on free cells, must
        not overlap, and must keep off ``S`` and the named places.
    %(reward_parameters)s
    render_mode : {"ansi", "rgb_array"}, optional
        ``"ansi"``: :meth:`render` returns the maze as text, the robot drawn as ``@`` and the
        moving obstacles as ``m``. ``"rgb_array"``: an image, a ``uint8`` array of shape
        ``(height * CELL_PIXELS, width * CELL_PIXELS, 3)`` (for video, e.g.
        ``gymnasium.wrappers.RecordVideo``).

    Raises
    ------
    hcvstr.ConfigError
        For a bad layout, parameter value, place, context or mover (raised by
        :class:`~hcvstr.worlds.GridWorld`), and for an unknown keyword (the message names it and
        lists the valid ones).

    Attributes
    ----------
    world : GridWorld
        The wrapped world (``transition_table()``, ``places``, ``cell_x``, ...).
    goal, start, context, terminals
        The current episode's goal, start, context and terminal places.

    Examples
    --------
    >>> import gymnasium, hcvstr.gym
    >>> env = gymnasium.make("hcvstr/GridMaze-v0", goal="B", max_steps=50)
    >>> obs, info = env.reset(seed=0)
    >>> obs, info["action_mask"].tolist()
    (7, [1, 0, 1, 0, 1, 0, 1, 0])

    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"],
                                          "render_fps": 4}

    def __init__(self, *, layout: str | None = None,
                 goal: str | int | tuple[int, int] | None = None,
                 start: str | int | tuple[int, int] = "S", context: int = 0, n_contexts: int = 1,
                 terminals: Sequence[str | int | tuple[int, int]] | None = None,
                 movers: Sequence[Mapping[str, Any]] = (), moves: int = 8,
                 r_goal: float = _RP.r_goal, r_obs: float = _RP.r_obs, r_0: float = _RP.r_0,
                 lam: float = _RP.lam, sigma: float | None = _RP.sigma,
                 reward_form: str = _RP.reward_form,
                 shaping_gamma: float | None = _RP.shaping_gamma,
                 r_wrong: float = _RP.r_wrong, max_steps: int = _RP.max_steps,
                 render_mode: str | None = None, **unknown: Any):
        if unknown:
            key = sorted(unknown)[0]
            valid = [p for p in inspect.signature(type(self).__init__).parameters
                     if p not in ("self", "unknown")]
            raise ConfigError(f"{ENV_ID}: {key}: unknown keyword{did_you_mean(key, valid)}; "
                              f"valid: {', '.join(valid)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"{ENV_ID}: render_mode: expected one of "
                              f"{self.metadata['render_modes']} or None, got {render_mode!r}")
        if layout is None:
            layout = DEFAULT_LAYOUT
            if goal is None:
                goal = "A"
        rewards = dict(r_goal=r_goal, r_obs=r_obs, r_0=r_0, lam=lam, sigma=sigma,
                       reward_form=reward_form, shaping_gamma=shaping_gamma, r_wrong=r_wrong,
                       max_steps=max_steps)
        self.world = GridWorld(layout, rewards=rewards, movers=list(movers or ()),
                               n_contexts=n_contexts, source=ENV_ID, moves=moves)
        #: The world's action index of each of this environment's actions.
        self.actions = self.world.actions
        if goal is None:
            if len(self.world.places) != 1:
                names = ", ".join(repr(p) for p in self.world.places) or "no places"
                raise ConfigError(f"{ENV_ID}: goal: missing; the layout names {names}, pass "
                                  "one of them, e.g. goal=\"A\"")
            goal = next(iter(self.world.places))
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(self.actions))
        self.observation_space = spaces.Discrete(self.world.n_states)
        self._defaults = dict(goal=_place_arg(goal), start=_place_arg(start), context=context,
                              terminals=None if terminals is None
                              else [_place_arg(t) for t in terminals])
        self._check_episode(**self._defaults)
        self.goal, self.start = self._defaults["goal"], self._defaults["start"]
        self.context, self.terminals = context, self._defaults["terminals"]
        self._needs_reset = True
        self._done = False
        self._cell = -1  # the robot's cell and the step count, tracked here for render()
        self._t = 0
        self._last: tuple[str, float] | None = None  # last action name and reward, for render

    # -- episode set-up ---------------------------------------------------------------------------
    def _check_episode(self, *, goal: Any, start: Any, context: Any, terminals: Any) -> None:
        """Validate an episode's goal, start, context and terminals (raises ConfigError)."""
        self.world.check_episode(goal, start, context, terminals, where=f"{ENV_ID}: ")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        """Start an episode.

        Parameters
        ----------
        seed : int, optional
            Seeds ``np_random`` (unused: the world is deterministic) and, when given, also puts
            the moving obstacles back at the start of their tracks.
        options : dict, optional
            For this episode only: ``goal``, ``start``, ``context``, ``terminals`` (as the
            constructor's arguments) and ``reset_movers`` (bool; default: whether a seed was
            given). Keys not given take the constructor's values.

        Returns
        -------
        observation : int
            The start state index.
        info : dict
            ``action_mask`` (uint8, one entry per action), ``cell`` (cell index) and ``xy``.

        """
        super().reset(seed=seed)
        options = dict(options or {})
        for key in options:
            if key not in RESET_OPTIONS:
                raise ConfigError(f"{ENV_ID}: reset options: {key}: unknown option"
                                  f"{did_you_mean(key, RESET_OPTIONS)}; valid: "
                                  f"{', '.join(RESET_OPTIONS)}")
        reset_movers = bool(options.pop("reset_movers", seed is not None))
        ep = dict(self._defaults)
        for key, value in options.items():
            ep[key] = ([_place_arg(t) for t in value] if key == "terminals" and value is not None
                       else _place_arg(value))
        self._check_episode(**ep)
        w = self.world
        if reset_movers:
            w.reset_movers()
        state = w.reset(goal=ep["goal"], start=ep["start"], context=int(ep["context"]),
                        terminals=ep["terminals"])
        self.goal, self.start = ep["goal"], ep["start"]
        self.context, self.terminals = int(ep["context"]), ep["terminals"]
        self._needs_reset = False
        self._done = False
        s_cell = w.robot_cell
        self._cell, self._t = s_cell, 0
        self._last = None
        return int(state), {"action_mask": self._mask(w.action_mask()), "cell": s_cell,
                            "xy": (int(w.cell_x[s_cell]), int(w.cell_y[s_cell]))}

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Take one step.

        Parameters
        ----------
        action : int
            0..7 = N, NE, E, SE, S, SW, W, NW (``moves=4``: 0..3 = N, E, S, W). An action the
            mask rules out is a collision.

        Returns
        -------
        observation : int
            The new state index.
        reward : float
            See the class docstring.
        terminated : bool
            The robot entered the goal (or a terminal place).
        truncated : bool
            ``max_steps`` reached without termination.
        info : dict
            ``collided`` (bool), ``cell``, ``xy`` and ``action_mask`` (for the next decision).

        Raises
        ------
        gymnasium.error.ResetNeeded
            Before the first :meth:`reset`.
        ValueError
            For an action outside the action space.

        """
        if self._needs_reset:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if not self.action_space.contains(action):
            names = ", ".join(ACTIONS[a] for a in self.actions)
            raise ValueError(f"action: expected an integer in 0..{len(self.actions) - 1} "
                             f"({names}), got {action!r}")
        if self._done:
            gymnasium.logger.warn("step() called after the episode ended; call reset() first "
                                  "(what follows is undefined)")
        a = self.actions[int(action)]
        state, reward, terminated, truncated, info = self.world.step(a)
        info["action_mask"] = self._mask(info["action_mask"])
        self._done = terminated or truncated
        self._cell, self._t = int(info["cell"]), self._t + 1
        self._last = (ACTIONS[a], reward)
        return int(state), float(reward), bool(terminated), bool(truncated), info

    def _mask(self, mask8: np.ndarray) -> np.ndarray:
        """The world's 8-slot action mask as this environment's (its actions only)."""
        return mask8 if len(self.actions) == 8 else mask8[list(self.actions)]

    # -- rendering --------------------------------------------------------------------------------
    def render(self) -> str | np.ndarray | None:
        """Return the maze as text (``render_mode="ansi"``) or as an image (``"rgb_array"``).

        Text: the layout's characters, with moving obstacles drawn as ``m`` and the robot as
        ``@``, under a status line (step, goal, context, last action and reward). Image: a
        ``uint8`` RGB array, :data:`CELL_PIXELS` pixels a cell: walls dark, free cells light,
        named places blue, the goal green, moving obstacles orange, the robot a red square.
        Returns None (with a warning) when no render mode was chosen.
        """
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render mode; make the environment "
                                  f"with render_mode=\"ansi\", e.g. gymnasium.make(\"{ENV_ID}\", "
                                  "render_mode=\"ansi\", ...)")
            return None
        if self.render_mode == "rgb_array":
            return self._rgb()
        w = self.world
        rows = [list(line) for line in w.layout.text.split("\n")]
        ys, xs = np.nonzero(w.occ > 0)
        for y, x in zip(ys, xs, strict=True):
            rows[y][x] = MOVER_CHAR
        if self._cell >= 0:
            rows[int(w.cell_y[self._cell])][int(w.cell_x[self._cell])] = ROBOT_CHAR
        status = f"t={self._t} goal={self.goal!r} context={self.context}"
        if self._last is not None:
            status += f" last={self._last[0]} r={self._last[1]:+.4f}"
        return "\n".join("".join(r) for r in rows) + "\n" + status + "\n"


    def _rgb(self) -> np.ndarray:
        """The maze as a ``uint8`` RGB image (see :meth:`render`)."""
        w = self.world
        rows = w.layout.text.split("\n")
        height, width = len(rows), max(len(r) for r in rows)
        cells = np.full((height, width, 3), COLOURS["wall"], dtype=np.uint8)
        for y, row in enumerate(rows):
            for x, ch in enumerate(row):
                if ch != "#":
                    cells[y, x] = COLOURS["free"]
        goal = w.cell(self.goal)
        for cell in [*w.places.values(), goal]:
            colour = COLOURS["goal"] if cell == goal else COLOURS["place"]
            cells[int(w.cell_y[cell]), int(w.cell_x[cell])] = colour
        ys, xs = np.nonzero(w.occ > 0)
        cells[ys, xs] = COLOURS["mover"]
        k = CELL_PIXELS
        image = np.repeat(np.repeat(cells, k, axis=0), k, axis=1)
        if self._cell >= 0:
            y, x = int(w.cell_y[self._cell]) * k, int(w.cell_x[self._cell]) * k
            image[y + k // 4:y + k - k // 4, x + k // 4:x + k - k // 4] = COLOURS["robot"]
        return image


def _reward_parameters_doc() -> str:
    """The numpydoc entries of the reward arguments, from :class:`RewardParams`'s fields."""
    lines = []
    for f in fields(RewardParams):
        check = f.metadata["check"]
        if check.startswith("choice:"):
            kind = "{" + ", ".join(f'"{o}"' for o in check[len("choice:"):].split("|")) + "}"
        else:
            kind = "int" if check.startswith("int") else "float"
        if f.default is None:
            default = ", optional"
        elif isinstance(f.default, str):
            default = f', default="{f.default}"'
        else:
            default = f", default={f.default!r}"
        doc = f.metadata["doc"]
        text = (doc[0].upper() + doc[1:] if doc[0].isascii() else doc) + "."
        if f.metadata["symbol"]:
            text += f" Symbol {f.metadata['symbol']}."
        lines.append(f"{f.name} : {kind}{default}")
        lines.extend("    " + ln for ln in textwrap.wrap(text, 92))
    return "\n    ".join(lines)


if GridMazeEnv.__doc__:
    GridMazeEnv.__doc__ = GridMazeEnv.__doc__.replace("%(reward_parameters)s",
                                                      _reward_parameters_doc())

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="hcvstr.gym:GridMazeEnv")
