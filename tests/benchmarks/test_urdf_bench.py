"""URDF validation speed (run by ``make bench``): a 30,000-joint chain against its target, beside a
3,000-joint chain measured in the same run (linear cost: about a tenth)."""

from __future__ import annotations

from tests.benchmarks.timing import best_time
from tests.test_urdf import _chain
from toolkit.arm.urdf import validate_urdf


def test_validation_of_a_30000_joint_chain():
    small, large = _chain(3_000), _chain(30_000)
    t_small = best_time(lambda: validate_urdf(small), 1, repeat=3)
    t_large = best_time(lambda: validate_urdf(large), 1, repeat=3)
    print(f"validate_urdf, 30,000-joint chain: {t_large:.2f} s (target <= 2 s) "
          f"{'ok' if t_large <= 2.0 else 'MISSED'}; {t_large / t_small:.1f} x the 3,000-joint chain (linear: ~10)")
    assert t_large / t_small < 40  # quadratic would be ~100
