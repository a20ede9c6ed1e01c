"""Paired Monte Carlo evaluation of agents on the native vector env, with bootstrap statistics.

Every agent runs the same episodes: the vector env is reset with one seed, sub-env i gets
seed + i, and each sub-env draws its initial state and noise from its own stream, so agent A's
episode i and agent B's episode i share every random number. Differences between agents are
then paired, and their confidence intervals are far tighter than those of the raw returns.

Statistics follow Agarwal et al. (2021), *Deep RL at the edge of the statistical precipice*:
percentile-bootstrap 95% confidence intervals over episodes, the interquartile mean (IQM),
and the probability of improvement P(return_A > return_B) (ties count one half) over paired
episodes. :func:`mean_ci` is the normal-theory interval of the paper reproduction.

The paper's metric, |mean γ| over the last 50 s of a run, is defined once here
(:func:`paper_metric`); :func:`closed_loop` runs a feedback law on the simulator's batch with
every true state recorded (the paper reproduction's loop).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats
from tqdm import tqdm

from dg_env.compiled import compile_scenario
from dg_env.config import load_scenario
from dg_env.params import Scenario
from dg_env.simulator import reset_batch, step_batch
from dg_env.vector_env import DirectionalGyroVectorEnv

Array = NDArray[np.float64]
SCHEMA = "dg-env/evaluation/v1"
REFERENCE = "fixed-gain"
"""Agent every other is compared with, paired."""
OPTIMUM = "lqg"
"""Agent whose expected cost defines the optimality gap."""
CONFIDENCE = 0.95
NORMAL_Z = 1.96
"""z of the two-sided 95 % normal interval (:func:`mean_ci`), rounded as the reports use it."""
LAST_WINDOW_S = 50.0
"""The paper's metric averages γ over the last 50 s of the run."""


class Predictor(Protocol):
    """SB3's ``predict`` protocol (every agent under ``agents/`` follows it)."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]: ...


class Rollout(NamedTuple):
    """Per-episode, per-step records of one agent on one scenario (E episodes, T steps)."""

    rewards: Array
    """(E, T) reward of each step; 0 after an episode ended early."""
    gamma_arcmin: Array
    """(E, T) true heading error after each step; NaN after an episode ended early."""
    saturated: NDArray[np.bool_]
    """(E, T) True where some action entry was at or beyond ±1 (clipped to the limit)."""
    alive: NDArray[np.bool_]
    """(E, T) True while the episode runs (False after a divergence)."""
    dt_s: float


def rollout(
    agent: Predictor,
    scenario: Scenario,
    episodes: int,
    seed: int,
    progress: Callable[[int], None] | None = None,
) -> Rollout:
    """Run ``episodes`` seeded episodes (seeds seed, …, seed + E − 1) of ``agent`` in one batch."""
    env = DirectionalGyroVectorEnv(num_envs=episodes, scenario=scenario)
    n_steps = env.horizon
    obs, _ = env.reset(seed=seed)
    rewards = np.zeros((episodes, n_steps))
    gamma = np.full((episodes, n_steps), np.nan)
    saturated = np.zeros((episodes, n_steps), dtype=bool)
    alive = np.zeros((episodes, n_steps), dtype=bool)
    running = np.ones(episodes, dtype=bool)
    policy_state = None
    starts = np.ones(episodes, dtype=bool)
    for k in range(n_steps):
        action, policy_state = agent.predict(obs, policy_state, starts, deterministic=True)
        action = np.asarray(action, dtype=np.float32).reshape(episodes, -1)
        obs, reward, terminated, truncated, info = env.step(action)
        alive[:, k] = running
        rewards[running, k] = reward[running]
        g = info["gamma_arcmin"].copy()
        done = terminated | truncated
        if done.any():  # SAME_STEP autoreset: the ended episodes' last values are in final_info
            g[done] = info["final_info"]["gamma_arcmin"][done]
        gamma[running, k] = g[running]
        saturated[:, k] = running & (np.abs(action) >= 1.0).any(axis=1)
        running &= ~terminated
        starts = done
        if progress is not None:
            progress(1)
    env.close()
    return Rollout(rewards, gamma, saturated, alive, scenario.episode.dt_s)


class ClosedLoopRun(NamedTuple):
    """Per-step arrays of a batch of closed-loop runs (SI units)."""

    t_s: Array
    """(T + 1,) times t_0..t_T."""
    x: Array
    """(T + 1, N, 9) true error states."""
    x_hat: Array
    """(T + 1, N, 9) filter estimates."""
    u: Array
    """(T, N, 3) applied corrections."""
    sigma: Array
    """(T + 1, 9) filter σ (the same for every run: the covariance is data-independent)."""


def closed_loop(
    scenario: str | Scenario, control: Callable[[Array], Array], runs: int, seed: int
) -> ClosedLoopRun:
    """Run ``runs`` seeded episodes of the feedback u = control(x̂) as one batch, with the truth.

    The law maps the estimates x̂ (N, 9) [SI] to the physical corrections u (N, 3) applied as
    they are (no action clipping: the paper's loop, :func:`agents.fixed_gain.FixedGainAgent`'s
    ``control``). Run i draws from ``np.random.default_rng(SeedSequence(seed).spawn(runs)[i])``,
    so two laws given the same seed see the same truth and noise (common random numbers).
    Unlike :func:`rollout` it records every state, and runs to the horizon (no divergence end).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    core = compile_scenario(load_scenario(scenario))
    n_steps = core.n_steps
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(runs)]
    state = reset_batch(core, rngs)
    x = np.empty((n_steps + 1, runs, 9))
    x_hat = np.empty((n_steps + 1, runs, 9))
    u = np.empty((n_steps, runs, 3))
    x[0], x_hat[0] = state.x, state.x_hat
    for k in range(n_steps):
        u[k] = control(state.x_hat)
        state, _ = step_batch(core, state, u[k])
        x[k + 1], x_hat[k + 1] = state.x, state.x_hat
    t_s = np.arange(n_steps + 1, dtype=float) * core.model.dt_s
    return ClosedLoopRun(t_s=t_s, x=x, x_hat=x_hat, u=u, sigma=core.cov.sigma_post)


