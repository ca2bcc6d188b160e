"""The expert's knowledge and how it reaches new agents: the expert's session, its
demonstrations, the initialised agents, LfD pre-training (PPR acts in
:meth:`simstudy.session.Session.play`, the demonstration share in
:meth:`simstudy.sac.DiscreteSAC.train`).

* **The expert's session.** A simulated expert (:data:`simstudy.humans.EXPERT` unless the preset
  says otherwise) plays the study's whole protocol with a new no-transfer agent, as the lab's
  expert did before each study. It is the study's reference team.
* **Demonstrations** (thesis 5.2.2 and Figure 5.2): the transitions ``(s, a, r, s', done)`` of
  ``demo_games_per_block[b]`` of the expert's *winning training games* of training block
  ``b + 1`` (2, 3, 3, 2 of blocks 2-5: 10 games), drawn at random (or the longest, or the
  first: :class:`~simstudy.config.ExpertConfig`); a block with fewer wins gives what it has, as
  the original's ``ExperttoDemoBufferTestFunc.py``. Only training games are used because only
  they were recorded into the replay buffer in the original code.
* **A session short of demonstrations** (its winning training games cannot give every
  demonstration game asked for) is repeated with the next random stream, at most
  :data:`MAX_EXPERT_SESSIONS` times, as a lab would have its expert play again; the sessions are
  recorded in ``simulation.json`` (``transfer.expert_sessions``).
* **The expert policy** of PPR is the expert session's final agent (Tsitos's ``rl_models/expert``
  came from the expert's 150-game session).
* **Initialised agents** (thesis 5.2.1, Figure 5.3): ``initialised_agents`` agents, each with its
  own random initialisation, play one block of test games with the expert; ranked by mean score
  (ascending), the median one starts every group whose condition asks for it.
* **LfD pre-training** (``LfDConfig(pretrain="shared")``, the default and the thesis's text;
  the stored versions of the original code never load such an agent): one agent per LfD
  condition, from the median initialised agent (or its own initialisation), trained offline
  on the demonstrations only; its networks then start every participant of the group, with a
  fresh temperature.

All of it depends only on the configuration, the seed and simstudy's code, so it is computed
once and cached in ``$SIMSTUDY_CACHE/transfer/`` (default ``$XDG_CACHE_HOME/simstudy``, i.e.
``~/.cache/simstudy``) as ``.npz`` and JSON files (no pickles): the expert's part under a key of
what it depends on, each LfD pre-training under a key of the expert's part and its condition, so
that a study changing only its LfD agents reuses the expert's session. A rerun or resume with the
same configuration and seed reads it back; any change to simstudy's source files changes the
keys.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from simstudy import __version__
from simstudy.config import CHECKPOINT_FORMAT, Condition, StudyConfig
from simstudy.errors import SimStudyError
from simstudy.game import TeamGame
from simstudy.humans import ControllerParams, HumanProfile
from simstudy.policy import Policy, save_npz
from simstudy.records import StudyRecords
from simstudy.sac import DiscreteSAC, DQfDLosses
from simstudy.session import Session, familiarisation_game, make_backend, stages

__all__ = ["MAX_EXPERT_SESSIONS", "PRETRAINING_BOUNDS", "NoDemonstrationsError", "SessionRunner",
           "TransferKit", "play_alone", "prepare_transfer", "prepare_transfers",
           "pretraining_bounded", "select_demonstrations"]

_EXPERT_STREAM, _INIT_STREAM, _PRETRAIN_STREAM, _DEMO_STREAM = 0xE4, 0x1A, 0x9E, 0xD3
"""Extra entropy words that give the expert, the initialised agents, the pre-training and the
choice of demonstrations their own random streams, apart from the participants'
(``SeedSequence(seed)``)."""

DEMO_FIELDS = ("obs", "action", "reward", "next_obs", "done", "end", "game")


@dataclass
class TransferKit:
    """What the expert's session and the initialised agents give a study.

    Attributes
    ----------
    expert
        The expert's session (one team, id ``"expert"``).
    expert_policy
        The expert session's final agent.
    demonstrations
        Arrays :data:`DEMO_FIELDS`, one row per transition (``game``: the expert's training
        game number).
    ranking
        One dict per initialised agent: ``agent, mean_score, wins, rank, chosen``.
    initialised
        Networks of the chosen initialised agent (:meth:`~simstudy.sac.DiscreteSAC.networks`).
    pretrained
        Networks of the pre-trained agent of each LfD condition, by condition name.
    pretraining
        Statistics of each pre-training session, by condition name.
    expert_sessions
        One dict per session the expert played (``session``, ``training_wins``,
        ``demonstration_games``, ``used``): more than one where a session was short of
        demonstrations (:data:`MAX_EXPERT_SESSIONS`).
    """

    expert: StudyRecords
    expert_policy: Policy | None = None
    demonstrations: dict[str, np.ndarray] | None = None
    ranking: list[dict[str, Any]] | None = None
    initialised: dict[str, np.ndarray] | None = None
    pretrained: dict[str, dict[str, np.ndarray]] | None = None
    pretraining: dict[str, dict[str, float]] | None = None
    expert_sessions: list[dict[str, Any]] | None = None

    def equip(self, session: Session) -> None:
        """Start the agents of ``session`` as their conditions say, and give the LfD and AMAC
        agents the demonstrations."""
        for i, cond in enumerate(session.conditions):
            if cond.transfer == "lfd" and cond.lfd.pretrain == "shared":
                assert self.pretrained is not None
                nets = self.pretrained[cond.name]
                # the networks only: the temperature restarts at alpha = 1 (and the optimisers
                # fresh), as loading a saved model did in the original code
                session.agent.set_networks(i, {**nets,
                                               "log_alpha": np.zeros_like(nets["log_alpha"])})
            elif cond.initialised_agent:
                assert self.initialised is not None
                session.agent.set_networks(i, self.initialised)
            if cond.transfer in ("lfd", "amac"):
                assert self.demonstrations is not None
                session.agent.add_demonstrations(i, self.demonstrations)

    def ranking_csv(self) -> bytes:
        """The initialised agents' ranking as CSV (``agent,mean_score,wins,rank,chosen``)."""
        lines = ["agent,mean_score,wins,rank,chosen"]
        lines += [f"{r['agent']},{r['mean_score']!r},{r['wins']},{r['rank']},"
                  f"{str(r['chosen']).lower()}" for r in self.ranking or ()]
        return ("\n".join(lines) + "\n").encode()


