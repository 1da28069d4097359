"""Timing shared by the benchmarks: the best of a few runs, which is the least disturbed by the
other work on a loaded 2-core machine, and the reference call the step figures are compared
with (one Pinocchio frame Jacobian, measured in the same run)."""

from __future__ import annotations

import time


def best_time(fn, number: int, repeat: int = 5) -> float:
    """Best time per call of ``fn`` over ``repeat`` runs of ``number`` calls, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def min_time(fn, window: float = 2e-4, budget: float = 0.6) -> float:
    """Least time per call of ``fn`` (s) over many short windows of about ``window`` s each, run
    for ``budget`` s: short windows are seldom interrupted by the other processes of a loaded
    machine, so the least of them is close to the undisturbed cost."""
    start = time.perf_counter()
    fn()
    one = max(time.perf_counter() - start, 1e-8)
    number = max(1, int(window / one))
    best = float("inf")
    end = time.perf_counter() + budget
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def jacobian_call_us() -> float:
    """Best time (us) of one ``pinocchio.computeFrameJacobian`` call from Python: the toolkit's
    default arm, hand frame, LOCAL_WORLD_ALIGNED, at a bent posture."""
    import pinocchio as pin

    from toolkit.arm.model import ArmModel

    arm = ArmModel.from_subject()
    model, data = arm.model, arm.model.createData()
    q = arm.neutral()
    q[3:7] = [0.1, 0.2, 0.5, 1.2]
    hand, lwa = arm.frame_id("hand"), pin.LOCAL_WORLD_ALIGNED
    return min_time(lambda: pin.computeFrameJacobian(model, data, q, hand, lwa)) * 1e6


def line(label: str, us: float, target_us: float | None = None, ref_us: float | None = None) -> str:
    """One printed figure: time, target, ratio to the reference Jacobian call, ok/MISSED."""
    ratio = "" if ref_us is None else f"; {us / ref_us:.1f} x one computeFrameJacobian call of {ref_us:.2f} us"
    if target_us is None:
        text = f"{label}: {us:.2f} us (reported, no target{ratio})"
    else:
        text = f"{label}: {us:.2f} us (target <= {target_us:g} us{ratio}) {'ok' if us <= target_us else 'MISSED'}"
    print(text)
    return text


def python_reference() -> float:
    """Wall time (s) of a fixed single-threaded pure-Python workload (float arithmetic and dict
    traffic, about 1 s on an idle core) for the figures of interpreted code (the analysis per log,
    the simulated reaches): a shared host can slow the interpreter much more than compiled loops
    (the analysis' numpy reference) or a Pinocchio call, and the other way round."""
    start = time.perf_counter()
    table: dict[int, float] = {}
    total = 0.0
    for i in range(5_000_000):
        x = (i % 97) * 0.5 + 1.0
        table[i & 1023] = x
        total += x / (1.0 + table.get((i * 7) & 1023, 0.0))
    assert total > 0
    return time.perf_counter() - start
