"""The ``coop-manip`` command line (also ``python -m coop_manip``).

Usage::

    coop-manip run [SCENARIO|FILE.toml] [--set key=value]... [--out FILE.mcap] [--seed N]
                   [--quiet] [--force] [--check]
    coop-manip scenarios
    coop-manip inspect FILE.mcap [--json]
    coop-manip plot FILE.mcap [--out DIR]
    coop-manip render (FILE.mcap | SCENARIO) [--out FILE.mp4 | DIR] [--camera track|fixed]
    coop-manip sweep SPEC.toml [--workers K] [--backend local|ray] [--out DIR]
    coop-manip sweep-plot DIR [--x KEY] [--metric NAME]...

``run`` simulates a scenario (default ``cb-ants``) and logs it to MCAP (default
``runs/<name>-<digest>.mcap``, the next free ``-2``, ``-3``... where it exists), then prints
the measured figures beside the paper's predictions. ``scenarios`` lists the built-in
scenarios. ``inspect`` describes a log. ``plot`` writes the paper's figures of a log as PNGs
(``coop_manip.evaluation.plots``); ``render`` makes a video of a log or a scenario with
MuJoCo's renderer (``coop_manip.view.render``).

Exit statuses: 0 ok, 1 the run (or an unexpected step) failed, 2 bad input (scenario,
``--set``, output path, unreadable log, usage), 3 the simulation diverged, 4 the run missed
its own criterion (``run --check``, ``sweep --check``), 130 interrupted, 143 terminated.
Every error is one line on stderr starting ``coop-manip: error:`` (argparse usage errors
add a usage line); set ``COOP_MANIP_DEBUG=1`` to get the traceback of an unexpected error
instead. See docs/cli.md.

In Python: ``main(["run", "p-ants", "--set", "sim.duration=2"])`` returns the exit status.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, NoReturn

from coop_manip import __version__
from coop_manip.cli.console import (
    DEBUG_ENV,
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_MISSED,
    EXIT_OK,
    EXIT_TERMINATED,
    PROG,
)
from coop_manip.cli.console import error as _error
from coop_manip.common import (
    ProgressLine,
    cannot_write_in,
    fitting_name,
    signals_handled,
    signals_held,
    unnameable,
)
from coop_manip.common import clock as _clock
from coop_manip.common import describe as _describe
from coop_manip.common import one_line as _one_line
from coop_manip.config.laws import law_named
from coop_manip.config.scenario import DEFAULT_SCENARIO, ScenarioError

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_DIVERGED",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_MISSED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "Progress",
    "main",
]


MIN_REALTIME, MAX_REALTIME = 0.1, 1000.0  # --realtime: simulated s per wall-clock s
RUNS_DIR = "runs"
PROGRESS_MIN_DURATION = 5.0  # s of simulated time; shorter runs show no progress line

# Scenario keys `inspect` shows as text (all of them are in --json), in this order.
KEY_SETTINGS = (
    "object.support",
    "robots.count",
    "robots.placement",
    "object.shape",
    "object.size",
    "object.mass",
    "object.mu_k",
    "object.mu_v",
    "leader.trajectory",
    "leader.speed",
    "leader.law",
    "followers.law",
    "followers.gain",
    "sim.duration",
    "sim.timestep",
    "seed",
)


class BadInput(Exception):
    """A problem with what the user gave (exit status 2); the message is one line."""


# --------------------------------------------------------------------------------------------
# Output helpers


def _os_reason(exc: OSError) -> str:
    return exc.strerror or _one_line(exc) or type(exc).__name__


def _debug() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


class Progress:
    """A single updating progress line (``\\r``) on a terminal: percentage, time, ETA.

    Call it as ``simulate(..., progress=p)`` does, ``p(t, duration)``; ``clear()`` erases the
    line. It writes nothing unless ``stream`` is a TTY.
    """

    def __init__(self, stream: IO[str]) -> None:
        self.line = ProgressLine(stream)
        self.last_t = 0.0
        self._started: float | None = None

    def __call__(self, t: float, duration: float) -> None:
        self.last_t = t
        if not self.line.enabled:
            return
        now = time.perf_counter()
        if self._started is None:
            self._started = now
        fraction = min(max(t / duration, 0.0), 1.0) if duration > 0 else 1.0
        elapsed = now - self._started
        eta = _clock(elapsed * (1.0 - fraction) / fraction) if fraction > 0 else "?"
        self.line.show(f"{100 * fraction:5.1f}%  t = {t:.1f} / {duration:g} s  ETA {eta}")

    def clear(self) -> None:
        """Erase the line (if one was drawn)."""
        self.line.clear()


# --------------------------------------------------------------------------------------------
# run


def _is_file_source(source: str) -> bool:
    # the rule of coop_manip.config.scenario: a path ends in .toml or names an existing file
    return source.lower().endswith(".toml") or os.path.isfile(source)


def default_output(name: str, scenario: Any, *, force: bool = False) -> Path:
    """`runs/NAME-DIGEST.mcap`, DIGEST the first 8 hex digits of the resolved scenario's
    digest (`Scenario.digest`: every key, the seed included): runs that differ in any key
    get their own log. Where that file exists, without `force` the first free
    `NAME-DIGEST-K.mcap` (K = 2, 3, ...), so that rerunning a command never fails and never
    overwrites. A NAME too long for a file name (NAME_MAX bytes in all) is cut short, a
    hash of the whole name kept (`common.fitting_name`): names stay unique."""
    digest = scenario.digest()[:8]

    def named(k: int) -> Path:
        # a long name is shortened, a hash of it kept, so that the whole fits in NAME_MAX
        return Path(RUNS_DIR) / fitting_name(name, f"-{digest}{f'-{k}' if k > 1 else ''}.mcap")

    out, k = named(1), 2
    while not force and (out.exists() or out.is_symlink()):
        out, k = named(k), k + 1
    return out


def _check_regular(path: str | os.PathLike[str]) -> None:
    """Refuse a file to read that exists but is not a regular file (a FIFO would block the
    read for ever, a directory or a device is no file to read)."""
    from coop_manip.record.log import not_regular

    kind = not_regular(path)
    if kind is not None:
        raise BadInput(f"cannot read {os.fspath(path)}: {kind}, not a regular file")


def _check_scenario_source(source: str) -> None:
    """A scenario given as a file (a path ending in .toml) must be a regular file."""
    if source.lower().endswith(".toml"):
        _check_regular(source)


def _scenario_name(source: str) -> str:
    return Path(source).stem if _is_file_source(source) else source


def check_path_fits(path: Path) -> None:
    """A BadInput for a path the system cannot name (`common.unnameable`)."""
    why = unnameable(path)
    if why:
        raise BadInput(why)


def _check_output(out: Path, force: bool) -> None:
    """Refuse an output the system cannot name, that is a directory or any other
    non-regular file (a FIFO, a device: `--force` would replace it), or that exists without
    ``--force``."""
    check_path_fits(out)
    try:
        _check_existing(out, force)
    except OSError as exc:
        raise BadInput(f"cannot use {out}: {_os_reason(exc)}") from None


def _check_existing(out: Path, force: bool) -> None:
    if out.is_dir():
        raise BadInput(f"output {out} is a directory")
    if out.exists() and not out.is_file():
        raise BadInput(f"output {out} is not a regular file (a FIFO, a socket or a device)")
    if (out.exists() or out.is_symlink()) and not force:
        raise BadInput(f"refusing to overwrite {out} (use --force)")


def _make_directory(directory: Path) -> None:
    """Create the output directory (and its parents) and check it is writable."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"cannot create directory {directory}: {_os_reason(exc)}") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise BadInput(f"cannot write to directory {directory}: permission denied")


