"""Why the critic's weights help or hurt: measurements the Learner logs per group (SPEC §6 ``critic/``, ``actor/``).

* the critic against the truth: V(s) against the discounted Monte-Carlo
  return of the recorded episode (correlation and bias, online rows);
* the weights: spread of A, share of weights at the clip, effective sample
  size (ESS = (sum w)^2 / (n sum w^2), as a fraction of the batch), and mean w
  on the policy's own rows, operator rows, demo-buffer rows and rows of
  successful episodes;
* the actor: spread of F(s, z) over z at replay states.

Pure functions of tensors; nothing here takes a gradient.
"""

from __future__ import annotations

import torch

#: Reward of a success (SPEC §2): the Monte-Carlo return of a chunk is REWARD * gamma^(steps to success).
REWARD = 10.0


def valid_steps(step: torch.Tensor, length: torch.Tensor, chunk_len: int) -> torch.Tensor:
    """(B, H) bool: the chunk's steps that ran (after the episode ended, a chunk's steps were never executed)."""
    k = torch.arange(chunk_len, device=step.device)
    return (step.long()[:, None] + k[None]) < length.long()[:, None]


def monte_carlo_return(step: torch.Tensor, length: torch.Tensor, success: torch.Tensor,
                       gamma_step: float) -> torch.Tensor:
    """The discounted return from the chunk's first step to the end of its episode: (B,).

    Reward comes only at success, on the episode's last step, so G_t = 10 * gamma^(length - 1 - step)
    on successful episodes and 0 otherwise (a time-limit ending counts as 0, not bootstrapped).
    """
    to_go = (length.float() - 1.0 - step.float()).clamp(min=0.0)
    return success.float() * REWARD * gamma_step ** to_go


def _corr(x: torch.Tensor, y: torch.Tensor) -> float | None:
    x, y = x - x.mean(), y - y.mean()
    den = (x.norm() * y.norm()).item()
    return float((x * y).sum().item() / den) if den > 1e-12 else None


def _mean_where(x: torch.Tensor, mask: torch.Tensor) -> float | None:
    return float(x[mask].mean()) if bool(mask.any()) else None


def _defined(metrics: dict) -> dict[str, float]:
    """Only the values a batch defines (no rows of a kind, or no spread: the key is left out, never NaN)."""
    return {k: v for k, v in metrics.items() if v is not None}


@torch.no_grad()
def critic_instruments(v: torch.Tensor, mc: torch.Tensor, online: torch.Tensor) -> dict[str, float]:
    """V against the Monte-Carlo return on the batch's online rows (the policy's recent episodes)."""
    if int(online.sum()) < 3:
        return {}
    v, mc = v[online], mc[online]
    return _defined({"critic/v_mc_corr": _corr(v, mc), "critic/v_mc_bias": float((v - mc).mean())})


@torch.no_grad()
def weight_instruments(adv: torch.Tensor, w: torch.Tensor, beta: float, clip: float,
                       is_demo: torch.Tensor, operator_rows: torch.Tensor, success: torch.Tensor,
                       scaled: torch.Tensor | None = None) -> dict[str, float]:
    """Spread of A and w, ESS, share at the clip, and mean w by the kind of row. ``scaled``: the A the weights were
    made from where it is not A itself (a batch-standardised variant); the clip is judged on it."""
    own = ~operator_rows & ~is_demo
    basis = adv if scaled is None else scaled
    return _defined({"critic/adv_mean": float(adv.mean()), "critic/adv_std": float(adv.std()),
            "actor/weight_clip_share": float(((basis / beta).abs() >= clip).float().mean()),
            "actor/weight_ess": float(w.sum() ** 2 / (len(w) * (w ** 2).sum()).clamp(min=1e-12)),
            "actor/weight_max": float(w.max()),
            "actor/weight_mean_own": _mean_where(w, own),
            "actor/weight_mean_operator": _mean_where(w, operator_rows),
            "actor/weight_mean_demo": _mean_where(w, is_demo),
            "actor/weight_mean_online": _mean_where(w, ~is_demo),
            "actor/weight_mean_success": _mean_where(w, success.bool()),
            "actor/weight_mean_failure": _mean_where(w, ~success.bool())})


@torch.no_grad()
def summoning_gap(adv: torch.Tensor, own: torch.Tensor, summons_soon: torch.Tensor,
                  mc_adv: torch.Tensor | None = None) -> dict[str, float]:
    """On the policy's own rows: mean A of the chunks that summon the operator within two chunks less that of the
    rest, in standard deviations of A (issue 42: a critic that tells them apart reads below 0). ``mc_adv``: the
    Monte-Carlo return less the baseline, the same gap of the truth (the sparse return's: where a rescue costs
    the episode nothing it reads near 0, and no critic of that return can separate the chunks)."""
    soon, rest = own & summons_soon, own & ~summons_soon
    if not bool(soon.any()) or not bool(rest.any()) or float(adv.std()) < 1e-12:
        return {}
    out = {"critic/adv_gap_summoning": float((adv[soon].mean() - adv[rest].mean()) / adv.std())}
    if mc_adv is not None and float(mc_adv.std()) > 1e-12:
        out["critic/mc_gap_summoning"] = float((mc_adv[soon].mean() - mc_adv[rest].mean()) / mc_adv.std())
    return out


@torch.no_grad()
def latent_spread(actor, features: torch.Tensor, proprio: torch.Tensor, steps: int, draws: int = 8,
                  generator: torch.Generator | None = None) -> float:
    """Mean over states of the std of F(s, z) across ``draws`` latents z ~ N(0, I) (normalised action units)."""
    b = features.shape[0]
    shape = (draws * b, actor.chunk_len, actor.action_dim)
    z = torch.randn(shape, generator=generator).to(features.device)
    out = actor.sample(features.repeat(draws, 1), proprio.repeat(draws, 1), z, steps)
    return float(out.view(draws, b, -1).std(0).mean())
