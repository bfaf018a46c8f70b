"""What `aan bench` measures (its plumbing, not speed: the suite times nothing).

``simulate`` is replaced by a recorder on a fake clock, so each run's "duration" is a known function of the
options it was given; the keys then say which build each figure came from."""

from __future__ import annotations

import types

import pytest

import aan.bench as bench


@pytest.fixture
def fake_loop(monkeypatch):
    """simulate() records (robots, parallel, simd, fastmath) and advances a fake clock by a cost that tells the
    builds apart: the serial loop (what parallel="auto" gives one robot) 1 unit per robot-trial, the parallel
    loop 2, so a figure's value says which build it timed."""
    clock = [0.0]
    calls = []

    def simulate(robot, patient, reference, controller, *, q0, qd0, options, safety, workspace=None, **kw):
        import numpy as np

        B = max(np.atleast_2d(q0).shape[0], np.atleast_2d(patient.packed()).shape[0])
        parallel = options.parallel if options.parallel != "auto" else (B >= 16)
        calls.append((B, options.parallel, options.simd, options.fastmath))
        clock[0] += (2.0 if parallel else 1.0) * B * options.trials

    monkeypatch.setattr(bench, "simulate", simulate)
    monkeypatch.setattr(bench, "time", types.SimpleNamespace(perf_counter=lambda: clock[0]))  # bench's clock only
    return calls


def test_the_single_robot_figures_time_the_default_build_and_the_batches_the_parallel_one(fake_loop):
    out = bench._cao_benchmarks(batch=4, repeats=1)
    # one robot, 4 trials of 10 000 steps, 1 unit per trial on the serial loop: 1e4 "steps/s"
    assert out["single_steps_per_s"] == pytest.approx(4 * 10_000 / 4.0)
    assert out["single_steps_per_s_parallel"] == pytest.approx(4 * 10_000 / 8.0)
    assert (1, "auto", False, False) in fake_loop
    # every batched measurement ran the parallel loop (or a variant of it)
    assert all(p is True for B, p, _, _ in fake_loop if B > 1)
    assert out["batch_steps_per_s"] == pytest.approx(4 * 4 * 10_000 / (2.0 * 4 * 4))

    fake_loop.clear()
    han = bench.han_benchmarks(batch=4, repeats=1)
    assert han["han_single_steps_per_s"] == pytest.approx(4 * 4000 / 4.0)
    assert all(p == "auto" for B, p, _, _ in fake_loop if B == 1)
    assert all(p is True for B, p, _, _ in fake_loop if B > 1)


def test_every_bench_result_says_what_it_was_measured_on_and_by_which_code(fake_loop, monkeypatch):
    """``machine`` and ``provenance`` ride with the rates: the vector width follows NUMBA_CPU_FEATURES when it is
    set (the batch-vectorised loop's rate depends on it), else the host's features."""
    from numba.core import config

    out = bench.run_benchmarks(batch=4, repeats=1, cao=False, han=True, xu=False, startup=False)
    assert "han_single_steps_per_s" in out and "single_steps_per_s" not in out
    assert out["provenance"]["run"] == "bench" and out["provenance"]["parts"] == ["han"]
    assert out["provenance"]["batch"] == 4 and "numba" in out["provenance"]["packages"]
    m = out["machine"]
    assert m["vector_bits"] in (128, 256, 512) and m["cores"] >= 1 and m["cpu"]
    monkeypatch.setattr(config, "CPU_FEATURES", "+avx2,+avx512f,+fma")
    assert bench.machine()["vector_bits"] == 512
    monkeypatch.setattr(config, "CPU_FEATURES", "+avx2,-avx512f")
    assert bench.machine()["vector_bits"] == 256
    monkeypatch.setattr(config, "CPU_FEATURES", "+sse4.2,-avx2,-avx512f")
    assert bench.machine()["vector_bits"] == 128