def _check_disk_space(scenario: Any, directory: Path) -> None:
    """Refuse a run whose log would not fit in the free space of `directory`."""
    import shutil

    import numpy as np

    from coop_manip.geometry.shapes import shape_outline
    from coop_manip.record.log import estimated_log_bytes

    obj = scenario.object
    vertices = len(
        shape_outline(obj.shape, tuple(obj.size), sides=obj.sides, vertices=np.array(obj.vertices))
    )
    ticks = int(scenario.sim.duration * scenario.log.rate) + 1
    needed = estimated_log_bytes(
        scenario.robots.count, ticks, foxglove=scenario.log.foxglove, outline_vertices=vertices
    )
    existing = directory.absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent  # the output folder may not exist yet
    free = shutil.disk_usage(existing).free
    if free == 0:  # a pseudo-filesystem (/proc, /sys) has no free space to speak of: try it
        refused = cannot_write_in(existing)
        if refused is not None:
            raise BadInput(f"cannot write in {existing}: {_os_reason(refused)}")
    if needed > free:
        raise BadInput(
            f"the log would need about {needed / 1e9:.3g} GB ({ticks} ticks x "
            f"{scenario.robots.count} robots) but {directory} has {free / 1e9:.3g} GB free "
            "(shorten sim.duration, lower log.rate, or set log.foxglove=false)"
        )


def _partial_path(out: Path) -> Path:
    """The temporary name the run writes to: hidden, in the output's directory, per process."""
    return out.with_name(fitting_name(out.name, f".{os.getpid()}.partial", before="."))


def _keep(partial: Path, out: Path, *, force: bool = True) -> Path | None:
    """Move a (possibly partial) log to its final name; returns where the log is, or None.

    Without `force` nothing is replaced: when `out` appeared while the run ran (another
    run with the same --out), the log is kept under a name of its own, `NAME.PID.mcap`
    beside it, and that is returned."""
    if not partial.exists():
        return None
    try:
        with signals_held():
            if force:
                os.replace(partial, out)
                return out
            own = fitting_name(out.stem, f".{os.getpid()}{out.suffix}")
            for target in (out, out.with_name(own)):
                try:
                    os.link(partial, target)  # never replaces: fails if target exists
                except FileExistsError:
                    continue
                partial.unlink()
                return target
    except OSError:
        return partial
    return partial