class PairedDifference(NamedTuple):
    """Mean and standard error of the paired difference a − b of two per-episode samples."""

    mean: float
    se: float


def paired_difference(a: Array, b: Array) -> PairedDifference:
    """Mean of d = a − b over episodes and its standard error s_d / √E (ddof 1).

    The normal-theory companion of the bootstrap intervals: mean / se is the paired t
    statistic (``scipy.stats.ttest_rel``).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or len(a) < 2:
        raise ValueError(
            f"paired_difference: a and b must be 1-D of one length >= 2, got {a.shape}, {b.shape}"
        )
    d = a - b
    return PairedDifference(float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))))


class MeanInterval(NamedTuple):
    """A sample mean with the half-width of its 95 % normal interval."""

    value: float
    half_width: float
    """:data:`NORMAL_Z` · s / √N (ddof 1); NaN for fewer than two values."""

    @property
    def lo(self) -> float:
        """Lower end, value − half-width."""
        return self.value - self.half_width

    @property
    def hi(self) -> float:
        """Upper end, value + half-width."""
        return self.value + self.half_width


def mean_ci(values: ArrayLike) -> MeanInterval:
    """Mean of ``values`` (N,) and its 95 % normal interval, mean ± 1.96 s/√N.

    The normal-theory interval of the reproduction and the sweeps (for paired samples pass the
    differences a − b); the evaluation tables use :func:`bootstrap` instead.

    Examples
    --------
    >>> m = mean_ci([1.0, 2.0, 3.0])
    >>> m.value, round(m.half_width, 6), round(m.hi, 6)
    (2.0, 1.131607, 3.131607)
    """
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    # half-width = z s / √N
    half = NORMAL_Z * float(x.std(ddof=1)) / np.sqrt(len(x)) if len(x) > 1 else np.nan
    return MeanInterval(mean, float(half))


class Estimate(NamedTuple):
    """A statistic with its percentile-bootstrap 95% confidence interval."""

    value: float
    lo: float
    hi: float

    def as_dict(self) -> dict[str, float]:
        """``{"value", "ci_low", "ci_high"}`` for JSON."""
        return {"value": self.value, "ci_low": self.lo, "ci_high": self.hi}


def bootstrap(
    statistic: Callable[..., Array],
    *samples: Array,
    rng: np.random.Generator,
    n_boot: int = 2000,
) -> Estimate:
    """Percentile bootstrap of ``statistic`` over episodes (paired: one index for all samples).

    ``statistic`` maps arrays of shape (B, E, …) to (B,), resampling the episode axis jointly
    for every sample so paired comparisons stay paired.
    """
    n_episodes = samples[0].shape[0]
    value = float(statistic(*(s[None] for s in samples))[0])
    idx = rng.integers(0, n_episodes, size=(n_boot, n_episodes))
    boots = statistic(*(s[idx] for s in samples))
    alpha = (1 - CONFIDENCE) / 2
    lo, hi = np.quantile(boots, [alpha, 1 - alpha])
    return Estimate(value, float(lo), float(hi))


def optimality_gap(ret: Array, ret_opt: Array) -> Array:
    """(J − J_opt) / |J_opt| with J = −E[return], the mean over the last axis (episodes).

    Works on (E,) samples (a number) and on bootstrap stacks (B, E) (one gap per resample).

    Examples
    --------
    >>> float(optimality_gap(np.array([-110.0, -130.0]), np.array([-100.0, -100.0])))
    0.2
    """
    # J = −mean return over episodes
    j, j_opt = -np.mean(ret, axis=-1), -np.mean(ret_opt, axis=-1)
    return (j - j_opt) / np.abs(j_opt)


def last_window_steps(dt_s: float) -> int:
    """Steps in the paper's final window (the last :data:`LAST_WINDOW_S` seconds), at least 1."""
    return max(1, round(LAST_WINDOW_S / dt_s))


