"""A small seeded slice of the standing fuzz campaign (experiments/fuzz.py, issue 28): every
family's generators and checks, a few cases each, no finding allowed. The campaign itself
(10,000 cases) runs outside CI; its last table is experiments/results/fuzz.md."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "fuzz.py"


@pytest.fixture(scope="module")
def fuzz():
    spec = importlib.util.spec_from_file_location("nssjax_fuzz", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["nssjax_fuzz"] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    import nssjax.cli  # noqa: F401  (imported here, not inside the first case's time: 20 s on a busy machine)
    import nssjax.io  # noqa: F401

    yield module
    sys.modules.pop("nssjax_fuzz", None)


# (family, cases): the in-process families; the subprocess ones (interrupt, determinism across
# processes) cost 5-20 s a case and run in the campaign only; the slice's command lines do not
# run the whole pipeline
SLICE = [("npz", 25), ("npy", 15), ("bvh", 30), ("toml", 15), ("cli", 8), ("volume", 4), ("sequence", 3)]


@pytest.mark.parametrize(("family", "cases"), SLICE, ids=[f for f, _ in SLICE])
def test_fuzz_slice(fuzz, family, cases):
    strategy = fuzz.cli_specs(quick=True) if family == "cli" else None
    stats = fuzz.run_family(family, cases, 0, time.monotonic() + 60.0, strategy=strategy)  # (cases bound it)
    assert stats.cases >= min(cases, 3)
    assert not stats.findings, "\n\n".join(f"{k}: {m}\nspec: {s}" for k, m, s in stats.findings)


def test_fuzz_checks_find_what_they_look_for(fuzz, monkeypatch):
    """The checks are able to fail: a loader that raises a raw exception, a curve node moved out
    of the volume, and a run that differs the second time are each reported."""
    import nssjax
    import nssjax.io as nio

    def broken(path, **_):
        raise KeyError("occupancy")

    monkeypatch.setattr(nio, "load_sequence", broken)
    with pytest.raises(fuzz.Finding, match="raw traceback.*KeyError"):
        fuzz.check_npz({"how": "bytes", "ops": [], "suffix": ".npz"})
    monkeypatch.undo()

    spec = {"kind": "body", "n": 3, "voxel": 100.0, "aniso": (1.0, 1.0, 1.0), "origin": 0.0, "seed": 0, "noise": 0.0}
    v = fuzz.make_volume(spec)
    res = nssjax.run(v, throw=False)
    assert res.skeleton is not None
    fuzz._check_result(v, res)  # the real result passes
    moved = np.array(res.skeleton.euclidean, dtype=np.float64)
    moved[0] += 10 * np.max(v.voxel_size)
    curve = dataclasses.replace(res.skeleton, euclidean=moved)
    with pytest.raises(fuzz.Finding, match="outside the volume's box"):
        fuzz._check_result(v, dataclasses.replace(res, skeleton=curve))

    calls = []
    real = nssjax.run

    def drifting(volume, *a, **k):
        out = real(volume, *a, **k)
        calls.append(1)
        if len(calls) == 2 and out.skeleton is not None:
            e = np.array(out.skeleton.euclidean)
            e[0] += 1e-3
            out = dataclasses.replace(out, skeleton=dataclasses.replace(out.skeleton, euclidean=e))
        return out

    monkeypatch.setattr(nssjax, "run", drifting)
    with pytest.raises(fuzz.Finding, match="determinism"):
        fuzz.check_volume(spec, repeat=True)


def test_journal_names_the_case_before_it_runs(fuzz, monkeypatch, tmp_path):
    """The journal holds a case's spec while the case runs (a process that dies names it), and its outcome after."""
    path = tmp_path / "journal.txt"
    seen = []

    def spy(spec):
        seen.append(repr(spec) in path.read_text(encoding="utf-8").splitlines()[-1])

    monkeypatch.setitem(fuzz.FAMILIES, "toml", dataclasses.replace(fuzz.FAMILIES["toml"], check=spy))
    with open(path, "w", encoding="utf-8") as journal:
        stats = fuzz.run_family("toml", 3, 0, time.monotonic() + 30.0, journal=journal)
    assert stats.cases == 3 and seen == [True] * 3
    lines = path.read_text(encoding="utf-8").splitlines()
    assert len(lines) == 6 and " toml #0 {" in lines[0] and lines[1].split()[0] == "ok"


def test_worker_turns_a_crash_into_a_finding(fuzz):
    """A case that kills its process (here SIGSEGV, as XLA did at the map limit) is a ``crash``
    finding with the worker's stderr, and the next case gets a fresh worker."""
    worker = fuzz.Worker(timeout_s=120.0)
    try:
        worker.call("selftest", {})
        with pytest.raises(fuzz.Finding, match="selftest finding"):
            worker.call("selftest", {"finding": True})
        with pytest.raises(fuzz.Finding, match=r"(?s)crash: .*died \(signal SIGSEGV\).*about to crash"):
            worker.call("selftest", {"crash": True})
        worker.call("selftest", {})
    finally:
        worker.close()


def test_campaign_runs_the_cases_asked_for(fuzz):
    """``--cases N`` splits N over the families by weight and runs N, not N - 1 (the seed-4 run
    of 10,000 ran 9,999: each family's share was rounded on its own)."""
    weights = [f.weight for f in fuzz.FAMILIES.values()]
    assert fuzz.allocate(len(weights), weights) == [1] * len(weights)
    for n in (10_000, 10_001, 12_345, 977):
        counts = fuzz.allocate(n, weights)
        assert sum(counts) == n and min(counts) >= 1
        # every family within one case of its share, except those raised to one case
        assert all(abs(c - n * w / sum(weights)) < 1 or c == 1 for c, w in zip(counts, weights, strict=True))
    assert sum(fuzz.allocate(3, weights)) == len(weights)  # fewer cases than families: one each