def _end_time(path: Path, fallback: float) -> float:
    """The last logged time of a (possibly cut) log, from its summary or chunk records."""
    from coop_manip.record.log import log_summary

    try:
        end = log_summary(path)["end_time"]
    except Exception:
        return fallback
    return fallback if end is None else float(end)


def _live_options(args: argparse.Namespace) -> None:
    """Refuse the live options without --live, and a pace that is not a positive number."""
    given = [
        name
        for name, value in (
            ("--host", args.host),
            ("--port", args.port),
            ("--realtime", args.realtime),
            ("--no-log", args.no_log or None),
            ("--hold", args.hold or None),
        )
        if value is not None
    ]
    if given and not args.live:
        raise BadInput(f"{', '.join(given)} go(es) with --live")
    if args.realtime is not None and not MIN_REALTIME <= args.realtime <= MAX_REALTIME:
        raise BadInput(
            f"--realtime must be a positive number from {MIN_REALTIME:g} to {MAX_REALTIME:g}, "
            f"got {args.realtime:g}"
        )
    if args.no_log and args.out:
        raise BadInput("--out and --no-log contradict each other")
    if args.port is not None and not 0 <= args.port <= 65535:
        raise BadInput(f"--port must be 0..65535, got {args.port}")


def _cmd_run(args: argparse.Namespace) -> int:
    from coop_manip.config.scenario import load_scenario

    _live_options(args)
    _check_scenario_source(args.scenario)
    try:
        scenario = load_scenario(args.scenario, args.set, seed=args.seed)
    except ScenarioError as exc:
        raise BadInput(str(exc)) from None
    name = _scenario_name(args.scenario)
    out = None
    if not args.no_log:
        out = Path(args.out) if args.out else default_output(name, scenario, force=args.force)
        _check_output(out, args.force)
        _check_disk_space(scenario, out.parent)

    from coop_manip.world.scene import build_scene  # MuJoCo is imported only here

    try:
        scene = build_scene(scenario)
    except ValueError as exc:
        raise BadInput(f"scenario cannot be built: {_one_line(exc)}") from None
    server = _live_server(args) if args.live else None  # before anything is written
    with contextlib.ExitStack() as stack:
        if server is not None:
            stack.callback(server.stop)
            stack.enter_context(_live_logging())
        if out is not None:
            _make_directory(out.parent)

        from coop_manip.runner.simulation import bound_warnings

        for warning in (*scene.notes, *bound_warnings(scenario)):
            print(f"{PROG}: warning: {warning}", file=sys.stderr)
        if scenario.leader.force_source == "live" and not args.live:
            print(
                f"{PROG}: warning: leader.force_source = live, but nobody can push without "
                "--live: the person's force stays 0",
                file=sys.stderr,
            )
        if out is not None:
            _warn_partials(out)
        if server is None:
            return _run(args, scenario, scene, out)
        from coop_manip.runner.live import PUSH_TOPIC

        print(
            f"{PROG}: live: serving {server.url} (Foxglove: Open connection, Foxglove "
            f"WebSocket; pushes on {PUSH_TOPIC}); layout docs/foxglove-live-layout.json",
            file=sys.stderr,
            flush=True,
        )
        try:
            return _run(args, scenario, scene, out, server)
        finally:
            note = server.refused_note()  # each kind was said once: the whole count
            if note:
                print(f"{PROG}: live: {note}", file=sys.stderr, flush=True)


def _live_server(args: argparse.Namespace) -> Any:
    """The live server, listening (a BadInput where the address cannot be served)."""
    from coop_manip.runner import live

    try:
        return live.LiveServer(
            host=live.DEFAULT_HOST if args.host is None else args.host,
            port=live.DEFAULT_PORT if args.port is None else args.port,
        )
    except live.LiveError as exc:
        raise BadInput(str(exc)) from None


def _partials(out: Path) -> list[Path]:
    """The hidden partial logs of `out` other runs made (`_partial_path`, any pid)."""
    import re

    found = []
    for path in out.parent.glob(".*.partial"):
        match = re.fullmatch(r"\.(.*)\.(\d+)\.partial", path.name)
        pid = match and match.group(2)
        if pid and path.name == fitting_name(out.name, f".{pid}.partial", before="."):
            found.append(path)
    return sorted(found)


