"""Figures of a run log (PNG): measured forces and velocities beside the paper's predictions.

    from coop_manip.evaluation.plots import plot_log

    paths = plot_log("runs/cb-ants.mcap", "runs/cb-ants_figures")   # [Path, ...] written

or from the command line (coop_manip.cli.plot)::

    coop-manip plot runs/cb-ants.mcap [--out DIR]    # default DIR: runs/cb-ants_figures/

Figures (docs/figures.md explains each one):

- ``forces.png``: measured force per robot, F_x and F_y (the paper's Figs. 2-3). Dashed black:
  the prediction per follower, CB-ANTS mu_k*M*g/N along the object's motion, P-ANTS K*v.
- ``velocity.png``: per-robot contact velocity and object velocity against the leader's
  reference (Figs. 4-5), and the speed.
- ``top_view.png``: the reference path, the object's path, its outline and the robots at five
  instants, to scale.
- ``consensus.png``: the worst follower's direction and magnitude errors on a log axis, with a
  fitted exponential rate (``fit_exponential_rate``).
- ``p_ants_forces.png`` (P-ANTS only): the followers' summed force against the leader's and
  the predicted total, amplification x leader (Figs. 8-9).

Everything is drawn from the log alone (its scenario metadata and state channels). A cut log
is plotted as far as it goes; a log without samples raises ``ValueError``. matplotlib runs
headless: every figure has its own Agg canvas (no pyplot, no global backend change).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coop_manip.config.laws import AMPLIFICATION, LAWS, SHARE, Law, law_named
from coop_manip.evaluation.analysis import (
    FIT_FLOOR,
    STEADY_FRACTION,
    consensus_errors,
    exponential_fit,
    fit_exponential_rate,
)
from coop_manip.evaluation.logged import team_predictions, team_setup
from coop_manip.geometry.shapes import shape_outline
from coop_manip.record.log import Log, read_log

if TYPE_CHECKING:
    from coop_manip.agents.resolve import TeamSetup

__all__ = ["FIGURES", "fit_exponential_rate", "plot_log"]

# every run's figures, then each law's own (`Law.plots`)
FIGURES = (
    "forces",
    "velocity",
    "top_view",
    "consensus",
    *dict.fromkeys(name for law in LAWS.values() for name in law.plots),
)
MAX_POINTS = 2000  # per plotted series; longer series are decimated
DPI = 110

LEADER_COLOR = "#d62728"
FOLLOWER_COLOR = "#1f5fbf"
OBJECT_COLOR = "0.3"
THEORY_STYLE: dict[str, Any] = {"color": "black", "linestyle": "--", "linewidth": 1.6}
_LEADER_STYLE: dict[str, Any] = {"color": LEADER_COLOR, "linewidth": 2.6, "zorder": 2}
_FOLLOWER_STYLE: dict[str, Any] = {"color": FOLLOWER_COLOR, "linewidth": 0.9, "zorder": 2.5}
_BAND_ABOVE = 40  # more followers than this: draw their min-max band and median, not lines
_NOTE_BOX: dict[str, Any] = {"boxstyle": "round", "facecolor": "white", "alpha": 0.85}


# --------------------------------------------------------------------------------------------
# Public API


def plot_log(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Read the log at ``path`` and write its PNG figures into ``out_dir``; returns the paths.

    Raises LogError (not a readable log), ValueError (fewer than two samples) or OSError.
    """
    log = read_log(path)
    data = _prepare(log, Path(path).name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers = [_forces, _velocity, _top_view, _consensus]
    makers += [_LAW_PLOTS[name] for name in (data.law.plots if data.law is not None else ())]
    written = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # all-NaN spans, empty log axes: drawn as gaps
        for make in makers:
            fig, name = make(data)
            target = out / f"{name}.png"
            fig.savefig(target, dpi=DPI)
            written.append(target)
    return written


# --------------------------------------------------------------------------------------------
# Data


@dataclass
class _Data:
    """The log's series on one time base, plus what the figures need from the scenario."""

    name: str
    scenario: dict[str, str]
    t: np.ndarray  # (T,)
    force: np.ndarray  # (T, N, 2)
    contact_velocity: np.ndarray  # (T, N, 2)
    robot_position: np.ndarray  # (T, N, 2)
    position: np.ndarray  # (T, 2) object centre
    velocity: np.ndarray  # (T, 2)
    yaw: np.ndarray  # (T,)
    ref_t: np.ndarray  # (R,) R <= T; may be empty
    ref_position: np.ndarray
    ref_velocity: np.ndarray
    leader: int
    followers: np.ndarray  # robot indices
    law: Law | None  # its entry in the table of laws; None: unknown (no prediction lines)
    predicted: dict[str, float] | None
    gain: float
    speed_epsilon: float
    cut: bool
    label: str  # "CB-ANTS, N = 4"

    @property
    def prediction(self) -> str:
        """The law's prediction (`Law.prediction`), "" where the law is unknown."""
        return self.law.prediction if self.law is not None else ""

    @property
    def suffix(self) -> str:
        return f"  (log cut at t = {self.t[-1]:.2f} s)" if self.cut else ""

    def title(self, what: str) -> str:
        return f"{self.label}: {what}{self.suffix}\n{self.name}"


def _prepare(log: Log, name: str) -> _Data:
    ticks = min(len(log.robots["t"]), len(log.object["t"]))
    if ticks < 2:
        raise ValueError(f"{name}: log has no samples to plot ({ticks} tick(s))")
    n = log.robots["force_measured"].shape[1]
    if n == 0:
        raise ValueError(f"{name}: log has no robots to plot")
    sl = slice(0, ticks)
    refs = min(ticks, len(log.reference["t"]))
    scenario = log.scenario
    try:
        setup: TeamSetup | None = team_setup(log)
    except (KeyError, ValueError, ZeroDivisionError):  # a log of another version's scenario
        setup = None
    law_name = setup.followers.law if setup is not None else scenario.get("followers.law", "")
    law = law_named(law_name)
    predicted = team_predictions(setup) if setup is not None else None
    roles = log.robots["role"][sl]
    leader = int(np.argmax((roles == "leader").sum(axis=0))) if roles.size else 0
    label = law.label if law is not None else law_name or "run"
    return _Data(
        name=name,
        scenario=scenario,
        t=log.robots["t"][sl],
        force=log.robots["force_measured"][sl],
        contact_velocity=log.robots["contact_velocity"][sl],
        robot_position=log.robots["position"][sl],
        position=log.object["position"][sl],
        velocity=log.object["velocity"][sl],
        yaw=log.object["yaw"][sl],
        ref_t=log.reference["t"][:refs],
        ref_position=log.reference["position"][:refs],
        ref_velocity=log.reference["velocity"][:refs],
        leader=leader,
        followers=np.array([i for i in range(n) if i != leader], dtype=int),
        law=law,
        predicted=predicted,
        gain=setup.followers.push_gain if setup is not None else math.nan,
        speed_epsilon=setup.followers.speed_epsilon if setup is not None else 0.01,
        cut=not log.complete,
        label=f"{label}, N = {n}",
    )


def _float(text: str | None, default: float) -> float:
    try:
        return float(text) if text is not None else default
    except ValueError:
        return default


def _every(count: int) -> np.ndarray:
    """Indices decimating `count` samples to about MAX_POINTS, the last one kept."""
    if count <= MAX_POINTS:
        return np.arange(count)
    return np.unique(np.r_[np.arange(0, count, math.ceil(count / MAX_POINTS)), count - 1])


def _direction_prediction(d: _Data, magnitude: float) -> np.ndarray:
    """`magnitude` along the object's motion (T, 2); NaN below speed_epsilon (no direction)."""
    speed = np.hypot(d.velocity[:, 0], d.velocity[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = d.velocity / speed[:, None]
    unit[speed < d.speed_epsilon] = np.nan
    return magnitude * unit


# --------------------------------------------------------------------------------------------
# Drawing helpers


def _figure(rows: int, height: float, width: float = 9.0) -> tuple[Any, list[Any]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return fig, list(axes)


def _robot_lines(ax: Any, d: _Data, values: np.ndarray, idx: np.ndarray) -> None:
    """Per-robot series (T, N): the leader thick red, the followers thin blue over it (or
    their min-max band and median when there are many)."""
    t = d.t[idx]
    f = values[idx][:, d.followers]
    count = f.shape[1]
    if count > _BAND_ABOVE:
        ax.fill_between(
            t,
            np.nanmin(f, axis=1),
            np.nanmax(f, axis=1),
            color=FOLLOWER_COLOR,
            alpha=0.25,
            linewidth=0,
            label=f"followers ({count}): min-max",
        )
        ax.plot(t, np.nanmedian(f, axis=1), label="followers: median", **_FOLLOWER_STYLE)
    elif count:
        lines = ax.plot(t, f, **_FOLLOWER_STYLE)
        lines[0].set_label(f"followers ({count})" if count > 1 else "follower")
    ax.plot(t, values[idx, d.leader], label=f"leader (robot {d.leader + 1})", **_LEADER_STYLE)


def _note(ax: Any, text: str, where: str = "upper right") -> None:
    x, ha = (0.98, "right") if where.endswith("right") else (0.02, "left")
    y, va = (0.95, "top") if where.startswith("upper") else (0.05, "bottom")
    ax.text(x, y, text, transform=ax.transAxes, ha=ha, va=va, fontsize=9, bbox=_NOTE_BOX)


def _legend(ax: Any, **kwargs: Any) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, framealpha=0.85, **kwargs)


def _pad_ylim(ax: Any, series: Sequence[np.ndarray], scale: float = 0.0) -> None:
    """Y limits over the finite values of `series` with a margin.

    The range spans at least 10 % of `scale` (the largest magnitude of the quantity over all
    panels), so that numerical noise on an idle axis (1e-9 N) is not blown up to full height.
    """
    values = np.concatenate([np.ravel(s) for s in series])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return
    lo, hi = float(values.min()), float(values.max())
    least = 0.1 * scale if scale > 0 else 1e-9 * max(abs(lo), abs(hi), 1.0)
    if hi - lo < least:
        middle = 0.5 * (lo + hi)
        lo, hi = middle - 0.5 * least, middle + 0.5 * least
    margin = 0.08 * (hi - lo)
    ax.set_ylim(lo - margin, hi + margin)


def _scale(*arrays: np.ndarray) -> float:
    """The largest finite magnitude in `arrays` (0 if none)."""
    values = np.concatenate([np.abs(np.ravel(a)) for a in arrays])
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else 0.0


# --------------------------------------------------------------------------------------------
# Figures


def _forces(d: _Data) -> tuple[Any, str]:
    fig, axes = _figure(2, 6.4)
    fig.suptitle(d.title("measured force per robot (wrist sensor, force on the object)"))
    idx = _every(len(d.t))
    theory, label = None, ""
    if d.predicted is not None and d.prediction == SHARE:
        boost = d.predicted["boost"]
        theory = _direction_prediction(d, boost)
        label = rf"prediction $\mu_k M g / N$ = {boost:.3g} N along $v$"
    elif d.prediction == AMPLIFICATION and math.isfinite(d.gain):
        theory = d.gain * d.velocity
        label = f"prediction $K v$ per follower, K = {d.gain:g} N s/m"
    scale = _scale(d.force[idx])
    for k, ax in enumerate(axes):
        _robot_lines(ax, d, d.force[..., k], idx)
        series = [d.force[idx, :, k]]
        if theory is not None:
            ax.plot(d.t[idx], theory[idx, k], label=label, zorder=4, **THEORY_STYLE)
            series.append(theory[idx, k])
        _pad_ylim(ax, series, scale)
        ax.set_ylabel(f"$F_{'xy'[k]}$ (N)")
    _legend(axes[0], loc="best")
    if theory is None:
        _note(axes[0], "no prediction: unknown follower law or scenario metadata")
    return fig, "forces"


def _velocity(d: _Data) -> tuple[Any, str]:
    fig, axes = _figure(3, 8.0)
    fig.suptitle(d.title("velocity: robots' contact points and object vs leader's reference"))
    idx = _every(len(d.t))
    ridx = _every(len(d.ref_t))
    speed_of = np.hypot
    rows = [
        (d.contact_velocity[..., 0], d.velocity[:, 0], d.ref_velocity[:, 0], "$v_x$ (m/s)"),
        (d.contact_velocity[..., 1], d.velocity[:, 1], d.ref_velocity[:, 1], "$v_y$ (m/s)"),
        (
            speed_of(d.contact_velocity[..., 0], d.contact_velocity[..., 1]),
            speed_of(d.velocity[:, 0], d.velocity[:, 1]),
            speed_of(d.ref_velocity[:, 0], d.ref_velocity[:, 1]),
            "speed $|v|$ (m/s)",
        ),
    ]
    scale = _scale(rows[2][0][idx], rows[2][1][idx], rows[2][2][ridx])
    for ax, (robots, obj, ref, ylabel) in zip(axes, rows, strict=True):
        _robot_lines(ax, d, robots, idx)
        ax.plot(d.t[idx], obj[idx], color=OBJECT_COLOR, linewidth=1.4, label="object centre")
        if len(d.ref_t):
            ax.plot(d.ref_t[ridx], ref[ridx], label="leader's reference", zorder=4, **THEORY_STYLE)
        _pad_ylim(ax, [robots[idx], obj[idx], ref[ridx]], scale)
        ax.set_ylabel(ylabel)
    desired = _float(d.scenario.get("leader.speed"), math.nan)
    _legend(axes[0], loc="best")
    if math.isfinite(desired):
        line = axes[2].axhline(desired, color="0.5", linestyle=":", linewidth=1.2)
        axes[2].legend([line], [f"leader.speed {desired:g} m/s"], fontsize=8, loc="lower right")
    return fig, "velocity"


def _outline(d: _Data) -> np.ndarray | None:
    """The object's outline (K, 2) in its own frame, from the scenario; None if unknown."""
    try:
        size = tuple(float(v) for v in json.loads(d.scenario["object.size"]))
        return shape_outline(d.scenario.get("object.shape", "rectangle"), size)
    except (KeyError, ValueError, TypeError):
        return None


def _instants(d: _Data, outline: np.ndarray | None, radius: float) -> np.ndarray:
    """Up to 5 ticks, start and end included, evenly spaced along the object's path and at
    least one team width apart when the path is long enough (the drawings do not overlap)."""
    valid = np.flatnonzero(np.isfinite(d.position).all(axis=1))
    if valid.size == 0:
        return np.array([0])
    path = d.position[valid]
    travelled = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
    reach = np.hypot(*(d.robot_position[valid[0]] - path[0]).T).max() + radius
    if outline is not None:
        reach = max(reach, float(np.hypot(*outline.T).max()))
    count = int(np.clip(travelled[-1] // (2.0 * reach) + 1, 2, 5))
    targets = np.linspace(0.0, travelled[-1], count)
    picks = np.searchsorted(travelled, targets).clip(0, valid.size - 1)
    picks[-1] = valid.size - 1
    return valid[np.unique(picks)]


def _top_view(d: _Data) -> tuple[Any, str]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon

    outline = _outline(d)
    radius = _float(d.scenario.get("robots.radius"), 0.1)
    instants = _instants(d, outline, radius)
    valid = np.flatnonzero(np.isfinite(d.position).all(axis=1))
    shapes = {}
    if outline is not None:
        for k in instants:
            c, s = math.cos(d.yaw[k]), math.sin(d.yaw[k])
            shapes[k] = outline @ np.array([[c, s], [-s, c]]) + d.position[k]
    points = [d.position[valid], d.robot_position[instants].reshape(-1, 2), *shapes.values()]
    if len(d.ref_t):
        points.append(d.ref_position)
    cloud = np.concatenate(points)
    cloud = cloud[np.isfinite(cloud).all(axis=1)]
    if cloud.size == 0:
        cloud = np.zeros((1, 2))
    lo, hi = cloud.min(axis=0) - 2 * radius, cloud.max(axis=0) + 2 * radius
    hi[1] += 0.12 + 0.04 * (hi[1] - lo[1])  # room for the time labels
    aspect = max(hi[0] - lo[0], 1e-3) / max(hi[1] - lo[1], 1e-3)
    fig, (ax,) = _figure(1, float(np.clip(8.1 / aspect + 1.5, 2.6, 9.5)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.suptitle(d.title(f"top view, world frame ({len(instants)} instants)"))
    for j, k in enumerate(instants):
        fade = 0.35 + 0.65 * j / max(len(instants) - 1, 1)  # later instants darker
        if k in shapes:
            ax.add_patch(
                Polygon(shapes[k], facecolor="#f0c080", alpha=0.35, edgecolor="none", zorder=1)
            )
            ax.add_patch(
                Polygon(shapes[k], fill=False, edgecolor="#5a3a10", alpha=fade, lw=1.2, zorder=1)
            )
        for i in d.followers:
            ax.add_patch(
                Circle(
                    tuple(d.robot_position[k, i]),
                    radius,
                    facecolor=FOLLOWER_COLOR,
                    edgecolor="white",
                    lw=0.6,
                    zorder=2,
                )
            )
        ax.add_patch(
            Circle(
                tuple(d.robot_position[k, d.leader]),
                radius,
                facecolor=LEADER_COLOR,
                edgecolor="black",
                lw=0.8,
                zorder=3,
            )
        )
        tops = [d.robot_position[k, :, 1].max() + radius]
        if k in shapes:
            tops.append(shapes[k][:, 1].max())
        ax.annotate(
            f"t = {d.t[k]:.1f} s",
            (d.position[k, 0], max(tops)),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=8,
        )
    idx = _every(len(d.t))
    # the object's path broad and light underneath, the reference dashed on top: where the
    # object tracks it, both show (drawn the other way the path hid the reference)
    ax.plot(*d.position[idx].T, color=OBJECT_COLOR, linewidth=4.0, alpha=0.45, zorder=4)
    if len(d.ref_t):
        ax.plot(*d.ref_position[_every(len(d.ref_t))].T, zorder=4.5, **THEORY_STYLE)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    handles = [
        Line2D([], [], label="leader's reference path", **THEORY_STYLE),
        Line2D([], [], color=OBJECT_COLOR, lw=4.0, alpha=0.45, label="object centre path"),
        Line2D([], [], marker="o", ls="", color=LEADER_COLOR, ms=9, label="leader"),
        Line2D([], [], marker="o", ls="", color=FOLLOWER_COLOR, ms=9, label="followers"),
    ]
    if shapes:
        handles.insert(
            2,
            Polygon(
                [[0, 0]],
                facecolor="#f6d9b0",
                edgecolor="#5a3a10",
                label=f"object ({d.scenario.get('object.shape', '?')})",
            ),
        )
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    # Fit the figure's height to the equal-aspect box: lay out once, then resize.
    fig.canvas.draw()
    width, height = fig.get_size_inches()
    box = ax.get_position(original=True)
    wanted = box.width * width * (hi[1] - lo[1]) / (hi[0] - lo[0])
    fig.set_size_inches(width, float(np.clip(height + wanted - box.height * height, 2.4, 12.0)))
    return fig, "top_view"


def _consensus_errors(d: _Data) -> tuple[np.ndarray, np.ndarray, str]:
    """Worst follower's direction error (deg) and magnitude error per tick (NaN at rest)."""
    mask = np.zeros(d.force.shape[:2], dtype=bool)
    mask[:, d.followers] = True
    if d.prediction == AMPLIFICATION and math.isfinite(d.gain) and d.gain > 0:
        how = r"$|\,|F_i| / (K |v_i|) - 1\,|$"
    elif d.predicted is not None and d.predicted["boost"] > 0:
        how = r"$|\,|F_i| / (\mu_k M g / N) - 1\,|$"
    else:
        how = "(no prediction)"
    direction, magnitude = consensus_errors(
        d.force,
        d.velocity,
        d.contact_velocity,
        mask,
        law=d.law,
        boost=d.predicted["boost"] if d.predicted is not None else math.nan,
        gain=d.gain,
        speed_epsilon=d.speed_epsilon,
    )
    return direction, magnitude, how


def _consensus(d: _Data) -> tuple[Any, str]:
    fig, axes = _figure(2, 6.4)
    fig.suptitle(d.title("consensus error of the worst follower (log scale)"))
    if len(d.followers) == 0:
        for ax in axes:
            _note(ax, "no followers: nothing to converge", "upper left")
        return fig, "consensus"
    direction, magnitude, how = _consensus_errors(d)
    moving = np.flatnonzero(np.isfinite(direction))
    start = d.t[moving[0]] if moving.size else None
    idx = _every(len(d.t))
    panels = [
        (direction, r"(a) $|\angle(F_i, v)|$", "direction error (deg)", "deg"),
        (magnitude, f"(b) {how}", "magnitude error", ""),
    ]
    floor = FIT_FLOOR
    for ax, (error, name, ylabel, unit) in zip(axes, panels, strict=True):
        ax.set_ylabel(ylabel)
        shown = np.where(error > 0, error, np.nan)[idx]
        if not np.isfinite(shown).any():
            _note(ax, "no data: the object never moved faster than speed_epsilon", "upper left")
            continue
        ax.set_yscale("log")
        ax.plot(d.t[idx], shown, color=FOLLOWER_COLOR, linewidth=1.3, label="worst follower")
        if start is not None:
            ax.axvline(start, color="0.5", linestyle=":", linewidth=1.2, label="motion starts")
        after = d.t >= (start if start is not None else d.t[0])
        fit = exponential_fit(d.t[after], error[after], floor)
        peak = np.nanmax(error[after]) if after.any() else math.nan
        final = error[np.isfinite(error)][-1]
        if fit is None and peak < floor:
            text = f"no exponential fit: never above {floor:g}{unit and ' ' + unit}"
        elif fit is None:
            text = "no exponential fit"
        else:
            rate, intercept, (t0, t1) = fit
            tt = np.linspace(t0, t1, 50)
            ax.plot(tt, np.exp(intercept - rate * tt), label="exponential fit", **THEORY_STYLE)
            text = f"fitted rate {rate:.3g} 1/s  (t = {t0:.2f}..{t1:.2f} s)"
        u = unit and " " + unit
        ax.set_title(
            f"{name}: {text};  peak {peak:.3g}{u}, final {final:.3g}{u}", fontsize=9, loc="left"
        )
        _legend(ax, loc="lower left")
    axes[-1].set_xlim(d.t[0], d.t[-1])
    return fig, "consensus"


def _p_ants_forces(d: _Data) -> tuple[Any, str]:
    fig, axes = _figure(2, 6.4)
    amplification = d.predicted["amplification"] if d.predicted else math.nan
    what = "followers amplify the leader's force"
    if math.isfinite(amplification):
        what += f" (predicted x{amplification:.3g})"
    fig.suptitle(d.title(what))
    idx = _every(len(d.t))
    leader = d.force[:, d.leader]
    followers = d.force[:, d.followers].sum(axis=1)
    total = leader + followers
    count = len(d.followers)
    steady = idx[d.t[idx] >= d.t[-1] * (1.0 - STEADY_FRACTION)]  # where the speed is settled
    scale = _scale(followers[idx], total[idx], leader[idx])
    for k, ax in enumerate(axes):
        c = "xy"[k]
        t = d.t[idx]
        ax.plot(t, followers[idx, k], color=FOLLOWER_COLOR, lw=1.6, label="followers' sum")
        ax.plot(t, total[idx, k], color=OBJECT_COLOR, lw=1.3, label="total (leader + followers)")
        ax.plot(t, leader[idx, k], label="leader", **_LEADER_STYLE)
        series = [followers[idx, k], total[idx, k], leader[idx, k]]
        if math.isfinite(amplification):
            ax.plot(
                d.t[steady],
                amplification * leader[steady, k],
                label=f"predicted total {amplification:.3g} x leader (steady state)",
                zorder=4,
                **THEORY_STYLE,
            )
        if math.isfinite(d.gain):
            ax.plot(
                t,
                count * d.gain * d.velocity[idx, k],
                color="black",
                linestyle=":",
                linewidth=1.6,
                zorder=4,
                label=f"predicted followers' sum (N-1) K v, K = {d.gain:g} N s/m",
            )
        _pad_ylim(ax, series, scale)
        ax.set_ylabel(f"$F_{c}$ (N)")
    _legend(axes[0], loc="best")
    if not math.isfinite(amplification):
        _note(axes[1], "no predicted total: mu_v <= (N-1) K (the team accelerates)")
    return fig, "p_ants_forces"


# the laws' own figures (`Law.plots`), by name
_LAW_PLOTS = {"p_ants_forces": _p_ants_forces}


# --------------------------------------------------------------------------------------------
# Exponential fit