def paper_metric(gamma: ArrayLike, dt_s: float, n_run: ArrayLike | None = None) -> Array:
    """The paper's metric: |mean of γ over the last 50 s| of each episode, in γ's units.

    Parameters
    ----------
    gamma : (E, T) true heading error after each step k = 0 … T − 1 (any unit)
    dt_s : the step h [s]; the window is the last :func:`last_window_steps` steps
    n_run : (E,) steps each episode ran (default T); entries past them are ignored (may be NaN)

    Returns
    -------
    (E,) the metric, ``|Σ_window γ| / n_window``. An episode shorter than the window is
    averaged over the steps it ran.

    Examples
    --------
    >>> paper_metric(np.array([[9.0, -1.0, -3.0], [1.0, 2.0, np.nan]]), 25.0, np.array([3, 2]))
    array([2. , 1.5])
    """
    g = np.asarray(gamma, dtype=float)
    steps = np.arange(g.shape[-1])
    runs = np.full(g.shape[0], g.shape[-1]) if n_run is None else np.asarray(n_run)
    # window: the last n_last of the steps each episode ran
    window = (steps >= (runs - last_window_steps(dt_s))[:, None]) & (steps < runs[:, None])
    # |mean over the window of γ|
    return np.abs(np.where(window, g, 0.0).sum(axis=1) / window.sum(axis=1))


def _mean(x: Array) -> Array:
    return x.mean(axis=1)


def _iqm(x: Array) -> Array:
    return np.asarray(stats.trim_mean(x, 0.25, axis=1))


def _rms(x: Array) -> Array:
    return np.sqrt((x * x).mean(axis=1))


def episode_metrics(r: Rollout) -> dict[str, Array]:
    """Per-episode metrics (E,): return, heading RMS, the paper's metric, saturation.

    An episode that diverged at step e is scored on the steps it ran: its paper metric
    averages γ over its last 50 s before e, and its final γ is the one at e (beyond the
    divergence limit), so a diverged episode never counts as ending with a small error.
    """
    g = r.gamma_arcmin
    g0 = np.nan_to_num(g, nan=0.0)
    # alive is True on a prefix of each row: the episode ran n_run[i] steps
    n_run = np.maximum(r.alive.sum(axis=1), 1)
    return {
        "return": r.rewards.sum(axis=1),
        "heading_rms_arcmin": np.sqrt((g0 * g0).sum(axis=1) / n_run),
        "paper_metric_arcmin": paper_metric(g0, r.dt_s, n_run),
        "final_gamma_arcmin": g0[np.arange(len(g)), n_run - 1],
        "saturated_fraction": r.saturated.sum(axis=1) / np.maximum(r.alive.sum(axis=1), 1),
        "diverged": (~r.alive[:, -1]).astype(float),
    }


