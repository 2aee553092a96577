"""Timing harness: warm-up, repeated runs, robust statistics."""

from __future__ import annotations

import gc
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Operation = Callable[[], object]
Setup = Callable[[bool], tuple[Operation, Mapping[str, Any]]]
"""``setup(quick)`` prepares the inputs and returns the operation to time and its parameters."""


@dataclass(frozen=True)
class BenchCase:
    """One named operation to time."""

    name: str
    """Stable dotted name, stage first (``risk.tdc.step``)."""
    setup: Setup
    """Builds the operation outside the timed region."""
    repeats: int = 30
    """Timed runs in a full benchmark."""
    quick_repeats: int = 3
    """Timed runs with ``--quick``."""
    warmup: int = 2
    """Untimed runs first (caches, JIT, lazy imports)."""
    self_timed: bool = False
    """The operation times its own steps and returns their durations (s) as an
    array; the statistics are over every step of every run (controllers time
    each solve of an encounter this way)."""


@dataclass(frozen=True)
class BenchResult:
    """Statistics of one case, as written to bench.json."""

    name: str
    median_s: float
    p95_s: float
    max_s: float
    min_s: float
    n: int
    params: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "median_s": self.median_s,
            "p95_s": self.p95_s,
            "max_s": self.max_s,
            "min_s": self.min_s,
            "n": self.n,
            **{k: v for k, v in self.params.items() if k not in ("name", "n")},
        }


def time_case(case: BenchCase, quick: bool = False) -> BenchResult:
    """Time ``case``: set up, warm up, then ``repeats`` runs with the GC paused."""
    operation, params = case.setup(quick)
    for _ in range(case.warmup):
        operation()
    repeats = case.quick_repeats if quick else case.repeats
    samples = np.empty(repeats)
    steps: list[np.ndarray] = []
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()  # a collection inside one sample would be noise, not the operation's cost
    try:
        for i in range(repeats):
            start = time.perf_counter()
            returned = operation()
            samples[i] = time.perf_counter() - start
            if case.self_timed:
                steps.append(np.asarray(returned, dtype=float).ravel())
    finally:
        if gc_was_enabled:
            gc.enable()
    if case.self_timed:
        samples = np.concatenate(steps)
    return BenchResult(
        name=case.name,
        median_s=float(np.median(samples)),
        p95_s=float(np.percentile(samples, 95)),
        max_s=float(samples.max()),
        min_s=float(samples.min()),
        n=len(samples),
        params=dict(params),
    )


def select_cases(cases: Sequence[BenchCase], only: Sequence[str]) -> list[BenchCase]:
    """Cases whose names start with one of ``only`` (all when empty)."""
    if not only:
        return list(cases)
    return [c for c in cases if any(c.name.startswith(prefix) for prefix in only)]


def run_benchmarks(
    cases: Sequence[BenchCase],
    quick: bool = False,
    on_result: Callable[[BenchResult], None] | None = None,
) -> list[BenchResult]:
    """Time every case in order; ``on_result`` sees each result as it is ready."""
    results = []
    for case in cases:
        result = time_case(case, quick)
        results.append(result)
        if on_result is not None:
            on_result(result)
    return results


def machine_facts() -> dict[str, Any]:
    """Where the numbers were measured."""
    import torch  # heavy: imported only when benchmarking

    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
    }
