"""Memory: the analysis of a long run reads its log in bounded memory, and never loses a run.

A 6000 s run's analysis re-read its whole log at about three times the log's size: under a
1 GB limit the completed run was reported as "not a readable log (MemoryError)". The state
messages are now decoded a batch at a time into the arrays (`record.reader._CdrState`), a run's
log is read back with only the arrays the analysis needs (`simulation.ANALYSED_FIELDS`), and
a run whose analysis still runs out of memory is reported as the completed run it is.
"""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coop_manip.cli.main import main
from coop_manip.config.scenario import builtin_scenarios, load_scenario
from coop_manip.evaluation import analysis
from coop_manip.record import reader as log_module
from coop_manip.record.log import LOG_FIELDS, read_log
from coop_manip.runner import simulation
from coop_manip.runner.simulation import ANALYSED_FIELDS, analysed_fields, simulate

# In a fresh process: analyse a short log (every lazy import and library buffer made), then
# under an address-space cap of the log's size plus 16 MB analyse the long one as `simulate`
# does; then under a cap of half its size read it, and analyse it, again.
_CAPPED = r"""
import gc, json, os, resource, sys
from coop_manip.record.log import LogError, read_log
from coop_manip.runner import simulation

long, short = sys.argv[1], sys.argv[2]
size = os.path.getsize(long)


def analysed(path):
    result = simulation.RunResult(path=None, steps=0, sim_time=0.0, wall_time=0.0)
    simulation._analysed(result, path, None, simulation.ANALYSED_FIELDS)
    return result


def cap(extra):
    gc.collect()
    with open("/proc/self/status") as f:
        vm = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (vm + extra, resource.RLIM_INFINITY))


import numpy as np

analysed(short)
np.polyfit(np.arange(9.0), np.arange(9.0), 1), np.ones((64, 64)) @ np.ones((64, 64))  # BLAS
cap(size + 16 * 2**20)
fits = analysed(long)
out = {"fits": {k: repr(v) for k, v in fits.metrics.items()}, "fits_no_figures": fits.no_figures}
del fits
cap(size // 2)
try:
    read_log(long, fields=simulation.ANALYSED_FIELDS)
    out["read"] = "read"
except MemoryError:
    out["read"] = "MemoryError"
except LogError as error:
    out["read"] = f"LogError: {error}"
tight = analysed(long)
out |= {"tight": tight.metrics, "tight_no_figures": tight.no_figures}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def long_log(tmp_path_factory) -> Path:
    """60,000 ticks (as many as 1200 s at the default 50 Hz): a 40 MB log."""
    out = tmp_path_factory.mktemp("memory") / "long.mcap"
    scenario = load_scenario("cb-ants", ["sim.duration=120", "log.rate=500"])
    simulate(scenario, out=out, analyse=False)
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
def test_a_long_run_is_analysed_within_about_its_log_size_of_memory(tmp_path, long_log):
    # Issue 27 (second round), "A 6000 s run under a 1 GB memory limit". A 40 MB log, which
    # the old reader needed about 3 times the log's size to analyse (the log's size and
    # 80..96 MB more of address space here), the analysis now a little less than the log's
    # size. Under a cap of half of it, the reader raises MemoryError (never "not a readable
    # log") and the run has no figures, and says why.
    long, short = long_log, tmp_path / "short.mcap"
    scenario = load_scenario("cb-ants", ["sim.duration=6", "log.rate=500"])  # settled
    simulate(scenario, out=short, analyse=False)
    # malloc's fixed mmap threshold and one arena: freed arrays go back to the system, so
    # that the address space measured before each cap is the process's own; OpenBLAS's
    # buffers (made at its first call, in the short log's analysis) for one thread
    tunables = "glibc.malloc.mmap_threshold=65536:glibc.malloc.arena_max=1"
    env = os.environ | {"GLIBC_TUNABLES": tunables, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", _CAPPED, str(long), str(short)],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["fits_no_figures"] == ""
    expected = analysis.metrics(read_log(long))
    assert out["fits"] == {k: repr(v) for k, v in expected.items()}  # to the bit
    assert out["read"] == "MemoryError"
    assert out["tight"] == {}
    reason = out["tight_no_figures"]
    assert re.match(r"not enough memory to analyse the log of \d+ MB \(MemoryError", reason)
    assert reason.endswith("the run completed and its log is complete")


def test_a_run_whose_analysis_runs_out_of_memory_is_reported_completed(
    tmp_path, capsys, monkeypatch
):
    # The run completed: its log kept at --out and named, exit status 0, no figures; in
    # Python the result says why.
    def no_memory(log):
        raise MemoryError("Unable to allocate 7.02 MiB for an array")

    monkeypatch.setattr(analysis, "metrics", no_memory)
    out = tmp_path / "x.mcap"
    assert main(["run", "--set", "sim.duration=1", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines()[0] == str(out)
    assert "500 steps, 1.000 s simulated" in captured.out
    assert "not a readable log" not in captured.out + captured.err
    assert "figures n/a: not enough memory to analyse the log" in captured.out  # said why
    log = read_log(out)
    assert log.complete and len(log.robots["t"]) == 51
    assert log.metadata["summary"]["status"] == "completed"
    assert {p.name for p in tmp_path.iterdir()} == {"x.mcap"}

    result = simulate(load_scenario("cb-ants", ["sim.duration=1"]), out=tmp_path / "y.mcap")
    assert result.steps == 500 and result.metrics == {} and result.verdict is None
    assert re.fullmatch(
        r"not enough memory to analyse the log of \d+ kB \(MemoryError: Unable to allocate "
        r"7\.02 MiB for an array\); the run completed and its log is complete",
        result.no_figures,
    )
    in_memory = simulate(load_scenario("cb-ants", ["sim.duration=1"]))
    assert in_memory.metrics == {} and in_memory.no_figures.startswith(
        "not enough memory to analyse the log (MemoryError"
    )


def test_read_log_lets_a_memory_error_through(tmp_path, monkeypatch):
    # Out of memory the log may be fine: a MemoryError, not "not a readable log".
    out = tmp_path / "x.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=1"]), out=out, analyse=False)

    def no_memory(self, *args, **kwargs):
        raise MemoryError("no room")

    monkeypatch.setattr(log_module._Columns, "reserve", no_memory)
    with pytest.raises(MemoryError, match="no room"):
        read_log(out)


@pytest.mark.parametrize("name", sorted(set(builtin_scenarios()) - {"swarm-piano"}))
def test_the_analysed_fields_give_every_figure_of_the_whole_log(tmp_path, name):
    # simulate reads a run's log back with `analysed_fields` only: its figures, notes and
    # verdict are those of the whole log, to the bit, for every built-in scenario (but
    # swarm-piano: paper-square's law and path with 1000 robots, 4 s to build), over 11 s:
    # past the detach at 8 s, the hand-over and the release at 10 s, and the settling.
    scenario = load_scenario(name, ["sim.duration=11"])
    out = tmp_path / "x.mcap"
    result = simulate(scenario, out=out)
    whole = read_log(out)
    expected = analysis.metrics(whole)
    assert {k: repr(v) for k, v in result.metrics.items()} == {
        k: repr(v) for k, v in expected.items()
    }
    assert result.notes == analysis.not_applicable(whole)
    assert result.verdict == analysis.criterion(whole, expected)
    assert result.no_figures == ""
    kept = read_log(out, fields=analysed_fields(scenario))
    for group, names in LOG_FIELDS.items():
        for key in names:
            if f"{group}.{key}" in analysed_fields(scenario):
                a, b = getattr(kept, group)[key], getattr(whole, group)[key]
                assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
            else:
                assert key not in getattr(kept, group)


def test_read_log_fields(tmp_path, monkeypatch):
    out = tmp_path / "x.mcap"
    result = simulate(load_scenario("cb-ants", ["sim.duration=1"]), out=out)
    log = read_log(out, fields="robots.force_measured")  # one string is one field
    assert list(log.robots) == ["force_measured"] and log.object == {} and log.reference == {}
    assert read_log(out, fields=[]).robots == {}
    with pytest.raises(ValueError, match="unknown log fields"):
        read_log(out, fields=["robots.nothing"])
    with pytest.raises(TypeError):
        read_log(out, fields=[1])
    # an analysis that reads an array not in ANALYSED_FIELDS still gets it (the whole log)
    assert "robots.position" not in ANALYSED_FIELDS
    metrics = analysis.metrics

    def reads_positions(log):
        assert log.robots["position"].shape == (51, 4, 2)
        return metrics(log)

    monkeypatch.setattr(simulation.analysis, "metrics", reads_positions)
    again = simulate(load_scenario("cb-ants", ["sim.duration=1"]), out=tmp_path / "y.mcap")
    assert again.metrics == result.metrics


def test_a_log_is_read_in_little_more_than_its_arrays(tmp_path):
    # The reader's own peak (Python's allocations, tracemalloc): the arrays it returns and
    # a few batches of messages (4.3 MB here); the old one held every message's bytes and
    # two copies of the arrays besides (4 times the arrays: 16 MB more here).
    import tracemalloc

    out = tmp_path / "x.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=20", "log.rate=500"]), out=out, analyse=False)
    tracemalloc.start()
    try:
        log = read_log(out)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    arrays = sum(
        a.nbytes for group in (log.object, log.robots, log.reference) for a in group.values()
    )
    assert arrays > 5e6
    assert peak < arrays + 4 * log_module._BATCH_BYTES + 2**21, (peak, arrays)


def _rewritten(source: Path, target: Path, edits: dict[tuple[str, int], Any]) -> Path:
    """`source` written again with message k of a topic changed by edits[topic, k]."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(source, "rb") as f, open(target, "wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(g, compression=CompressionType.ZSTD, chunk_size=64 * 1024)
        writer.start(profile="", library="test")
        schemas = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(
                c.topic, c.message_encoding, schemas[c.schema_id], c.metadata
            )
            for cid, c in summary.channels.items()
        }
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        counts: dict[str, int] = {}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            k = counts[channel.topic] = counts.get(channel.topic, -1) + 1
            data = bytes(message.data)
            edit = edits.get((channel.topic, k))
            writer.add_message(
                channels[channel.id], message.log_time, edit(data) if edit else data,
                message.publish_time, message.sequence,
            )  # fmt: skip
        writer.finish()
    return target