def summarize(
    rollouts: Mapping[str, Rollout],
    rng: np.random.Generator,
    reference: str = "fixed-gain",
    optimum: str = "lqg",
    n_boot: int = 2000,
) -> dict[str, dict[str, Any]]:
    """Per-agent statistics of one scenario, paired against ``reference`` and ``optimum``.

    Returns, per agent: mean and IQM return, heading RMS over the episode, the paper's metric
    (|mean γ| over the last 50 s), the RMS of γ at the last step (over episodes), the fraction
    of saturated steps, the optimality gap (J − J_opt)/|J_opt| with J = −E[return], the paired
    return difference to the reference and the probability of improving on it. Each value is
    an :class:`Estimate` with a 95% bootstrap interval.
    """
    metrics = {name: episode_metrics(r) for name, r in rollouts.items()}
    out: dict[str, dict[str, Any]] = {}
    for name, m in metrics.items():
        row: dict[str, Any] = {
            "return": bootstrap(_mean, m["return"], rng=rng, n_boot=n_boot),
            "return_iqm": bootstrap(_iqm, m["return"], rng=rng, n_boot=n_boot),
            "heading_rms_arcmin": bootstrap(_mean, m["heading_rms_arcmin"], rng=rng, n_boot=n_boot),
            "paper_metric_arcmin": bootstrap(
                _mean, m["paper_metric_arcmin"], rng=rng, n_boot=n_boot
            ),
            "final_rms_arcmin": bootstrap(_rms, m["final_gamma_arcmin"], rng=rng, n_boot=n_boot),
            "saturated_fraction": bootstrap(_mean, m["saturated_fraction"], rng=rng, n_boot=n_boot),
            "diverged_fraction": float(m["diverged"].mean()),
        }
        if optimum in metrics:
            opt = metrics[optimum]["return"]

            row["optimality_gap"] = bootstrap(
                optimality_gap, m["return"], opt, rng=rng, n_boot=n_boot
            )
        if reference in metrics:
            ref = metrics[reference]["return"]
            row["return_minus_reference"] = bootstrap(
                lambda a, b: (a - b).mean(axis=1), m["return"], ref, rng=rng, n_boot=n_boot
            )
            row["prob_improvement"] = bootstrap(
                lambda a, b: ((a > b) + 0.5 * (a == b)).mean(axis=1),
                m["return"],
                ref,
                rng=rng,
                n_boot=n_boot,
            )
        out[name] = row
    return out


def rms_curve(r: Rollout, rng: np.random.Generator, n_boot: int = 200) -> dict[str, list[float]]:
    """RMS true heading error vs time [arcmin] with a 95% bootstrap band over episodes."""
    g2 = np.nan_to_num(r.gamma_arcmin, nan=0.0) ** 2
    n = np.maximum(r.alive.sum(axis=0), 1)
    rms = np.sqrt(g2.sum(axis=0) / n)
    idx = rng.integers(0, g2.shape[0], size=(n_boot, g2.shape[0]))
    boots = np.stack(
        [np.sqrt(g2[i].sum(axis=0) / np.maximum(r.alive[i].sum(axis=0), 1)) for i in idx]
    )
    alpha = (1 - CONFIDENCE) / 2
    lo, hi = np.quantile(boots, [alpha, 1 - alpha], axis=0)
    t = (np.arange(g2.shape[1]) + 1) * r.dt_s
    return {"t_s": t.tolist(), "rms": rms.tolist(), "lo": lo.tolist(), "hi": hi.tolist()}


