"""Why the LfD pre-training diverges on some seeds: its dynamics over the 14,000 updates.

For each seed of ``thesis-followup`` (kinematic backend): the expert's session and the choice of
demonstrations exactly as a study makes them, then the pre-training of the LfD agent on the
demonstrations only, traced every 500 updates: the temperature, the critic and actor losses
(means over the chunk's last 100 updates), and on the demonstrated states the critic's value of
the demonstrated action against the best other action (min of the twin critics), the share of
states whose greedy critic action is not the demonstrated one, the actor's probability of the
demonstrated action and its entropy.

Variants (``--variants``, one pre-training at a time): ``text`` (the TD loss alone, automatic
temperature: the presets before ``LfDConfig.pretrain_margin_weight``), ``fixed-alpha``
(temperature held at its start, 1) and ``margin`` (DQfD's large-margin loss, weight 1, margin
0.8). ``--subsets 2,3,4,6,10`` instead pre-trains one agent for every draw of that many of a
seed's demonstration games and every ``--margins`` weight, all as one batched model (which
equals training each alone): how the pre-training depends on the number of transitions.

Usage (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/lfd_pretraining_dynamics.py --seeds 0-1 --variants text,margin
    PYTHONPATH=$PWD python benchmarks/lfd_pretraining_dynamics.py --seeds 0-1 \
        --subsets 2,3,4,6,10 --draws 2 --margins 0,1 --out trace.csv
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace

import numpy as np

from simstudy.config import preset
from simstudy.protocol import start_torch
from simstudy.sac import DiscreteSAC, DQfDLosses
from simstudy.transfer import _PRETRAIN_STREAM, DEMO_FIELDS, prepare_transfer


def critic_q(arrays: dict[str, np.ndarray], obs: np.ndarray, relu: bool) -> np.ndarray:
    """min over the twin critics of Q(s, .), ``[B, A]`` (dueling heads)."""
    act = (lambda z: np.maximum(z, 0.0)) if relu else np.tanh
    qs = []
    for r in range(2):
        h = obs.T
        for k in range(2):
            w = arrays[f"critic.{2 * k}"][r]
            b = arrays[f"critic.{2 * k + 1}"][r][: w.shape[0]]
            h = act(w @ h + b)
        wa, ba = arrays["critic.4"][r], arrays["critic.5"][r][:3]
        wv, bv = arrays["critic.6"][r], arrays["critic.7"][r][:1]
        adv = wa @ h + ba
        val = wv @ h + bv
        qs.append((val + adv - adv.mean(0, keepdims=True)).T)
    return np.minimum(qs[0], qs[1])


def actor_p(arrays: dict[str, np.ndarray], obs: np.ndarray, relu: bool) -> np.ndarray:
    act = (lambda z: np.maximum(z, 0.0)) if relu else np.tanh
    h = obs.T
    for k in range(3):
        w = arrays[f"actor.{2 * k}"][0]
        b = arrays[f"actor.{2 * k + 1}"][0][: w.shape[0]]
        z = w @ h + b
        h = act(z) if k < 2 else z
    z = h.T - h.T.max(1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(1, keepdims=True)


def demonstrations(seed: int, store: str | None = None):
    """The demonstrations of ``seed``'s expert (``thesis-followup``, kinematic), as a study
    makes them (:func:`simstudy.transfer.prepare_transfer`, cached), also kept in ``store``."""
    cfg = preset("thesis-followup", backend="kinematic")
    start_torch(cfg, seed)
    path = os.path.join(store, f"demos_seed{seed}.npz") if store else None
    if path and os.path.exists(path):
        with np.load(path) as f:
            return cfg, {k: f[k] for k in f.files}
    kit = prepare_transfer(cfg, seed)
    assert kit is not None and kit.demonstrations is not None
    if path:
        np.savez(path, **kit.demonstrations)
    return cfg, kit.demonstrations


def trace(cfg, seed: int, demos, variant: str, updates: int = 14_000, chunk: int = 500):
    cond = next(c for c in cfg.conditions if c.transfer == "lfd")
    relu = cfg.sac.activation == "relu"
    entropy = cfg.sac.entropy_target if cond.target_entropy is None else cond.target_entropy
    rng = np.random.default_rng(np.random.SeedSequence([seed, _PRETRAIN_STREAM,
                                                        *cond.name.encode()]))
    sac = cfg.sac
    if variant not in ("text", "fixed-alpha", "margin"):
        raise SystemExit(f"unknown variant {variant!r}: text, fixed-alpha or margin")
    if variant == "fixed-alpha":
        sac = replace(sac, alpha_lr=0.0)
    agent = DiscreteSAC(1, sac, [rng], np.array([entropy]), device=cfg.device)
    mw = 1.0 if variant == "margin" else 0.0
    agent.losses = DQfDLosses(np.array([mw]), np.array([0.0]), np.array([0.0]), margin=0.8,
                              nstep=10)
    agent.demos.extend(0, *(demos[f] for f in DEMO_FIELDS[:-1]))
    obs, act = demos["obs"], demos["action"]
    rows = []
    done = 0
    while done < updates:
        stats = agent.train(chunk, chunk=chunk, demo_share=np.array([1.0]))
        done += chunk
        nets = agent.networks(0)
        q = critic_q(nets, obs, relu)
        p = actor_p(nets, obs, relu)
        qa = q[np.arange(len(act)), act]
        other = q.copy()
        other[np.arange(len(act)), act] = -np.inf
        qo = other.max(1)
        rows.append(dict(seed=seed, variant=variant, transitions=len(act), updates=done,
                         alpha=float(stats.alpha[0]), critic_loss=float(stats.critic_loss[0]),
                         actor_loss=float(stats.actor_loss[0]),
                         batch_entropy=float(stats.entropy[0]),
                         q_demo=float(qa.mean()), q_other_best=float(qo.mean()),
                         q_max=float(np.abs(q).max()),
                         greedy_not_demo=float(np.mean(q.argmax(1) != act)),
                         p_demo=float(p[np.arange(len(act)), act].mean()),
                         entropy=float(-(p * np.log(np.maximum(p, 1e-300))).sum(1).mean())))
    return rows


def batched_traces(cfg, buffers: list[tuple[dict, dict[str, np.ndarray], float]],
                   updates: int = 14_000, chunk: int = 500) -> list[dict]:
    """Pre-train one agent per ``(labels, demonstrations, margin_weight)`` as one batched model
    (which equals training each alone) and trace every agent every ``chunk`` updates."""
    cond = next(c for c in cfg.conditions if c.transfer == "lfd")
    relu = cfg.sac.activation == "relu"
    entropy = cfg.sac.entropy_target if cond.target_entropy is None else cond.target_entropy
    n = len(buffers)
    rngs = [np.random.default_rng(np.random.SeedSequence([lab["seed"], _PRETRAIN_STREAM,
                                                          *cond.name.encode(), k]))
            for k, (lab, _, _) in enumerate(buffers)]
    agent = DiscreteSAC(n, cfg.sac, rngs, np.full(n, entropy), device=cfg.device)
    agent.losses = DQfDLosses(np.array([m for _, _, m in buffers]), np.zeros(n), np.zeros(n),
                              margin=0.8, nstep=10)
    for i, (_, demos, _) in enumerate(buffers):
        agent.demos.extend(i, *(demos[f] for f in DEMO_FIELDS[:-1]))
    rows = []
    done = 0
    while done < updates:
        stats = agent.train(chunk, chunk=chunk, demo_share=np.ones(n))
        done += chunk
        for i, (lab, demos, m) in enumerate(buffers):
            nets = agent.networks(i)
            obs, act = demos["obs"], demos["action"]
            q = critic_q(nets, obs, relu)
            p = actor_p(nets, obs, relu)
            idx = np.arange(len(act))
            other = q.copy()
            other[idx, act] = -np.inf
            rows.append(dict(**lab, margin_weight=m, transitions=len(act), updates=done,
                             alpha=float(stats.alpha[i]),
                             critic_loss=float(stats.critic_loss[i]),
                             actor_loss=float(stats.actor_loss[i]),
                             batch_entropy=float(stats.entropy[i]),
                             q_demo=float(q[idx, act].mean()),
                             q_other_best=float(other.max(1).mean()),
                             q_max=float(np.abs(q).max()),
                             greedy_not_demo=float(np.mean(q.argmax(1) != act)),
                             p_demo=float(p[idx, act].mean()),
                             entropy=float(-(p * np.log(np.maximum(p, 1e-300))).sum(1).mean())))
        print(f"  {done} updates", file=sys.stderr, flush=True)
    return rows


def subsets(seed: int, demos: dict[str, np.ndarray], sizes: tuple[int, ...],
            draws: int) -> list[tuple[dict, dict[str, np.ndarray]]]:
    """Buffers of ``k`` of the seed's demonstration games (drawn without replacement)."""
    games = np.unique(demos["game"])
    rng = np.random.default_rng([seed, 77])
    out = []
    for k in sizes:
        for d in range(draws if k < len(games) else 1):
            pick = np.sort(rng.choice(games, size=min(k, len(games)), replace=False))
            rows = np.isin(demos["game"], pick)
            out.append(({"seed": seed, "games": len(pick), "draw": d},
                        {f: v[rows] for f, v in demos.items()}))
    return out


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--variants", default="text")
    ap.add_argument("--out", default="-")
    ap.add_argument("--store", default=None, help="folder caching each seed's demonstrations")
    ap.add_argument("--subsets", default="", help="batched mode: game counts, e.g. 3,5,10")
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--margins", default="0,1")
    args = ap.parse_args()
    import pandas as pd

    if args.subsets:
        buffers = []
        for seed in parse_seeds(args.seeds):
            cfg, demos = demonstrations(seed, args.store)
            for lab, buf in subsets(seed, demos, tuple(map(int, args.subsets.split(","))),
                                    args.draws):
                for m in map(float, args.margins.split(",")):
                    buffers.append((lab, buf, m))
        print(f"{len(buffers)} agents", file=sys.stderr, flush=True)
        table = pd.DataFrame(batched_traces(cfg, buffers))
        table.to_csv(args.out, index=False, float_format="%.6g", lineterminator="\n")
        last = table[table.updates == table.updates.max()]
        print(last[["seed", "games", "draw", "margin_weight", "transitions", "alpha",
                    "critic_loss", "actor_loss", "q_demo", "q_other_best", "q_max",
                    "greedy_not_demo", "p_demo", "entropy"]].to_string(index=False))
        return

    frames = []
    for seed in parse_seeds(args.seeds):
        t0 = time.perf_counter()
        cfg, demos = demonstrations(seed, args.store)
        t1 = time.perf_counter()
        for variant in args.variants.split(","):
            rows = trace(cfg, seed, demos, variant)
            frames.append(pd.DataFrame(rows))
            last = rows[-1]
            print(f"seed {seed} {variant:11s} n={last['transitions']:4d} alpha {last['alpha']:8.3f}"
                  f" critic {last['critic_loss']:9.2f} actor {last['actor_loss']:8.2f} "
                  f"Qdemo {last['q_demo']:7.2f} Qother {last['q_other_best']:7.2f} "
                  f"greedy!=demo {last['greedy_not_demo']:.2f} p_demo {last['p_demo']:.2f} "
                  f"H {last['entropy']:.2f}  (expert {t1 - t0:.0f} s)", file=sys.stderr,
                  flush=True)
    table = pd.concat(frames, ignore_index=True)
    text = table.to_csv(index=False, float_format="%.6g", lineterminator="\n")
    if args.out == "-":
        sys.stdout.write(text)
    else:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
