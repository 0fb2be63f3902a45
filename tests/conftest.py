"""Test set-up: x64 available (library code casts to its configured dtype explicitly), a
persistent compilation cache so CI compiles each kernel once, and hypothesis settings for jit."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, settings


def _pin_worker() -> None:
    """Each pytest-xdist worker on a core of its own, when there are as many cores as workers
    (``NSSJAX_TEST_PIN=0`` turns it off): two JAX processes whose thread pools share two cores
    slow each other far beyond two-fold (a model fit 4.3x, experiments/results/concurrency_cpu.md;
    pinned 1.0x). The whole suite on 2 cores: 608 s pinned, 824 s unpinned (same tree)."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), os.environ.get("PYTEST_XDIST_WORKER_COUNT", "")
    if not (worker.startswith("gw") and count.isdigit()) or os.environ.get("NSSJAX_TEST_PIN") == "0":
        return
    try:
        cores = sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return
    if int(count) <= len(cores):
        share = len(cores) // int(count)
        i = int(worker[2:])
        os.sched_setaffinity(0, set(cores[i * share : (i + 1) * share]))


_pin_worker()
jax.config.update("jax_enable_x64", True)
_cache = os.environ.get("NSSJAX_TEST_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)

settings.register_profile(
    "nssjax",
    deadline=None,
    max_examples=25,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)
settings.load_profile("nssjax")

SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data, or a skip with the reason when the folder is absent (a user's clone)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent (it exists in CI)")
    return SHARED_DATA


def _rotation(axis, deg: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    t = np.radians(deg)
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * K @ K


@pytest.fixture(scope="session")
def folded_arms():
    """Joints (21, 3) of a standing body whose upper arms hang against the torso (3 degrees out,
    20 forward) and whose forearms are folded forward, the hands towards the midline."""
    import nssjax.synth as S
    from nssjax.synth.skeleton import joint_index as ji

    J = S.standing(arm_abduction_deg=3.0).joints[0].copy()
    up = J[ji("neck")] - J[ji("pelvis")]
    right = J[ji("r_shoulder")] - J[ji("l_shoulder")]
    fwd = np.cross(up, right) / np.linalg.norm(np.cross(up, right))
    for side in "lr":
        s, e, w, h = (ji(f"{side}_{n}") for n in ("shoulder", "elbow", "wrist", "hand_end"))
        R = _rotation(np.cross(up, fwd), 20.0)
        J[[e, w, h]] = J[s] + (J[[e, w, h]] - J[s]) @ R.T
        R = _rotation(up, 35.0 if side == "l" else -35.0) @ _rotation(np.cross(J[e] - J[s], fwd), 90.0)
        J[[w, h]] = J[e] + (J[[w, h]] - J[e]) @ R.T
    return J