def to_jsonable(summary: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Estimates as ``{"value", "ci_low", "ci_high"}`` dicts, everything else as is."""
    return {
        agent: {k: (v.as_dict() if isinstance(v, Estimate) else v) for k, v in row.items()}
        for agent, row in summary.items()
    }


def evaluate(
    make_agent: Callable[[str, Scenario], Predictor],
    agent_names: list[str],
    scenarios: list[Scenario],
    episodes: int,
    seed: int,
    n_boot: int = 2000,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every agent on every scenario (paired) and return the JSON-able results.

    ``make_agent(name, scenario)`` builds each agent (``agents.make_agent``); ``lqg`` and
    ``fixed-gain`` are also run as references when not listed, for the optimality gap and the
    paired comparison. The result's layout is documented in the README ("Evaluation JSON").
    """
    names = list(dict.fromkeys(agent_names))
    reference_only = [n for n in (OPTIMUM, REFERENCE) if n not in names]
    total_steps = sum(sc.n_steps for sc in scenarios) * (len(names) + len(reference_only))
    bar = tqdm(total=total_steps, desc="evaluate", unit="step", disable=not progress)
    results: dict[str, Any] = {}
    rng = np.random.default_rng(seed)
    for sc in scenarios:
        rollouts: dict[str, Rollout] = {}
        for name in names + reference_only:
            bar.set_postfix_str(f"{sc.name}: {name}")
            rollouts[name] = rollout(make_agent(name, sc), sc, episodes, seed, bar.update)
        summary = summarize(rollouts, rng, reference=REFERENCE, optimum=OPTIMUM, n_boot=n_boot)
        results[sc.name] = {
            "proven_optimum": sc.filter_is_exact,
            "agents": {n: to_jsonable({n: summary[n]})[n] for n in names},
            "reference_agents": {n: to_jsonable({n: summary[n]})[n] for n in reference_only},
            "curves": {n: rms_curve(rollouts[n], rng) for n in names},
        }
    bar.close()
    return {
        "schema": SCHEMA,
        "episodes": episodes,
        "seed": seed,
        "reference": REFERENCE,
        "optimum": OPTIMUM,
        "scenarios": results,
    }


def _fmt(est: dict[str, float] | None, digits: int = 2) -> str:
    if est is None:
        return "—"
    v, lo, hi = est["value"], est["ci_low"], est["ci_high"]
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(results: dict[str, Any], command: str | None = None) -> str:
    """The results as Markdown: one table per scenario, values with 95% CIs.

    Numbers only, under a line naming ``command`` when given; the columns are defined in the
    README ("Evaluation JSON") and read in ``docs/results_notes.md``.
    """
    lines = [
        f"# Evaluation ({results['episodes']} paired episodes per agent, seeds "
        f"{results['seed']}..{results['seed'] + results['episodes'] - 1})",
        "",
    ]
    if command is not None:
        lines += [f"Generated by `{command}`.", ""]
    lines += [
        "Mean [95 % percentile-bootstrap CI] over episodes; Δ return and P(improve) paired "
        f"against `{results['reference']}`; optimality gap (J − J_{results['optimum']})/"
        f"|J_{results['optimum']}|, J = −mean return.",
        "",
    ]
    for sc_name, sc in results["scenarios"].items():
        proven = "yes" if sc["proven_optimum"] else "no"
        lines += [
            f"## {sc_name}",
            "",
            f"Proven optimum `{results['optimum']}` (truth drawn from the filter's prior): "
            f"{proven}.",
            "",
            "| agent | return | return IQM | Δ return vs fixed-gain | P(improve) | "
            "optimality gap | heading RMS [′] | paper metric [′] | final RMS [′] | "
            "saturated | diverged |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, row in sc["agents"].items():
            lines.append(
                f"| {name} | {_fmt(row['return'])} | {_fmt(row['return_iqm'])} | "
                f"{_fmt(row.get('return_minus_reference'))} | "
                f"{_fmt(row.get('prob_improvement'))} | "
                f"{_fmt(row.get('optimality_gap'), 4)} | {_fmt(row['heading_rms_arcmin'])} | "
                f"{_fmt(row['paper_metric_arcmin'])} | {_fmt(row['final_rms_arcmin'])} | "
                f"{_fmt(row['saturated_fraction'], 4)} | {row['diverged_fraction']:.3f} |"
            )
        if sc["reference_agents"]:
            lines += ["", f"(also run as references: {', '.join(sc['reference_agents'])})"]
        lines.append("")
    return "\n".join(lines)
