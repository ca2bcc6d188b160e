"""What the tests of the batched SAC model share."""

from __future__ import annotations

import numpy as np
import torch

from simstudy.sac import DiscreteSAC


def assert_same_training_state(a: DiscreteSAC, b: DiscreteSAC) -> None:
    """The same bits in every network, temperature, optimiser state and generator of two
    models, and the same policy."""
    for name in ("actor", "critic", "target"):
        for x, y in zip(getattr(a, name).parameters(), getattr(b, name).parameters(),
                        strict=True):
            assert torch.equal(x.detach(), y.detach()), name
    assert torch.equal(a.log_alpha.detach(), b.log_alpha.detach())
    for oa, ob in zip((a.actor_opt, a.critic_opt, a.alpha_opt),
                      (b.actor_opt, b.critic_opt, b.alpha_opt), strict=True):
        for pa, pb in zip(oa.param_groups[0]["params"], ob.param_groups[0]["params"],
                          strict=True):
            for key in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(oa.state[pa][key], ob.state[pb][key]), key
    for ra, rb in zip(a.rngs, b.rngs, strict=True):
        assert ra.bit_generator.state == rb.bit_generator.state
    obs = np.random.default_rng(5).normal(size=(a.n, 4)) * 0.05
    np.testing.assert_array_equal(a.probabilities(obs), b.probabilities(obs))