def _warn_partials(out: Path) -> None:
    """Name the hidden partial logs of `out` that other runs made: a run writing it now
    (its writer's lock on it, `record.log.being_written`), or a run killed earlier."""
    from coop_manip.record.log import being_written

    for partial in _partials(out):
        if being_written(partial):
            pid = partial.name.rsplit(".", 2)[-2]
            print(
                f"{PROG}: warning: another run (pid {pid}) is writing {out} now (its log in "
                f"progress: {partial}); without --force the log that finishes second is kept "
                "beside it",
                file=sys.stderr,
            )
        else:
            print(
                f"{PROG}: warning: a log cut earlier is at {partial} (inspect reads it)",
                file=sys.stderr,
            )


@contextlib.contextmanager
def _live_logging() -> Any:
    """The live server's notes (refused client input) on stderr, as `coop-manip: live: ...`."""
    import logging

    logger = logging.getLogger("coop_manip.runner.live")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{PROG}: live: %(message)s"))
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)


def _run(
    args: argparse.Namespace, scenario: Any, scene: Any, out: Path | None, server: Any = None
) -> int:
    """Simulate (served live by `server`, if given) to `out` (None: no log), report, and
    with --hold keep serving until a signal."""
    from coop_manip.runner.simulation import Diverged, Interrupted, StopRequest, simulate

    partial = _partial_path(out) if out is not None else None
    duration = scenario.sim.duration
    progress = Progress(sys.stderr)
    progress.line.enabled &= not args.quiet and duration >= PROGRESS_MIN_DURATION
    live = None if server is None else server.sink(realtime=args.realtime or 1.0)

    def kept() -> Path | None:
        return None if partial is None else _keep(partial, out, force=args.force)

    # Until the command ends a signal only asks the run to stop (at a step boundary, or not
    # at all once it has finished): a storm of them never leaves the log at its hidden
    # temporary name, nor cuts the report short.
    stop = StopRequest()
    with signals_handled(stop):  # SIGINT and SIGTERM ask the run to stop
        try:
            served = {} if live is None else {"live": live, "analyse": partial is not None}
            result = simulate(
                scenario, out=partial, progress=progress, scene=scene, stop=stop, **served
            )
        except KeyboardInterrupt as exc:
            progress.clear()
            terminated = isinstance(exc, Interrupted) and exc.signal_number == signal.SIGTERM
            status = EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
            what = "terminated" if terminated else "interrupted"
            where = kept()
            if where is None:
                nothing = "no log (--no-log)" if out is None else "nothing written"
                before = (
                    f"at t={progress.last_t:.2f} s" if out is None else "before the log was opened"
                )
                print(f"{PROG}: {what} {before}; {nothing}", file=sys.stderr)
                return status
            t = _end_time(where, progress.last_t)
            print(f"{PROG}: {what} at t={t:.2f} s; log kept at {where}", file=sys.stderr)
            return status
        except Diverged as exc:
            progress.clear()
            where = kept()
            _error(f"{exc}; log kept at {where}" if where else str(exc))
            return EXIT_DIVERGED
        except Exception as exc:
            progress.clear()
            where = kept()
            if where is None and isinstance(exc, OSError) and out is not None:
                _error(f"cannot write {out}: {_os_reason(exc)}")
                return EXIT_BAD_INPUT
            at = f"at t={_end_time(where, progress.last_t):.2f} s" if where else "before logging"
            tail = f"log kept at {where}" if where else "no log written"
            _error(f"run failed {at}: {_describe(exc)}; {tail}")
            if _debug():
                raise
            return EXIT_FAILED
        progress.clear()
        if out is not None:
            where = kept()
            if where != out:
                if out.exists() and not args.force:
                    _error(
                        f"{out} appeared while the run ran (refusing to overwrite it); log "
                        f"kept at {where}"
                    )
                    return EXIT_BAD_INPUT
                _error(f"cannot move the finished log to {out}; log kept at {where}")
                return EXIT_FAILED
        _report(args, result, out, scenario.robots.count)
        if server is not None and args.hold and not stop.signal_number:
            print(
                f"{PROG}: live: the run is over; still serving {server.url} until Ctrl-C",
                file=sys.stderr,
                flush=True,
            )
            while not stop.signal_number:
                time.sleep(0.05)
        return _checked(args, result.verdict)


def _checked(args: argparse.Namespace, verdict: tuple[str, bool | None] | None) -> int:
    """--check: EXIT_MISSED where the run missed its own criterion (said on stderr), a
    warning where it was not judged; without --check, EXIT_OK."""
    if not getattr(args, "check", False):
        return EXIT_OK
    if verdict is not None and verdict[1] is False:
        print(f"{PROG}: check: FAILED: {verdict[0]}", file=sys.stderr, flush=True)
        return EXIT_MISSED
    if verdict is None or verdict[1] is None:
        why = "none of its own" if verdict is None else verdict[0]
        print(f"{PROG}: warning: --check: no verdict ({why})", file=sys.stderr, flush=True)
    return EXIT_OK