def _short(data: bytes) -> bytes:
    return data[:100]


def _other_count(data: bytes) -> bytes:
    return data[:12] + struct.pack("<I", struct.unpack_from("<I", data, 12)[0] + 1) + data[16:]


def _other_id(data: bytes) -> bytes:  # the first robot's id, after the count
    return data[:16] + struct.pack("<I", struct.unpack_from("<I", data, 16)[0] + 7) + data[20:]


def _bad_role(data: bytes) -> bytes:
    at = data.rfind(b"follower")
    return data[:at] + b"\xff" + data[at + 1 :]


def test_the_reader_checks_and_decodes_across_batches_as_at_once(tmp_path, monkeypatch):
    # Batches of one message to a whole log: the same arrays, and of two bad messages in
    # different batches the same one named as when every message was decoded at once (a
    # changed count before a short message before changed ids before bad roles).
    out = tmp_path / "x.mcap"
    simulate(load_scenario("handover", ["sim.duration=12"]), out=out, analyse=False)
    robots = log_module.TOPIC_ROBOTS
    bad = {
        "short, then count": (
            {(robots, 40): _short, (robots, 550): _other_count},
            "the robot count changes between messages on /robots/state",
        ),
        "ids, then short": (
            {(robots, 60): _other_id, (robots, 560): _short},
            "bad message 560 on /robots/state: 100 bytes, expected at least",
        ),
        "roles, then ids": (
            {(robots, 50): _bad_role, (robots, 570): _other_id},
            "robot ids changed at t=11.4",
        ),
        "roles": ({(robots, 500): _bad_role}, "bad roles on /robots/state: 'utf-8' codec"),
    }
    files = {
        name: _rewritten(out, tmp_path / f"{k}.mcap", edits)
        for k, (name, (edits, _)) in enumerate(bad.items())
    }
    whole = read_log(out)
    for size in (1, 5000, log_module._BATCH_BYTES):
        monkeypatch.setattr(log_module, "_BATCH_BYTES", size)
        log = read_log(out)
        for group in ("object", "robots", "reference"):
            a, b = getattr(log, group), getattr(whole, group)
            assert list(a) == list(b)
            for key in a:
                assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key])
        for name, (_, message) in bad.items():
            with pytest.raises(log_module.LogError, match=re.escape(message)):
                read_log(files[name])
