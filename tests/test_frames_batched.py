"""Frames batched by size bucket (``Config.frame_batching``, ``nssjax.frames_batched``): the batched
path gives the frame loop's Results (embeddings, curves, postures; the same BVH from
``run_sequence``), ``"auto"`` is the loop on the CPU, and bad settings are refused."""

from __future__ import annotations

import dataclasses
from enum import Enum

import jax
import numpy as np
import pytest

import nssjax
import nssjax.frames_batched as fb
import nssjax.synth as S
from nssjax.errors import InvalidInputError
from nssjax.frozenmap import FrozenMap
from nssjax.manifold._padding import bucket_size
from nssjax.synth.skeleton import Proportions
from nssjax.types import Volume

BATCH_INFO = ("frame_batching", "batched_frames")  # what only the batched path records


def _same(a, b, path: str = "result") -> None:
    """``b`` equals ``a`` field by field (arrays exactly), timings and the batching notes aside."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, path
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), path
    elif isinstance(a, Enum):
        assert a is b, path
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, (dict, FrozenMap)):
        if path.endswith(".timings"):
            return  # seconds differ from run to run
        keys = [k for k in b if k not in BATCH_INFO] if path.endswith(".info") else list(b)
        assert list(a) == keys, path
        for k in a:
            _same(a[k], b[k], f"{path}[{k!r}]")
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif hasattr(a, "__dict__") and not isinstance(a, type):
        assert vars(a).keys() == vars(b).keys(), path
        for k in vars(a):
            _same(vars(a)[k], vars(b)[k], f"{path}.{k}")
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), path
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def frames() -> list[Volume]:
    """Two frames of two size buckets each (a 1.75 m walk, a 1.95 m waving body), at 50 mm, and an
    almost empty volume that nssjax.run refuses."""
    walk = S.synthesize(S.walking(n_frames=4), 50.0, frames=[0, 2]).volumes
    tall = S.synthesize(S.waving(n_frames=4, prop=Proportions(height_mm=1950.0)), 50.0, frames=[0, 2]).volumes
    empty = np.zeros((6, 6, 6), bool)
    empty[2, 2, 2:4] = True
    return [walk[0], tall[0], Volume(empty, 50.0), walk[1], tall[1]]


def test_the_frames_fall_into_two_size_buckets(frames):
    sizes = [bucket_size(int(v.occupancy.sum()), 64) for v in frames]
    assert sizes[0] == sizes[3] != sizes[1] == sizes[4]


@pytest.mark.parametrize(
    ("landmarks", "mode", "which"),
    # exact all-pairs Isomap under vmap, both buckets; 64 landmarks under lax.map, the walk's bucket
    # (one bucket: every bucket compiles its batched kernel anew)
    [(None, "vmap", [0, 1, 2, 3, 4]), (64, "map", [0, 2, 3])],
)
def test_batched_frames_give_the_loops_results(frames, landmarks, mode, which):
    vols = [frames[i] for i in which]
    cfg = nssjax.Config(landmarks=landmarks, frame_batching="loop")
    loop = fb.run_frames(vols, cfg)
    batched = fb.run_frames(vols, dataclasses.replace(cfg, frame_batching=mode, frame_batch_size=2))
    assert [r.status for r in loop] == [r.status for r in batched]
    bad = which.index(2)
    assert loop[bad].status is nssjax.Status.FAILED and loop[bad].error == batched[bad].error  # the loop ran it
    assert sum(r.posture is not None for r in loop) >= 2  # postures to compare, not only Nones
    for t, (a, b) in enumerate(zip(loop, batched, strict=True)):
        _same(a, b, f"frame {t}")
        if b.embedding is not None:  # the kernels really ran batched, two frames a call
            assert b.embedding.info["frame_batching"] == mode and b.embedding.info["batched_frames"] == 2
            assert b.embedding.method == ("exact" if landmarks is None else "landmark")


def test_batched_frames_with_the_ghost_test_give_the_loops_results(frames):
    """``cameras=`` (nssjax.run's ghost test on the first curve, then NSS again where it asks) on the
    walk's two frames seen by a 4-camera ring: the same Results batched. (The frames are the body's own
    voxels, not a carved hull: a hull's ghost limbs would also exercise the cleaned-volume rerun, but
    rendering and carving them and compiling their larger buckets took 150 s here.)"""
    walk = [frames[0], frames[3]]
    v0 = walk[0]
    rig = S.ring_rig(np.r_[v0.origin[:2] + (np.array(v0.shape[:2]) - 1) * v0.voxel_size[:2] / 2, 900.0], 4)
    cfg = nssjax.Config(frame_batching="loop")
    loop = fb.run_frames(walk, cfg, cameras=rig)
    batched = fb.run_frames(walk, dataclasses.replace(cfg, frame_batching="vmap", frame_batch_size=2), cameras=rig)
    assert all(r.ghosts is not None for r in loop)  # the ghost test ran on every frame
    for t, (a, b) in enumerate(zip(loop, batched, strict=True)):
        _same(a, b, f"frame {t}")


def test_a_sequence_gives_the_same_bvh_batched(tmp_path):
    vols = S.synthesize(S.walking(n_frames=6), 50.0).volumes
    paths = []
    for mode in ("loop", "vmap"):
        # batches of 2, as above: the compiled kernels are reused
        motion = nssjax.run_sequence(vols, nssjax.Config(frame_batching=mode, frame_batch_size=2), fps=10.0)
        assert all(r.embedding.info.get("frame_batching", "loop") == mode for r in motion.results)
        paths.append(tmp_path / f"{mode}.bvh")
        motion.to_bvh(paths[-1])
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_auto_is_the_loop_on_the_cpu_and_vmap_on_a_gpu(monkeypatch, frames):
    assert jax.default_backend() == "cpu"
    assert fb.frame_batching(nssjax.Config()) == "loop"
    assert fb.frame_batching(nssjax.Config(frame_batching="map")) == "map"

    def refuse(*a, **k):
        raise AssertionError("the loop must not batch")

    monkeypatch.setattr(fb, "embed_frames", refuse)
    assert fb.run_frames(frames[2:3], nssjax.Config())[0].status is nssjax.Status.FAILED
    for backend in ("gpu", "cuda", "tpu"):
        monkeypatch.setattr(jax, "default_backend", lambda b=backend: b)
        assert fb.frame_batching(nssjax.Config()) == "vmap"


@pytest.mark.parametrize(
    ("field", "value"),
    [("frame_batching", "gpu"), ("frame_batching", None), ("frame_batching", True), ("frame_batch_size", 0),
     ("frame_batch_size", 2.0), ("frame_batch_size", True), ("frame_batch_size", "8")],
)  # fmt: skip
def test_invalid_batching_settings_are_refused(field, value):
    with pytest.raises(InvalidInputError, match=field):
        nssjax.Config(**{field: value})


def test_embed_frames_refuses_the_loop(frames):
    with pytest.raises(ValueError, match="mode must be 'vmap' or 'map'"):
        fb.embed_frames(frames, nssjax.Config(), "loop")