def _report(args: argparse.Namespace, result: Any, out: Path | None, count: int) -> None:
    """The run's output: the log's path, then (unless --quiet) its figures."""
    if out is not None:
        print(out, flush=True)
    if args.quiet:
        return
    from coop_manip.evaluation.analysis import format_report

    wall = result.wall_time
    factor = f"{result.sim_time / wall:.1f}x" if wall > 0 else "infinite"
    print(
        f"  {result.steps} steps, {result.sim_time:.3f} s simulated in {wall:.2f} s wall "
        f"({factor} real time){'; no log (--no-log)' if out is None else ''}",
        flush=True,
    )
    if "speed" in result.metrics:
        print()
        report = format_report(result.metrics, result.notes, result.verdict, count=count)
        print(report, flush=True)
    elif getattr(result, "no_figures", None):
        print(f"  figures n/a: {result.no_figures}", flush=True)


# --------------------------------------------------------------------------------------------
# scenarios


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from coop_manip.config.scenario import builtin_scenarios

    table = builtin_scenarios()
    width = max((len(name) for name in table), default=0)
    for name, description in table.items():
        print(f"{name:<{width}}  {description}".rstrip())
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# inspect


def _finite(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _figures(log: Any) -> tuple[dict[str, float], str]:
    """``analysis.metrics`` of a log, or ({}, why not) when the log does not allow them."""
    from coop_manip.evaluation import analysis

    if not log.scenario:
        return {}, "no scenario metadata: not a coop_manip run log"
    if len(log.robots["t"]) == 0 or len(log.object["t"]) == 0:
        return {}, "no state messages to measure"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import numpy as np

            with np.errstate(all="ignore"):
                return analysis.metrics(log), ""
    except (KeyError, ValueError, IndexError, ZeroDivisionError) as exc:
        return {}, f"cannot compute the figures: {_describe(exc)}"


def _changed_from_built_in(scenario: dict[str, str]) -> dict[str, Any] | None:
    """Where a run's description is a built-in's (a `run NAME --set ...`), that built-in's
    name and the keys the run changed, key -> [the built-in's value, the run's]; None for a
    run of a scenario file of its own (or of a built-in since changed beyond recognition)."""
    from coop_manip.config.scenario import builtin_scenarios, load_scenario

    description = scenario.get("description")
    names = [name for name, text in builtin_scenarios().items() if text == description]
    if len(names) != 1:
        return None
    try:
        base = load_scenario(names[0]).flat()
    except ScenarioError:
        return None
    keys = {
        key: [base[key], value]
        for key, value in sorted(scenario.items())
        if key in base and base[key] != value and key != "seed"
    }
    return {"built_in": names[0], "keys": keys}


def _resolved(log: Any) -> tuple[dict[str, dict[str, Any]], str]:
    """What the run resolved and used, by key: {"value", "unit", "note"} (the placement the
    scene builder used, the masses, the static friction, the leader's and the followers'
    gains, the force and torque limits), from the log's scenario rebuilt as the run built
    it; or ({}, why not)."""
    from coop_manip.agents.resolve import LEADER_GAINS
    from coop_manip.config.scenario import SCHEMA
    from coop_manip.evaluation.analysis import logged_scenario, team_setup
    from coop_manip.world.scene import build_scene

    try:
        scenario = logged_scenario(log)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = build_scene(scenario)
        setup = team_setup(log, scenario=scenario, scene=scene)
    except Exception as exc:  # a log of another version, a scene this one refuses
        return {}, f"cannot rebuild the run's scene: {_describe(exc)}"
    asked = scenario.robots.placement
    used, note = asked, "as asked"
    for line in scene.notes:
        if line.startswith("robots.placement:"):
            used = "balanced" if "balanced instead" in line else "uniform"
            note = f"asked {asked}: {line.removeprefix('robots.placement: ')}"
    out: dict[str, dict[str, Any]] = {}

    def put(key: str, value: Any, note: str = "", unit: str | None = None) -> None:
        spec = SCHEMA.get(key)
        shown = round(value, 6) if isinstance(value, float) else value
        unit = unit if unit is not None else (spec.unit if spec else "")
        out[key] = {"value": shown, "unit": unit, "note": note}

    def how(key: str, automatic: str = "auto") -> str:
        return automatic if key in setup.automatic else "as set"

    put("robots.placement", used, note)
    put("robots.mass", setup.robots.mass, how("robots.mass"))
    put("leader.mass", setup.robots.leader_mass, how("leader.mass"))
    if scenario.object.support == "floor":
        put("object.mu_s", setup.static_friction, how("object.mu_s", "auto: object.mu_k"))
    tuning = f"auto, leader.tuning {setup.leader.tuning}"
    for name in LEADER_GAINS:
        key = f"leader.{name}"
        put(key, float(getattr(setup.leader, name)), how(key, tuning))
    law = setup.followers.law
    put(
        "followers.omega_gain",
        setup.followers.rotation_damping,
        how("followers.omega_gain", f"auto, from the constants ({law})"),
    )
    put("robots.max_force", setup.robots.max_force, "each motor axis")
    put("robots.max_torque", setup.robots.max_torque)
    return out, ""


def _leader_of(log: Any) -> dict[str, Any]:
    """Who led the run: an agent (a log that coop_manip.runner.env wrote: its summary names
    the environment and the agent), a person, or the scripted leader robot."""
    summary = log.metadata.get("summary", {})
    scenario = log.scenario
    if "agent_env" in summary:
        return {
            "kind": "agent",
            "env": summary["agent_env"],
            "agent": summary.get("agent", ""),
            "text": f"an agent: {summary.get('agent') or 'unnamed'} through "
            f"{summary['agent_env']} (coop_manip.runner.env); the scenario's "
            f"leader.law {scenario.get('leader.law', '?')} did not run"
            + (", nor did the followers' laws" if summary["agent_env"] == "TeamEnv" else ""),
        }
    if scenario.get("leader.kind") == "human":
        source = scenario.get("leader.force_source", "profile")
        return {"kind": "human", "text": f"a person (leader.force_source {source})"}
    return {"kind": "robot", "text": f"robot 1, leader.law {scenario.get('leader.law', '?')}"}


def _inspect_data(path: str) -> dict[str, Any]:
    """Everything `inspect` shows; raises BadInput for a file that is not a readable log."""
    from coop_manip.record.log import LogError, log_summary, read_log, schemas

    _check_regular(path)  # a FIFO would block the read
    try:
        summary = log_summary(path)
        log = read_log(path)
    except LogError as exc:
        raise BadInput(str(exc)) from None
    except OSError as exc:
        raise BadInput(f"cannot read {path}: {_os_reason(exc)}") from None
    complete = bool(summary["complete"] and log.complete)
    if not complete and not any(log.message_counts.values()) and not log.damaged:
        size = Path(path).stat().st_size
        raise BadInput(
            f"{path} was cut before its first complete chunk ({size} bytes): nothing to read"
        )
    if summary["topics"]:
        channels = {
            topic: {"schema": info["schema"], "count": int(info["message_count"])}
            for topic, info in sorted(summary["topics"].items())
        }
    else:  # cut: counts of what was read; schema names as the format defines them
        known = {topic: name for topic, (name, _) in schemas().items()}
        channels = {
            topic: {"schema": known.get(topic, ""), "count": int(count)}
            for topic, count in sorted(log.message_counts.items())
        }
    duration = summary["duration"]
    if duration is None and len(log.robots["t"]):
        duration = float(log.robots["t"][-1] - log.robots["t"][0])
    figures, note = _figures(log)
    notes, verdict = {}, None
    if figures:
        from coop_manip.evaluation import analysis

        notes, verdict = analysis.not_applicable(log), analysis.criterion(log, figures)
    run = log.metadata.get("summary", {})
    changed = _changed_from_built_in(log.scenario)
    resolved, resolved_note = _resolved(log) if log.scenario else ({}, "no scenario metadata")
    return {
        "path": path,
        # how the run ended (the summary record): completed, diverged, interrupted, failed
        "run_status": run.get("status"),
        "cause": run.get("cause"),
        "diverged_at": _finite(float(run["diverged_at"])) if "diverged_at" in run else None,
        "damaged": list(log.damaged),  # chunks skipped: failed their CRC
        "complete": complete,
        # False for a complete file without a summary section (read through, record by record)
        "summary_section": bool(summary.get("summary_section", True)) if complete else False,
        "format_version": summary["format_version"],
        "library": summary["library"],
        "channels": channels,
        "message_count": sum(c["count"] for c in channels.values()),
        "duration": _finite(duration),
        "versions": dict(log.versions),
        "attachments": list(summary["attachments"]),
        "metadata_records": sorted(log.metadata),
        "scenario": dict(log.scenario),
        # the built-in whose description the run carries, and the keys the run changed
        "changed_from": changed,
        # what the run resolved and used ("auto" keys, the placement the builder chose)
        "resolved": resolved,
        "resolved_note": resolved_note,
        "led_by": _leader_of(log) if log.scenario else None,
        # what the command line warned of before the run (the "warnings" metadata record)
        "warnings": _warned(log),
        "metrics": {key: _finite(value) for key, value in figures.items()},
        "metrics_note": note,
        # predictions that do not apply over the last half, and why; the run's own criterion
        "not_applicable": notes,
        "criterion": None if verdict is None else {"text": verdict[0], "passed": verdict[1]},
        "_figures": figures,
    }


def _warned(log: Any) -> list[str]:
    """The log's "warnings" metadata record (what the command line warned of before the
    run), in the order they were given."""
    record = log.metadata.get("warnings", {})
    return [record[key] for key in sorted(record, key=lambda k: (len(k), k))]


def _run_ending(data: dict[str, Any]) -> str:
    """One line on a run that did not complete (its summary record), or ''."""
    status = data.get("run_status")
    if not status or status == "completed":
        return ""
    if status == "diverged":
        at = data.get("diverged_at")
        when = f" at t={at:.4f} s" if at is not None else ""
        return (
            f"the run diverged{when}: {data.get('cause') or 'cause unknown'}; the figures "
            "below include the blow-up"
        )
    return f"the run ended {status}"


def _incomplete_note(data: dict[str, Any]) -> str:
    return (
        f"log is incomplete (cut): read {data['message_count']} messages from its complete chunks"
    )


def _print_inspect(data: dict[str, Any]) -> None:
    from coop_manip.evaluation.analysis import format_report

    print(data["path"])
    ended = _run_ending(data)
    if ended:
        print(f"  {ended}")
    for line in data["damaged"]:
        print(f"  damaged: {line}")
    if not data["complete"]:
        print(f"  {_incomplete_note(data)}")
    versions = data["versions"]
    others = ", ".join(f"{k} {v}" for k, v in versions.items() if k != "format_version")
    rows = [
        (
            "status",
            (
                ("complete" if data["summary_section"] else "complete, without a summary section")
                if data["complete"]
                else "incomplete (cut)"
            )
            + (f", run {data['run_status']}" if data["run_status"] else ""),
        ),
        ("format", f"version {data['format_version'] or '?'}" + (f" ({others})" if others else "")),
        ("library", data["library"] or "?"),
        ("duration", "?" if data["duration"] is None else f"{data['duration']:.3f} s"),
        ("messages", str(data["message_count"])),
        ("attachments", ", ".join(data["attachments"]) or "none"),
        ("metadata", ", ".join(data["metadata_records"]) or "none"),
    ]
    for label, value in rows:
        print(f"  {label:<12} {value}")

    print("\nchannels")
    channels = data["channels"]
    tw = max((len(t) for t in channels), default=0)
    sw = max((len(c["schema"]) for c in channels.values()), default=0)
    for topic, c in channels.items():
        print(f"  {topic:<{tw}}  {c['schema']:<{sw}}  {c['count']:>8}")

    scenario = data["scenario"]
    print("\nscenario" + (f": {scenario['description']}" if scenario.get("description") else ""))
    shown = [k for k in KEY_SETTINGS if k in scenario]
    if scenario.get("object.support") == "floor":
        shown = [k for k in shown if k != "object.mu_v"]
    elif scenario.get("object.support") == "platform":
        shown = [k for k in shown if k != "object.mu_k"]
    law = law_named(scenario.get("followers.law"))
    if law is None or not law.gain:
        shown = [k for k in shown if k != "followers.gain"]
    changed = data["changed_from"]
    if changed and changed["keys"]:
        print(f"  as changed from the built-in {changed['built_in']}:")
        width = max(len(k) for k in changed["keys"])
        for key, (before, after) in changed["keys"].items():
            print(f"    {key:<{width}}  {after}  (was {before})")
    kw = max((len(k) for k in shown), default=0)
    for key in shown:
        print(f"  {key:<{kw}}  {scenario[key]}")
    if not shown:
        print("  (none)")
    if data["led_by"]:
        print(f"  {'led by':<{kw}}  {data['led_by']['text']}")

    if data["warnings"]:
        print("\nwarned before the run")
        for text in data["warnings"]:
            print(f"  warning: {text}")

    resolved = data["resolved"]
    print("\nresolved: what the run used")
    if not resolved:
        print(f"  {data['resolved_note'] or 'nothing to resolve'}")
    rw = max((len(k) for k in resolved), default=0)
    for key, item in resolved.items():
        value = f"{item['value']:.6g}" if isinstance(item["value"], float) else item["value"]
        unit = f" {item['unit']}" if item["unit"] else ""
        note = f"  ({item['note']})" if item["note"] else ""
        print(f"  {key:<{rw}}  {value}{unit}{note}")

    figures = data["_figures"]
    print("\nmeasured vs predicted (docs/reading-the-summary.md)")
    if "speed" not in figures:
        print(f"  {data['metrics_note'] or 'no figures'}")
        return
    verdict = data["criterion"]
    count = scenario.get("robots.count", "")
    print(
        format_report(
            figures,
            data["not_applicable"],
            None if verdict is None else (verdict["text"], verdict["passed"]),
            count=int(count) if count.isdigit() else None,
        )
    )
    if "follower_force_error" in figures:
        print(
            f"followers' mean force, smallest..largest (N): {figures['follower_force_min']:.4f}"
            f"..{figures['follower_force_max']:.4f}"
        )
        print("predicted: follower force mu_k*M*g/N, sum phi = (N-1)*mu_k*M*g/N, speed |v_d|")
    elif "amplification" in figures:
        print("predicted: amplification mu_v/(mu_v-(N-1)*K), total force mu_v*v, speed |v_d|")


def _cmd_inspect(args: argparse.Namespace) -> int:
    data = _inspect_data(args.file)
    if args.json:
        if not data["complete"]:
            print(f"{PROG}: warning: {_incomplete_note(data)}", file=sys.stderr)
        public = {k: v for k, v in data.items() if not k.startswith("_")}
        print(json.dumps(public, indent=2, allow_nan=False))
    else:
        _print_inspect(data)
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# Parser and entry point


class _Parser(argparse.ArgumentParser):
    """argparse, but errors go through main's return value (status 2), never sys.exit."""

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        if message:
            self._print_message(message, sys.stderr)
        raise _ParserExit(status)

    def error(self, message: str) -> NoReturn:
        """A bad value of an option (`argument --fps: ...`) is one line, as every other
        refusal; other usage errors (a missing or unknown command or option) show the usage
        first, as argparse does."""
        if message.startswith("argument "):
            print(f"{PROG}: error: {_one_line(message)} (see {self.prog} --help)", file=sys.stderr)
            raise _ParserExit(EXIT_BAD_INPUT)
        super().error(message)


class _ParserExit(Exception):
    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``coop-manip``."""
    parser = _Parser(
        prog=PROG,
        description="Teams of mobile robots carrying an object without communication "
        "(Force-ANTS: CB-ANTS / P-ANTS), simulated in MuJoCo and logged to MCAP.",
        epilog="Exit status: 0 ok, 1 run failed, 2 bad input, 3 diverged, 4 missed its "
        "criterion (--check), 130 interrupted, 143 terminated. "
        f"{DEBUG_ENV}=1 shows tracebacks of unexpected errors. See docs/cli.md.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser(
        "run",
        help="simulate a scenario and log it to MCAP",
        description="Simulate a scenario and log it to MCAP, then print the measured figures "
        "beside the paper's predictions.",
        allow_abbrev=False,
    )
    run.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        metavar="SCENARIO|FILE.toml",
        help=f"built-in name (see 'coop-manip scenarios') or TOML file (default: "
        f"{DEFAULT_SCENARIO})",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, value as TOML (repeatable; see docs/scenario-keys.md)",
    )
    run.add_argument(
        "--out",
        metavar="FILE.mcap",
        help=f"output log (default: {RUNS_DIR}/<name>-<digest>.mcap: the scenario's name or "
        "file stem and 8 hex digits of its resolved keys, seed included; -2, -3... where that "
        "exists)",
    )
    run.add_argument("--seed", type=int, metavar="N", help="random seed (overrides the scenario)")
    run.add_argument(
        "-q", "--quiet", action="store_true", help="no progress, print only the output path"
    )
    run.add_argument("-f", "--force", action="store_true", help="overwrite an existing output")
    run.add_argument(
        "--check",
        action="store_true",
        help=f"exit with status {EXIT_MISSED} when the run misses its own criterion (the "
        "summary's criterion line; docs/reading-the-summary.md)",
    )
    live = run.add_argument_group(
        "live", "serve the run to Foxglove while it runs (README: Live; docs/cli.md)"
    )
    live.add_argument(
        "--live",
        action="store_true",
        help="serve the run over the Foxglove WebSocket protocol, paced at real time; a "
        "person may push with leader.force_source = live",
    )
    live.add_argument(
        "--host", metavar="HOST", help="address to serve on (default 127.0.0.1: this machine only)"
    )
    live.add_argument("--port", type=int, metavar="PORT", help="port (default 8765; 0: a free one)")
    live.add_argument(
        "--realtime",
        type=float,
        metavar="FACTOR",
        help=f"simulated seconds per wall-clock second, {MIN_REALTIME:g} to {MAX_REALTIME:g} "
        "(default 1)",
    )
    live.add_argument("--no-log", action="store_true", help="write no log file")
    live.add_argument(
        "--hold", action="store_true", help="keep serving after the run ends, until Ctrl-C"
    )
    run.set_defaults(func=_cmd_run)

    scenarios = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios",
        description="List the built-in scenarios with their description.",
    )
    scenarios.set_defaults(func=_cmd_scenarios)

    inspect = sub.add_parser(
        "inspect",
        help="describe a run log",
        description="Describe a run log: channels, versions, scenario, and the measured "
        "figures beside the paper's predictions.",
        allow_abbrev=False,
    )
    inspect.add_argument("file", metavar="FILE.mcap", help="the log to describe")
    inspect.add_argument("--json", action="store_true", help="one JSON object on stdout")
    inspect.set_defaults(func=_cmd_inspect)

    from coop_manip.cli import plot, render, sweep  # matplotlib / GL / ray load only when used

    plot.add_parser(sub)
    render.add_parser(sub)
    sweep.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except _ParserExit as exc:
        return exc.status
    try:
        return args.func(args)
    except BadInput as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    except ScenarioError as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # stdout closed early (e.g. `| head`): stop quietly, without a second error at exit
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED
    except Exception as exc:
        if _debug():
            raise
        _error(f"unexpected {_describe(exc)} (set {DEBUG_ENV}=1 for the traceback)")
        return EXIT_FAILED