def select_demonstrations(games: list[dict[str, Any]], steps: list[np.ndarray],
                          per_block: tuple[int, ...], selection: str = "random",
                          shortfall: str = "skip",
                          rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
    """The demonstration transitions: ``per_block[b]`` winning training games of training block
    ``b + 1``, chosen by ``selection`` (``"random"``: drawn without replacement with ``rng``;
    ``"longest"``: most steps first, ties by game number; ``"first"``: in the order played).
    A block with fewer wins gives what it has (``shortfall="skip"``), or passes the shortfall
    on to the next blocks (``"carry"``; after the last entry, to later blocks until the total is
    reached). The chosen games are returned in the order played."""
    if selection not in ("random", "longest", "first"):
        raise ValueError(f"unknown demonstration selection {selection!r}")
    if shortfall not in ("skip", "carry"):
        raise ValueError(f"unknown demonstration shortfall rule {shortfall!r}")
    if selection == "random" and rng is None:
        raise ValueError("a random choice of demonstrations needs a generator (rng)")
    wins: dict[int, list[int]] = {}
    for k, g in enumerate(games):
        if g["phase"] == "train" and g["outcome"] == "win":
            wins.setdefault(int(g["block"]), []).append(k)
    blocks = sorted({int(g["block"]) for g in games if g["phase"] == "train"})
    chosen: list[int] = []
    owed = 0
    for b in blocks:
        asked = per_block[b - 1] if b - 1 < len(per_block) else 0
        owed = owed + asked if shortfall == "carry" else asked
        if not owed:
            continue
        pool = wins.get(b, [])
        if selection == "random":
            assert rng is not None
            order = [pool[i] for i in rng.permutation(len(pool))]
        elif selection == "longest":
            order = sorted(pool, key=lambda k: -len(steps[k]))
        else:
            order = pool
        take = order[:owed]
        chosen += take
        owed -= len(take)
    chosen.sort()
    if not chosen:
        raise NoDemonstrationsError("the simulated expert won none of its training games, so "
                                    "there are no demonstrations; use more games per block or "
                                    "another seed")
    rows: dict[str, list[Any]] = {f: [] for f in DEMO_FIELDS}
    for k in chosen:
        r = steps[k]
        last = np.zeros(len(r))
        last[-1] = 1.0
        rows["obs"].append(r[:, 0:4])
        rows["next_obs"].append(r[:, 4:8])
        rows["action"].append(r[:, 9].astype(np.int64))
        rows["reward"].append(r[:, 12])
        rows["done"].append(last)  # a winning game ends in the goal
        rows["end"].append(last)
        rows["game"].append(np.full(len(r), games[k]["game"], np.int64))
    return {f: np.concatenate(v) for f, v in rows.items()}


# ------------------------------------------------------------------ building the kit
def _team_config(cfg: StudyConfig, n: int, name: str) -> StudyConfig:
    return replace(cfg, participants=n, conditions=(Condition(name),), expert=None,
                   initialised_agents=0, participant_profile="expert")


def _stream(seed: int, word: int, attempt: int) -> np.random.SeedSequence:
    """The random stream ``word`` of the expert's session number ``attempt + 1`` (the first
    session keeps the stream it has always had)."""
    return np.random.SeedSequence([seed, word] + ([attempt] if attempt else []))


SessionRunner = Callable[[Sequence[Session], str], None]
"""Plays sessions to their end (every stage of :func:`~simstudy.session.stages`), given the
sessions and what to call them in progress messages. :func:`play_alone` plays one after the
other, each with its own model; :mod:`simstudy.batch` plays them in lockstep, their agents one
batched model (the sessions are then built with ``shared_agents=True``). Both give the same
bits."""


def play_alone(sessions: Sequence[Session], what: str,
               progress: Callable[[str, int, int], None] | None = None) -> None:
    """A :data:`SessionRunner`: each session alone, with the model it built itself."""
    for session in sessions:
        cfg = session.cfg
        backend = make_backend(cfg, cfg.participants)
        game = TeamGame(cfg.participants, backend, cfg.game)
        fam = familiarisation_game(cfg, cfg.participants, backend)
        todo = stages(cfg)
        for k, (kind, b) in enumerate(todo):
            label = session.run_stage(kind, b, game, fam)
            if progress is not None:
                progress(f"{what}: {label}", k + 1, len(todo))


def _expert_session(cfg: StudyConfig, seed: int, attempt: int,
                    shared_agents: bool = False) -> Session:
    """The expert's session number ``attempt + 1``, not yet played."""
    assert cfg.expert is not None
    return Session(_team_config(cfg, 1, "expert"), _stream(seed, _EXPERT_STREAM, attempt),
                   profiles=[cfg.expert.profile], ids=["expert"], shared_agents=shared_agents)


def _initialised_agents(cfg: StudyConfig, seed: int, profile: HumanProfile,
                        ) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    k = cfg.initialised_agents
    icfg = _team_config(cfg, k, "initialised")
    session = Session(icfg, np.random.SeedSequence([seed, _INIT_STREAM]), profiles=[profile] * k,
                      ids=[f"agent{i + 1}" for i in range(k)])
    backend = make_backend(icfg, k)
    session.play(TeamGame(k, backend, icfg.game), "test", cfg.protocol.games_per_block, 2,
                 False, 1)
    scores = np.array([np.mean([g["reward_sum"] + 150 for g in games])
                       for games in session.records.games])
    wins = [sum(g["outcome"] == "win" for g in games) for games in session.records.games]
    order = np.argsort(scores, kind="stable")  # ascending, ties by agent number
    median = int(order[(k - 1) // 2])
    rank = np.empty(k, np.int64)
    rank[order] = np.arange(1, k + 1)
    ranking = [{"agent": i + 1, "mean_score": float(scores[i]), "wins": int(wins[i]),
                "rank": int(rank[i]), "chosen": i == median} for i in range(k)]
    return ranking, session.agent.networks(median)


@dataclass(frozen=True)
class _Pretraining:
    """One LfD condition's pre-training of one study."""

    cfg: StudyConfig
    cond: Condition
    seed: int
    demos: dict[str, np.ndarray]
    initialised: dict[str, np.ndarray] | None

    def batch_key(self) -> str:
        """Equal for pre-trainings that can train as one batched model (the same SAC
        settings, device, margin, n-step and updates; the loss weights may differ)."""
        lfd = self.cond.lfd
        return json.dumps([asdict(self.cfg.sac), str(self.cfg.device), lfd.margin, lfd.nstep,
                           lfd.pretrain_updates], sort_keys=True, default=str)


def _pretrain(jobs: Sequence[_Pretraining]) -> list[tuple[dict[str, np.ndarray],
                                                          dict[str, float]]]:
    """Pre-train one agent per job on its demonstrations only, all jobs as one batched model
    (they must share :meth:`_Pretraining.batch_key`): each agent's bits are those it gets
    alone, since every agent draws from its own generator and its rows of the model's
    arithmetic do not depend on the others'."""
    first = jobs[0]
    assert all(j.batch_key() == first.batch_key() for j in jobs)
    entropy = np.array([j.cfg.sac.entropy_target if j.cond.target_entropy is None
                        else j.cond.target_entropy for j in jobs])
    rngs = [np.random.default_rng(np.random.SeedSequence([j.seed, _PRETRAIN_STREAM,
                                                          *j.cond.name.encode()]))
            for j in jobs]
    agent = DiscreteSAC(len(jobs), first.cfg.sac, rngs, entropy, device=first.cfg.device)
    lfd = first.cond.lfd
    agent.losses = DQfDLosses(np.array([j.cond.lfd.pretrain_margin_weight for j in jobs]),
                              np.array([j.cond.lfd.nstep_weight for j in jobs]),
                              np.array([j.cond.lfd.l2_weight for j in jobs]),
                              margin=lfd.margin, nstep=lfd.nstep)
    for k, j in enumerate(jobs):
        if j.cond.initialised_agent:
            assert j.initialised is not None
            agent.set_networks(k, j.initialised)
        agent.demos.extend(k, *(j.demos[f] for f in DEMO_FIELDS[:-1]))
    stats = agent.train(lfd.pretrain_updates, demo_share=np.ones(len(jobs)))
    out = []
    for k, j in enumerate(jobs):
        probs = agent.policy(k).probabilities(j.demos["obs"])
        demo_p = float(probs[np.arange(len(probs)), j.demos["action"]].mean())
        alpha, critic = float(stats.alpha[k]), float(stats.critic_loss[k])
        summary = {"updates": stats.updates, "critic_loss": critic,
                   "actor_loss": float(stats.actor_loss[k]), "alpha": alpha,
                   "entropy": float(stats.entropy[k]), "demo_share": 1.0,
                   "demonstrated_action_probability": demo_p,
                   "bounded": pretraining_bounded(alpha, critic)}
        out.append((agent.networks(k), summary))
    return out


PRETRAINING_BOUNDS = {"alpha": 1.0, "critic_loss": 100.0}
"""What a pre-training that did not diverge ends within: the temperature no higher than where
it starts (1), the critic loss (mean squared TD error, plus the margin loss) under 100. Over 18
pre-trainings on the demonstrations of two seeds the bounded ones ended at temperature 0.10-0.90
and critic loss 0.2-40, the two diverged ones at 4.8-5.0 and 227-328
(``benchmarks/results/lfd_pretraining_dynamics.txt``)."""


def pretraining_bounded(alpha: float, critic_loss: float) -> bool:
    """Whether a pre-training ended inside :data:`PRETRAINING_BOUNDS`."""
    return bool(alpha <= PRETRAINING_BOUNDS["alpha"]
                and critic_loss < PRETRAINING_BOUNDS["critic_loss"])


MAX_EXPERT_SESSIONS = 10
"""Sessions the expert plays at most for one study: a session whose winning training games
cannot give every demonstration game asked for (``ExpertConfig.demo_games_per_block``) is
repeated with the next random stream, as a lab would have its expert play again; after the last,
the session with the most demonstration games is used (none at all is an error)."""


class NoDemonstrationsError(SimStudyError):
    """The expert won none of the training games the demonstrations are taken from."""


def prepare_transfer(cfg: StudyConfig, seed: int,
                     progress: Callable[[str, int, int], None] | None = None) -> TransferKit | None:
    """The study's :class:`TransferKit` (``None`` when it has no expert), from the cache when
    the same configuration and seed ran before: :func:`prepare_transfers` of one study."""
    return prepare_transfers([(cfg, seed)], progress)[0]


def prepare_transfers(studies: Sequence[tuple[StudyConfig, int]],
                      progress: Callable[[str, int, int], None] | None = None,
                      runner: SessionRunner | None = None) -> list[TransferKit | None]:
    """The :class:`TransferKit` of each (configuration, seed) (``None`` for one without an
    expert), from the cache where the same configuration and seed ran before.

    The expert's part (its sessions, the demonstrations, the initialised agents) and each LfD
    condition's pre-training are cached apart, so that a study that changes only how its LfD
    agents learn reuses the expert's session. What is not cached is computed for all studies
    together: the experts' sessions round by round (the first sessions of all studies, then the
    second sessions of those still short of demonstrations, ...) through ``runner`` (default
    :func:`play_alone`; :mod:`simstudy.batch` passes one that plays them in lockstep as one
    batched model), and the pre-trainings as one batched model. A study's kit is the same bits
    however many studies share the call.
    """
    kits: list[TransferKit | None] = [None] * len(studies)
    keys: dict[int, str] = {}
    searches: dict[int, _ExpertSearch] = {}
    for i, (cfg, seed) in enumerate(studies):
        if cfg.expert is None:
            continue
        keys[i] = _expert_key(cfg, seed)
        folder = _cache_root() / keys[i]
        if (folder / "kit.json").is_file():
            kits[i] = _cached(folder, _load_kit)
        else:
            searches[i] = _ExpertSearch(cfg, seed)
    for attempt in range(MAX_EXPERT_SESSIONS):
        todo = [i for i, search in searches.items() if not search.done]
        if not todo:
            break
        sessions = [_expert_session(studies[i][0], studies[i][1], attempt,
                                    shared_agents=runner is not None) for i in todo]
        what = "expert's session" + (f" (session {attempt + 1})" if attempt else "")
        if len(todo) > 1:
            what = f"{len(todo)} experts' sessions" + (f" ({attempt + 1})" if attempt else "")
        if runner is None:
            play_alone(sessions, what, progress)
        else:
            runner(sessions, what)
        for i, session in zip(todo, sessions, strict=True):
            searches[i].add(attempt, session)
    for i, search in searches.items():
        found = kits[i] = search.kit()
        _save_atomically(_cache_root() / keys[i], functools.partial(_save_kit, found))
    jobs: dict[tuple[int, str], _Pretraining] = {}
    for i, (cfg, seed) in enumerate(studies):
        kit = kits[i]
        if kit is None:
            continue
        kit.pretrained, kit.pretraining = {}, {}
        for cond in cfg.conditions:
            if cond.transfer != "lfd" or cond.lfd.pretrain != "shared":
                continue
            pre = _cache_root() / _pretraining_key(keys[i], cond)
            if (pre / "stats.json").is_file():
                kit.pretrained[cond.name], kit.pretraining[cond.name] = _cached(
                    pre, _load_pretrained)
            else:
                assert kit.demonstrations is not None
                jobs[i, cond.name] = _Pretraining(cfg, cond, seed, kit.demonstrations,
                                                  kit.initialised)
    groups: dict[str, list[tuple[int, str]]] = {}
    for where, job in jobs.items():
        groups.setdefault(job.batch_key(), []).append(where)
    for members in groups.values():
        if progress is not None:
            names = sorted({name for _, name in members})
            progress(f"pre-training the {', '.join(names)} agent(s) of {len(members)} "
                     "study(ies) on the demonstrations", 0, 1)
        results = _pretrain([jobs[w] for w in members])
        for (i, name), (nets, stats) in zip(members, results, strict=True):
            owner = kits[i]
            assert owner is not None and owner.pretrained is not None
            assert owner.pretraining is not None
            cond = jobs[i, name].cond
            _save_atomically(_cache_root() / _pretraining_key(keys[i], cond),
                             functools.partial(_save_pretrained, nets, stats))
            owner.pretrained[name], owner.pretraining[name] = nets, stats
    return kits


class _ExpertSearch:
    """One study's expert sessions so far: repeated while short of demonstrations, at most
    :data:`MAX_EXPERT_SESSIONS`; the kit from the one with the most demonstration games."""

    def __init__(self, cfg: StudyConfig, seed: int) -> None:
        assert cfg.expert is not None
        self.cfg, self.seed = cfg, seed
        self.sessions: list[dict[str, Any]] = []
        self.best: tuple[int, StudyRecords, Policy, dict[str, np.ndarray]] | None = None
        self.done = False

    def add(self, attempt: int, session: Session) -> None:
        """Take the played session number ``attempt + 1``."""
        e, seed = self.cfg.expert, self.seed
        assert e is not None
        records = session.records
        policy = session.agent.policy(0, participant="expert", condition="NoTL",
                                      preset=self.cfg.name, seed=seed)
        games = records.games[0]
        try:
            demos = select_demonstrations(
                games, records.steps[0], e.demo_games_per_block, e.demo_selection,
                e.demo_shortfall, np.random.default_rng(_stream(seed, _DEMO_STREAM, attempt)))
            got = len(np.unique(demos["game"]))
        except NoDemonstrationsError:
            demos, got = {}, 0
        self.sessions.append({"session": attempt + 1, "demonstration_games": got,
                              "training_wins": sum(g["phase"] == "train" and g["outcome"] == "win"
                                                   for g in games)})
        if got and (self.best is None or got > len(np.unique(self.best[3]["game"]))):
            self.best = (attempt, records, policy, demos)
        self.done = got >= sum(e.demo_games_per_block)

    def kit(self) -> TransferKit:
        """The kit of the best session, with the initialised agents."""
        e = self.cfg.expert
        assert e is not None
        if self.best is None:
            raise NoDemonstrationsError(
                f"in {MAX_EXPERT_SESSIONS} sessions (seed {self.seed}) the simulated expert won "
                "none of the training games the demonstrations are taken from; give the "
                "protocol more games per block or take demonstrations from other blocks "
                "(demo_games_per_block)")
        used, records, policy, demos = self.best
        for entry in self.sessions:
            entry["used"] = entry["session"] == used + 1
        kit = TransferKit(expert=records, expert_policy=policy, demonstrations=demos,
                          expert_sessions=self.sessions)
        if self.cfg.initialised_agents:
            kit.ranking, kit.initialised = _initialised_agents(self.cfg, self.seed, e.profile)
        return kit


# ------------------------------------------------------------------ cache
def _cache_root() -> Path:
    if os.environ.get("SIMSTUDY_CACHE"):
        return Path(os.environ["SIMSTUDY_CACHE"]) / "transfer"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "simstudy" / "transfer"


@functools.cache
def _code_fingerprint() -> str:
    """A hash of simstudy's source files: a cache entry of other code is never read back."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _expert_key(cfg: StudyConfig, seed: int) -> str:
    """The cache key of the expert's part: what its sessions and the initialised agents depend
    on (not the conditions, which change only how the participants' agents learn)."""
    what = {"format": CHECKPOINT_FORMAT, "simstudy": __version__, "code": _code_fingerprint(),
            "seed": seed, "humans": asdict(ControllerParams()),
            "expert": asdict(cfg.expert) if cfg.expert else None,
            "protocol": asdict(cfg.protocol), "sac": asdict(cfg.sac), "game": asdict(cfg.game),
            "backend": cfg.backend, "device": cfg.device,
            "initialised_agents": cfg.initialised_agents, "name": cfg.name}
    return _digest(what)


def _pretraining_key(expert_key: str, cond: Condition) -> str:
    return "pretrained-" + _digest({"expert": expert_key, "condition": asdict(cond)})


def _digest(what: dict[str, Any]) -> str:
    blob = json.dumps(what, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _cached(folder: Path, load: Callable[[Path], Any]) -> Any:
    try:
        return load(folder)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SimStudyError(f"{folder}: a damaged cache entry of simstudy ({e}); delete the "
                            "folder and rerun") from None


def _save_atomically(folder: Path, write: Callable[[Path], None]) -> None:
    """Write a cache entry into a folder of this process, then move it into place (unless
    another process finished the same entry first)."""
    tmp = folder.with_name(f".{folder.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)  # this process's own leftover
    tmp.mkdir(parents=True)
    try:
        write(tmp)
        if not folder.exists():
            os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _save_kit(kit: TransferKit, tmp: Path) -> None:
    rec = kit.expert
    lengths = np.array([len(s) for s in rec.steps[0]], np.int64)
    save_npz(tmp / "expert_steps.npz", {"rows": np.concatenate(rec.steps[0]), "lengths": lengths})
    assert kit.expert_policy is not None and kit.demonstrations is not None
    kit.expert_policy.save(tmp / "expert_policy.npz")
    save_npz(tmp / "demonstrations.npz", kit.demonstrations)
    if kit.initialised is not None:
        save_npz(tmp / "initialised.npz", kit.initialised)
    meta = {"games": rec.games[0], "sessions": rec.sessions[0],
            "profile": asdict(rec.profiles[0]), "ranking": kit.ranking,
            "expert_sessions": kit.expert_sessions}
    (tmp / "kit.json").write_text(json.dumps(meta, sort_keys=True), encoding="utf-8")


def _save_pretrained(nets: dict[str, np.ndarray], stats: dict[str, float], tmp: Path) -> None:
    """Write a pre-training's cache entry into ``tmp``."""
    save_npz(tmp / "networks.npz", nets)
    (tmp / "stats.json").write_text(json.dumps(stats, sort_keys=True), encoding="utf-8")


def _load_pretrained(folder: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    stats = json.loads((folder / "stats.json").read_text(encoding="utf-8"))
    return _arrays(folder / "networks.npz"), stats


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _load_kit(folder: Path) -> TransferKit:
    meta = json.loads((folder / "kit.json").read_text(encoding="utf-8"))
    with np.load(folder / "expert_steps.npz", allow_pickle=False) as z:
        rows, lengths = z["rows"], z["lengths"]
    steps = np.split(rows, np.cumsum(lengths)[:-1])
    profile = HumanProfile(**meta["profile"])
    records = StudyRecords(["expert"], ["expert"], [profile], [meta["games"]], [steps],
                           [meta["sessions"]])
    return TransferKit(
        expert=records, expert_policy=Policy.load(folder / "expert_policy.npz"),
        demonstrations=_arrays(folder / "demonstrations.npz"), ranking=meta["ranking"],
        initialised=_arrays(folder / "initialised.npz")
        if (folder / "initialised.npz").is_file() else None,
        expert_sessions=meta["expert_sessions"])
