"""Results travel between processes: ``pickle`` round trips of a real Result, Motion and Embedding
(a small 50 mm synthetic walk), equal field by field and still read-only after loading."""

from __future__ import annotations

import dataclasses
import pickle
from enum import Enum

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.frozenmap import FrozenMap
from nssjax.manifold.isomap import Embedding


@pytest.fixture(scope="module")
def motion() -> nssjax.Motion:
    seq = S.synthesize(S.walking(n_frames=4), 50.0)
    return nssjax.run_sequence(seq.volumes, fps=seq.fps)


def _assert_same(a, b, path: str = "x") -> None:
    """``b`` (loaded) equals ``a`` field by field: arrays by value, dtype and writeable flag."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), path
        assert a.flags.writeable == b.flags.writeable, f"{path}: writeable {a.flags.writeable} -> {b.flags.writeable}"
    elif isinstance(a, Enum):
        assert a is b, path
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, (dict, FrozenMap)):
        assert list(a) == list(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            _assert_same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif hasattr(a, "__dict__") and not isinstance(a, type):
        assert vars(a).keys() == vars(b).keys(), path
        for k in vars(a):
            _assert_same(vars(a)[k], vars(b)[k], f"{path}.{k}")
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), path
    else:
        assert a == b, path


def _assert_read_only(obj) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        obj.timings = {}
    with pytest.raises(TypeError):
        obj.timings["total"] = 0.0
    with pytest.raises(AttributeError):
        obj.timings.update({})


@pytest.mark.parametrize("protocol", [2, pickle.DEFAULT_PROTOCOL, pickle.HIGHEST_PROTOCOL])
def test_motion_result_and_embedding_round_trip(motion, protocol):
    result = motion.results[0]
    embedding = result.embedding
    assert isinstance(embedding, Embedding) and result.ok
    for obj in (motion, result, embedding):
        loaded = pickle.loads(pickle.dumps(obj, protocol=protocol))
        _assert_same(obj, loaded, type(obj).__name__)
        _assert_read_only(loaded)
    loaded = pickle.loads(pickle.dumps(motion, protocol=protocol))
    # the read-only arrays are read-only again (protocols < 5 alone would restore them writable)
    arrays = (loaded.root_positions, loaded.global_rotations, loaded.results[0].embedding.coords, loaded.joints)
    for a in arrays:
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a[...] = 0
    with pytest.raises(TypeError):
        loaded.results[0].embedding.info["method"] = "x"
    # what the loaded motion computes is what the original computes
    np.testing.assert_array_equal(loaded.joints, motion.joints)
    assert loaded.as_bvh().motion.tobytes() == motion.as_bvh().motion.tobytes()


def test_frozen_map_is_a_read_only_mapping_that_pickles():
    m = FrozenMap({"graph": 0.5, "total": 1.0})
    assert m == {"graph": 0.5, "total": 1.0} and dict(m) == {"graph": 0.5, "total": 1.0}
    assert m["total"] == 1.0 and m.get("x") is None and "graph" in m and len(m) == 2
    assert list(m) == ["graph", "total"] and m != {"graph": 0.5}
    with pytest.raises(TypeError):
        m["total"] = 2.0
    with pytest.raises(TypeError):
        del m["graph"]
    with pytest.raises(AttributeError):
        m._items = {}
    assert not hasattr(m, "__dict__")
    src = {"a": 1}
    m2 = FrozenMap(src)
    src["a"] = 2  # a copy: the caller's dict does not change it
    assert m2["a"] == 1
    loaded = pickle.loads(pickle.dumps(m))
    assert type(loaded) is FrozenMap and loaded == m
