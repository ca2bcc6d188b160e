"""What a simulated study is: protocol, conditions (no transfer, LfD, PPR), expert, presets.

Every preset documents where it follows the thesis's text and where the original code, and why.
Sources: the thesis (``shared/seeds/000_*.txt``, chapter 5 and appendix .1), the original code of
StavrouNi/hrc_study_tsitosetal and ThanasisTs/human_robot_collaborative_learning as summarised
in ``shared/reference/original-study.md`` (sections 0-2 and 5).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal, get_args

from simstudy.amac import AMACConfig
from simstudy.errors import SimStudyError
from simstudy.game import GameConfig, StartMode
from simstudy.humans import EXPERT, ControllerParams, HumanProfile
from simstudy.records import STEP_FIELDS
from simstudy.sac import SACConfig

__all__ = [
    "PRESETS",
    "AMACCondition",
    "Condition",
    "ExpertConfig",
    "LfDConfig",
    "PPRConfig",
    "ProtocolConfig",
    "StudyConfig",
    "check",
    "check_game",
    "preset",
    "study_memory_bytes",
]

BackendName = Literal["mujoco", "kinematic"]
Transfer = Literal["none", "lfd", "ppr", "amac"]

CHECKPOINT_FORMAT = 6
"""Version of the checkpoint and cache contents; raised whenever they change, so that an old
checkpoint is refused with an explanation instead of failing half-way through a restore.
6: checkpoints are ``.npz`` arrays plus JSON (:mod:`simstudy.checkpoint`), no longer pickles."""


@dataclass(frozen=True)
class ProtocolConfig:
    """Counts of the protocol; every one configurable."""

    familiarisation_games: int = 10
    """human-only games before the baseline"""
    familiarisation_max_s: float = 10.0
    """timeout of a familiarisation game (s)"""
    familiarisation_goal_velocity: float = 0.02
    """speed tolerance of a familiarisation game (m/s)"""
    games_per_block: int = 10
    """games of the baseline, of each training batch and of each test block"""
    batches: int = 5
    """batches of (training games, offline session, test games)"""
    updates_per_session: int = 14_000
    """gradient updates of one offline session"""
    random_agent_until_test_games: int = 10
    """the agent plays uniformly at random while fewer than this many test games are done
    plus the batch right after (the original's ``test_count <= stop_random_agent``), unless it
    starts from an initialised agent"""
    timeout_terminal: bool = False
    """store a timed-out training game's last transition as terminal (no bootstrapping from
    its next state), as the original code did (``done = check_if_game_ended()``, true on a win
    and on a timeout); ``False``: only a win ends the return, a time-out is a truncation"""
    rest_s: float = 180.0
    """time of an offline session, for the log clock (s)"""
    between_games_s: float = 9.0
    """reset + countdown between games, for the log clock (s)"""


@dataclass(frozen=True)
class LfDConfig:
    """Learning from demonstrations (thesis section 5.2.2).

    Session ``k`` draws ``int(B p_k)`` demonstration and ``int(B (1 - p_k))`` own transitions
    per mini-batch. Pre-training (``pretrain``): ``"shared"``, as the thesis's text describes it
    (the default): one offline session of ``pretrain_updates`` updates on the demonstrations
    only, from the initialised agent where the condition has one, whose networks then start
    every participant of the group ("uniformly employed for all participants within the TL
    group") with a fresh temperature (alpha = 1) and fresh optimiser states, as a reload in the
    original code would (its ``save_models`` keeps the networks only); or ``"none"``, the
    stored versions of the original code as read in
    ``benchmarks/results/lfd_in_the_original_code.md`` (they construct the pre-trained agent but
    never load it; none of them is the Jan-2024 code), where the demonstrations reach a fresh
    agent through the mixed mini-batches only. The real follow-up logs side with the text: after
    offline session 1 none of the 4 TL agents drives to an x wall (2 % of the test steps);
    simulated LfD groups do so in 12-75 % of those steps without pre-training and in under 1 %
    with it in 3 of 4 seeds (``benchmarks/results/lfd_pretraining_block2.txt``). No extra
    losses by default (the thesis dropped DQfD's large-margin, n-step and L2 losses); the
    weights turn them on.
    """

    demo_shares: tuple[float, ...] = (0.8, 0.6, 0.4, 0.2, 0.1)
    """demonstration share of each offline session (main study; follow-up 0.8 ... 0.1 in 7);
    from the git history of ``scripts/sac_discrete_agent.py``"""
    pretrain: Literal["none", "shared"] = "shared"
    """pre-training before the first training block: shared (the text) or none (the code as
    read)"""
    pretrain_updates: int = 14_000
    """updates of the pre-training session on the demonstrations only (one offline session;
    the one stored configuration of such a run in the original repository has 4,000)"""
    pretrain_margin_weight: float = 1.0
    """weight of DQfD's large-margin loss (margin ``margin``) in the pre-training session, the
    supervised loss of the thesis's account of DQfD (section 3.5.1; Hester et al.: 1.0). With
    the TD loss alone, the unseen actions' values rise above the demonstrated ones
    (extrapolation), the actor follows them, and late in the session the values and the
    temperature run away: 2 of 18 pre-trainings on the demonstrations of two seeds (2-10 of
    their games, 58-516 transitions) ended at temperature 4.8-5.0, critic loss 227-328 and a
    mean Q of the demonstrated actions of 86-90, where no return exceeds 10; the actor gave the
    demonstrated action a mean probability of 0.19-0.58. With the margin loss all 18 stayed
    bounded (temperature 0.10-0.65, ``|Q|`` at most 56) and that probability was 0.42-0.70
    (``benchmarks/lfd_pretraining_dynamics.py``, ``benchmarks/results/
    lfd_pretraining_dynamics.txt``). 0: the TD loss alone, as the presets before this option"""
    margin_weight: float = 0.0
    """DQfD large-margin loss weight (Hester et al.: 1.0); 0 = off (thesis)"""
    margin: float = 0.8
    nstep_weight: float = 0.0
    """DQfD n-step TD loss weight (Hester et al.: 1.0); 0 = off (thesis)"""
    nstep: int = 10
    l2_weight: float = 0.0
    """L2 regularisation of the critics (Hester et al.: 1e-5); 0 = off (thesis)"""


@dataclass(frozen=True)
class PPRConfig:
    """Probabilistic policy reuse as in Tsitos's code (``game_control_sign.py``).

    In training games only, at every 200 ms decision, with probability ``psi`` the expert
    policy's sampled action replaces the agent's (drawn as the original: ``randint(100) / 100 <
    psi``); the executed action is what the replay buffer stores. ``psi`` of training game ``i``
    (1-based, counted over the session) is ``psi0 - decay_per_game * i``. With
    ``within_episode_decay`` (Fernandez & Veloso 2006's ``upsilon``), step ``h`` of a game uses
    ``psi * upsilon ** h``.
    """

    psi0: float = 0.70
    decay_per_game: float = 0.01
    within_episode_decay: float | None = None

    def psi(self, game: int, step: int) -> float:
        base = max(0.0, self.psi0 - self.decay_per_game * game)
        if self.within_episode_decay is not None:
            base *= self.within_episode_decay ** step
        return base


@dataclass(frozen=True)
class AMACCondition:
    """The asymmetric multi-critic GAIL method (seed 001, :mod:`simstudy.amac`) as a condition:
    stage 1 (imitation of the expert's demonstrations) runs ``pretrain_updates`` updates before
    the first training block; stage 2 runs in every offline session of the protocol."""

    method: AMACConfig = field(default_factory=AMACConfig)
    pretrain_updates: int = 14_000
    """stage 1 updates: one offline session, as LfD's pre-training"""


@dataclass(frozen=True)
class Condition:
    """One group of a study: how its agents get (or do not get) the expert's knowledge."""

    name: str
    transfer: Transfer = "none"
    initialised_agent: bool = False
    """start from the median of the initialised agents (thesis 5.2.1's text) and use its policy
    from the first training block (instead of a uniformly random agent); the original code
    never loaded it (see the thesis presets' notes)"""
    lfd: LfDConfig = field(default_factory=LfDConfig)
    ppr: PPRConfig = field(default_factory=PPRConfig)
    amac: AMACCondition = field(default_factory=AMACCondition)
    target_entropy: float | None = None
    """the group's target entropy (nats), overriding the study's SAC setting (entropy tuning)"""


@dataclass(frozen=True)
class ExpertConfig:
    """The simulated expert and what its session yields.

    The expert (``profile``: a practised player, thesis 5.2.2: "up to 30-40 hours of gameplay")
    plays the study's protocol with a new no-transfer agent (the study's SAC settings). Its
    session gives the demonstrations (its *winning training games*: thesis Figure 5.2 marks 2, 3,
    3 and 2 winning games of the training blocks 2-5, 10 games in all) and its final agent, the
    expert policy of PPR.
    """

    profile: HumanProfile = EXPERT
    demo_games_per_block: tuple[int, ...] = (0, 2, 3, 3, 2)
    """winning games taken from training block 1, 2, ... (the original's
    ``num_extracted_games_per_episode``)"""
    demo_selection: Literal["random", "longest", "first"] = "random"
    """which of a block's winning training games: drawn at random (the original's last
    ``ExperttoDemoBufferTestFunc.py``, which wrote ``final_demo_buffer.npy``), the longest (an
    earlier version of that script) or the first ones"""
    demo_shortfall: Literal["skip", "carry"] = "skip"
    """a block with fewer wins than asked gives what it has (``"skip"``, the original's
    ``min(k, wins)``), or passes the shortfall on to the next blocks (``"carry"``)"""


@dataclass(frozen=True)
class StudyConfig:
    """What a simulated study is: design, protocol, agent, game, physics."""

    name: str
    title: str
    participants: int
    conditions: tuple[Condition, ...] = (Condition("NoTL"),)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    game: GameConfig = field(default_factory=GameConfig)
    backend: BackendName = "mujoco"
    expert: ExpertConfig | None = None
    """simulate an expert session first (needed by LfD and PPR; the study's reference team)"""
    initialised_agents: int = 0
    """agents, each with its own initialisation, that the expert plays a block with; ranked
    by mean score, the median one starts the groups that ask for it (thesis: 15)"""
    participant_profile: Literal["population", "expert"] = "population"
    """who the participants are: drawn from the calibrated population, or the expert"""
    notes: tuple[str, ...] = ()
    """where the preset follows the thesis's text and where the original code, and why"""
    torch_threads: int = 1
    """torch threads for training: a fixed part of the configuration, never picked at run time,
    because the thread count changes the last bits of some reductions (float64 with one agent
    differs at 2 threads, ``benchmarks/results/training_threads.txt``) and with them the study
    folder. One thread also measured fastest on the 2-core machine (2 threads 3-10x slower
    under load; ``benchmarks/bench_sim.py`` measures both)."""
    device: Literal["cpu", "cuda"] = "cpu"
    """where the batched SAC model trains (``cuda``: a GPU; results then differ from the CPU's
    in the last bits, so the device is part of the configuration)"""

    @property
    def groups(self) -> tuple[str, ...]:
        """The group names, in display order (first = reference)."""
        return tuple(c.name for c in self.conditions)

    def condition(self, group: str) -> Condition:
        return next(c for c in self.conditions if c.name == group)

    def fingerprint(self, seed: int) -> str:
        """A hash of the checkpoint format, the configuration, the simulated participants'
        controller and the seed (a checkpoint only resumes the same run of the same code)."""
        blob = json.dumps({"format": CHECKPOINT_FORMAT, "config": asdict(self),
                           "humans": asdict(ControllerParams()), "seed": seed},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def block_labels(self) -> list[str]:
        return ["Baseline", *[str(b) for b in range(2, self.protocol.batches + 2)]]


_THESIS_NOTES = (
    "protocol (thesis Table 5.2, code): familiarisation 10 x 10 s, baseline with a uniformly "
    "random agent, then batches of 10 training games, 14,000 offline updates, 10 test games",
    "SAC: thesis Table 5.1 with the code's values where they differ (alpha learning rate "
    "0.002, Adam eps 1e-4, twin dueling critics, tau 0.005 after every update)",
    "agents (game_control_sign.py and the real logs): every participant's agent plays its "
    "first training block uniformly at random (stop_random_agent: 10), in both groups (P(repeat "
    "the previous action) 0.32-0.34 in all 8 follow-up runs); no-transfer agents start from "
    "fresh networks; the 15 initialised agents (thesis 5.2.1) are ranked and written with the "
    "study (Figure 5.3) but start no group: an initialised start would not act at random in "
    "the first block",
    "LfD: the expert's demonstrations (2, 3, 3 and 2 winning training games of its blocks 2-5, "
    "drawn at random, a block with fewer wins giving what it has: the code's "
    "ExperttoDemoBufferTestFunc.py) pre-train one agent offline (14,000 updates on the "
    "demonstrations only), which starts every LfD participant (thesis 5.2.2's text; the stored "
    "versions of the code never load it, but the real follow-up's TL agents avoid the x walls "
    "after session 1, as pre-trained simulated agents do in 3 of 4 seeds and agents without it "
    "in none: benchmarks/results/lfd_pretraining_block2.txt), then mix into every mini-batch "
    "of the offline sessions at falling shares (the code's git history); no large-margin, "
    "n-step or L2 loss (thesis text)",
    "a timed-out training game's last transition is stored as terminal, as the code's "
    "check_if_game_ended() made it",
    "game geometry: the thesis branch's robot_control_params.yaml; starts on the agent's edges "
    "at any height, as in the real logs (the configuration's four corners are not what ran)",
)

_FOLLOWUP_LFD = LfDConfig(demo_shares=(0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1))
_FOLLOWUP_RUN: dict[str, Any] = {"protocol": ProtocolConfig(batches=7, timeout_terminal=True),
                 "sac": SACConfig(activation="relu", target_entropy=0.4),
                 "expert": ExpertConfig(), "initialised_agents": 15}
"""The follow-up's protocol, SAC settings, expert and initialised agents (thesis 6.2)."""

PRESETS: dict[str, StudyConfig] = {
    "thesis-main": StudyConfig(
        name="thesis-main",
        title="Simulated thesis main study: LfD vs no transfer, tanh, target entropy 0.98 ln 3",
        participants=16,
        conditions=(Condition("NoTL"), Condition("LfD", "lfd")),
        protocol=ProtocolConfig(timeout_terminal=True),
        sac=SACConfig(activation="tanh", target_entropy_ratio=0.98),
        expert=ExpertConfig(),
        initialised_agents=15,
        notes=(*_THESIS_NOTES,
               "settings in force when the main-study data were committed (Oct-Nov 2023): "
               "target entropy ln(3) 0.98 and tanh (git history)"),
    ),
    "thesis-followup": StudyConfig(
        name="thesis-followup",
        title="Simulated thesis follow-up: LfD vs no transfer, ReLU, target entropy 0.4 nats, "
              "7 batches",
        participants=8,
        conditions=(Condition("NoTL"), Condition("LfD", "lfd", lfd=_FOLLOWUP_LFD)),
        **_FOLLOWUP_RUN,
        notes=(*_THESIS_NOTES,
               "follow-up (thesis 6.2): ReLU and an absolute target entropy of 0.4 nats (the "
               "code's settings when its data were committed, Jan 2024), 7 batches as Tsitos, "
               "demonstration shares 0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1"),
    ),
    "tsitos-ppr": StudyConfig(
        name="tsitos-ppr",
        title="Simulated Tsitos & Dagioglou study: PPR vs no transfer, ReLU, 0.4 nats, 7 batches",
        participants=12,
        conditions=(Condition("NoTL"), Condition("PPR", "ppr")),
        protocol=ProtocolConfig(batches=7, familiarisation_games=7, timeout_terminal=True),
        sac=SACConfig(activation="relu", target_entropy=0.4),
        game=GameConfig(x_range=(-0.359, -0.179), y_range=(0.160, 0.340),
                        goal=(-0.264, 0.242)),
        expert=ExpertConfig(),
        notes=(
            "protocol (Tsitos's code, config/rl_params.yaml): baseline, 7 batches of 10 training "
            "games, 14,000 updates and 10 test games (150 games, 98,000 updates); 7 "
            "familiarisation games (config/baseline.yaml)",
            "agents start untrained and act uniformly at random in the first training block "
            "(stop_random_agent: 10); the code's quirk of a 10th baseline game already played "
            "by the untrained actor is not reproduced (every baseline game is random)",
            "PPR (code): psi = 0.70 - 0.01 per training game, per decision, training games only; "
            "the expert policy is the agent of the expert's own 150-game session",
            "SAC: ReLU, target entropy 0.4 nats ('0.36 ln|A|' in the thesis's Table 5.1); a "
            "timed-out training game's last transition is terminal (check_if_game_ended())",
            "workspace and goal of Tsitos's code; participants per group are not documented "
            "(his repository holds 6 TL and 8 no-TL models): 6 + 6 here",
        ),
    ),
    "entropy-tuning": StudyConfig(
        name="entropy-tuning",
        title="Simulated entropy tuning (thesis appendix .1): the expert with target entropy "
              "0.98 ln 3, 0.75 ln 3 and 0.4 nats",
        participants=9,
        conditions=(Condition("C0.98", target_entropy=0.98 * math.log(3)),
                    Condition("C0.75", target_entropy=0.75 * math.log(3)),
                    Condition("C0.36", target_entropy=0.4)),
        protocol=ProtocolConfig(batches=7, timeout_terminal=True),
        sac=SACConfig(activation="tanh"),
        participant_profile="expert",
        notes=(
            "appendix .1: the expert played with constant target entropies C ln|A|, C = 0.98, "
            "0.75, 0.36; '0.36 ln|A|' is the code's absolute 0.4 nats",
            "the real runs of those names (98K_..._expert{0.98,0.75,0.4}last_*) have 7 "
            "offline sessions; the main study's tanh is assumed (the appendix blames tanh)",
            "three runs per setting, each with its own agent (the real data hold 2, 3 and 3)",
        ),
    ),
    "transfer-comparison": StudyConfig(
        name="transfer-comparison",
        title="Simulated comparison of no transfer, LfD, PPR and the AMAC-GAIL method (seed "
              "001) on the follow-up's protocol",
        participants=16,
        conditions=(Condition("NoTL", initialised_agent=True),
                    Condition("LfD", "lfd", initialised_agent=True, lfd=_FOLLOWUP_LFD),
                    Condition("PPR", "ppr", initialised_agent=True),
                    Condition("AMAC", "amac", initialised_agent=True)),
        **_FOLLOWUP_RUN,
        notes=(*_THESIS_NOTES,
               "the follow-up's protocol and SAC settings (ReLU, 0.4 nats, 7 batches) for all "
               "four conditions, on the same simulated population, every group starting from "
               "the median initialised agent (the text's pipeline, not the code's fresh "
               "agents) so that only the transfer method differs; LfD pre-trains as the text "
               "describes",
               "PPR as Tsitos's code (psi = 0.70 - 0.01 per training game), here from the "
               "initialised agent instead of Tsitos's random first block",
               "AMAC (simstudy.amac): stage 1 behaviour cloning of the demonstrations for one "
               "offline session, stage 2 in every session; its defaults are not tuned on "
               "this preset"),
    ),
    "smoke": StudyConfig(
        name="smoke",
        title="Smoke test: a tiny simulated study with every condition and the expert",
        participants=4,
        conditions=(Condition("NoTL", initialised_agent=True),
                    Condition("LfD", "lfd", initialised_agent=True,
                              lfd=LfDConfig(demo_shares=(0.8, 0.4), pretrain="shared",
                                            pretrain_updates=20,
                                            margin_weight=1.0, nstep_weight=1.0, nstep=3,
                                            l2_weight=1e-5)),
                    Condition("PPR", "ppr"),
                    Condition("AMAC", "amac", initialised_agent=True,
                              amac=AMACCondition(pretrain_updates=20))),
        protocol=ProtocolConfig(familiarisation_games=1, games_per_block=2, batches=2,
                                updates_per_session=20, random_agent_until_test_games=2,
                                timeout_terminal=True),
        sac=SACConfig(batch_size=32, target_entropy=0.4, activation="relu"),
        expert=ExpertConfig(demo_games_per_block=(1, 1)),
        initialised_agents=3,
        notes=("every condition once, LfD with the text's pre-training and DQfD's extra losses "
               "on, in seconds (for tests)",),
    ),
}
"""The named presets of ``simstudy run --preset``."""


def preset(name: str, *, participants: int | None = None,
           backend: BackendName | None = None, device: str | None = None) -> StudyConfig:
    """A preset, optionally with another number of participants, physics backend or training
    device."""
    if name not in PRESETS:
        raise SimStudyError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    cfg = PRESETS[name]
    if participants is not None:
        if participants < 1:
            raise SimStudyError(f"participants must be at least 1, got {participants}")
        cfg = replace(cfg, participants=participants)
    if backend is not None:
        cfg = replace(cfg, backend=backend)
    if device is not None:
        if device not in ("cpu", "cuda"):
            raise SimStudyError(f"device must be cpu or cuda, got {device!r}")
        cfg = replace(cfg, device=device)  # type: ignore[arg-type]
    return cfg


_POSITIVE_GAME = ("start_offset", "goal_distance", "goal_velocity", "max_velocity",
                  "human_acceleration", "cycle_s", "cycles_per_step", "max_steps", "reset_kp",
                  "reset_tolerance")
"""Game settings that must be > 0 (the others but ``z`` and the rewards must be >= 0)."""

_MAX_GAME_STEPS = 100_000
"""Longest game accepted (the thesis: 150 steps, 30 s): a game's steps are stored per step."""


def check_game(game: GameConfig) -> None:
    """Refuse a game configuration that cannot be played, naming the setting.

    Every setting must have the type of its default (a number where a number belongs, two
    numbers for a range or the goal) and be finite; the box must not be empty; the goal and
    every start (``start_offset`` from the goal on each axis) must lie inside it.
    """
    for f in fields(GameConfig):
        value, default = getattr(game, f.name), f.default
        if isinstance(default, tuple):
            if (not isinstance(value, tuple) or len(value) != len(default)
                    or not all(_is_number(v) for v in value)):
                raise SimStudyError(f"game setting {f.name} must be {len(default)} finite "
                                    f"numbers, got {_shown(value)}")
        elif isinstance(default, str):
            if value not in get_args(StartMode):
                raise SimStudyError(f"game setting {f.name} must be one of "
                                    f"{list(get_args(StartMode))}, got {_shown(value)}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise SimStudyError(f"game setting {f.name} must be a whole number, got "
                                    f"{_shown(value)}")
        elif not _is_number(value):
            raise SimStudyError(f"game setting {f.name} must be a finite number, got "
                                f"{_shown(value)}")
        if f.name in _POSITIVE_GAME and value <= 0:
            raise SimStudyError(f"game setting {f.name} must be > 0, got {value!r}")
        if (f.name not in ("z", "win_reward", "step_reward") and not isinstance(default, tuple)
                and not isinstance(default, str) and value < 0):
            raise SimStudyError(f"game setting {f.name} must be >= 0, got {value!r}")
    if game.max_steps > _MAX_GAME_STEPS:
        raise SimStudyError(f"game setting max_steps must be at most {_MAX_GAME_STEPS:,} (the "
                            f"thesis: 150), got {game.max_steps:,}")
    if game.agent_delay_cycles >= game.cycles_per_step:
        raise SimStudyError(f"game setting agent_delay_cycles ({game.agent_delay_cycles}) must "
                            f"be less than cycles_per_step ({game.cycles_per_step})")
    for axis, name in enumerate(("x_range", "y_range")):
        low, high = getattr(game, name)
        if not low < high:
            raise SimStudyError(f"game setting {name} must be (low, high) with low < high, got "
                                f"{getattr(game, name)!r}")
        goal = game.goal[axis]
        if not low <= goal <= high:
            raise SimStudyError(f"the goal {game.goal!r} lies outside the box ({name} "
                                f"{getattr(game, name)!r}); put it inside")
        if goal - game.start_offset < low or goal + game.start_offset > high:
            raise SimStudyError(f"the starts {game.start_offset} m either side of the goal "
                                f"{game.goal!r} leave the box ({name} {getattr(game, name)!r}); "
                                "lower start_offset or widen the box")


def _shown(value: Any) -> str:
    """``value`` for a message: its repr when short, else only its type (a setting read from
    a file is never quoted at length)."""
    text = repr(value)
    return text if len(text) <= 40 else f"a {type(value).__name__}"


def _is_number(value: Any) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value))


def study_memory_bytes(cfg: StudyConfig) -> int:
    """An upper estimate of the memory a run of ``cfg`` takes: per participant every game's
    step rows at the time-out's length, the replay buffers (room for every training step,
    grown by doubling, and as much for the demonstrations), the agent's networks and
    optimisers, all twice (a checkpoint copies the state)."""
    p, g = cfg.protocol, cfg.game
    games = p.familiarisation_games + p.games_per_block * (1 + 2 * p.batches)
    records = games * (g.max_steps * len(STEP_FIELDS) * 8 + 2_000)
    buffers = 2 * 2 * p.batches * p.games_per_block * g.max_steps * 12 * 8
    agent = 1_000_000
    return 2 * cfg.participants * (records + buffers + agent)


def check(cfg: StudyConfig) -> None:
    """Refuse a configuration that cannot run, with what to change."""
    check_game(cfg.game)
    p = cfg.protocol
    for name in ("games_per_block", "batches"):
        if getattr(p, name) < 1:
            raise SimStudyError(f"protocol {name} must be at least 1, got {getattr(p, name)}")
    if p.updates_per_session < 0:
        raise SimStudyError("protocol updates_per_session must be >= 0")
    if not math.isclose(cfg.game.step_s, 0.2):
        raise SimStudyError("the game's decision period must be 0.2 s (25 cycles of 8 ms)")
    if len(set(cfg.groups)) != len(cfg.groups) or not cfg.groups:
        raise SimStudyError(f"condition names must be unique and non-empty, got {cfg.groups}")
    for c in cfg.conditions:
        if c.transfer in ("lfd", "ppr", "amac") and cfg.expert is None:
            raise SimStudyError(f"condition {c.name!r} uses {c.transfer.upper()}, which needs "
                                "the expert's session: give the study an ExpertConfig")
        if c.transfer == "lfd" and len(c.lfd.demo_shares) != p.batches:
            raise SimStudyError(f"condition {c.name!r}: {len(c.lfd.demo_shares)} demonstration "
                                f"shares for {p.batches} offline sessions; give one per session")
        if c.transfer == "lfd" and any(not 0 <= s <= 1 for s in c.lfd.demo_shares):
            raise SimStudyError(f"condition {c.name!r}: demonstration shares must be in [0, 1]")
        if c.initialised_agent and cfg.initialised_agents < 1:
            raise SimStudyError(f"condition {c.name!r} starts from an initialised agent: set "
                                "initialised_agents (the thesis used 15)")
    if cfg.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise SimStudyError("device 'cuda' asked for, but torch sees no CUDA device here; "
                                "use the CPU (the default) or a machine with a GPU")
        if any(c.transfer == "amac" for c in cfg.conditions):
            raise SimStudyError("the AMAC-GAIL agents train on the CPU only; use device 'cpu' "
                                "for studies with an AMAC condition")
    amac = [c.amac.method for c in cfg.conditions if c.transfer == "amac"]
    if len(set(amac)) > 1:
        raise SimStudyError("all AMAC conditions of a study train as one model and must share "
                            "one AMACConfig")
    if cfg.initialised_agents and cfg.expert is None:
        raise SimStudyError("initialised agents are ranked with the expert: give the study an "
                            "ExpertConfig")
