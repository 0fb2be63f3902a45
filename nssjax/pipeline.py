"""``run``: the one place that knows the order of the stages.

volume -> neighbourhood graph -> Isomap intrinsic space -> nonlinear spherical shells ->
principal-curve tree -> refinement -> Shepard back-projection = skeleton curve.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np

from .compiled import ensure_map_headroom
from .config import Config
from .errors import DisconnectedVolumeError, EmptyVolumeError, InvalidInputError, NssjaxError, TopologyNotFoundError
from .frozenmap import FrozenMap, pickles_read_only
from .kinematics.body import HUMAN_BRANCHING, HUMAN_LIMBS
from .kinematics.posture import Posture
from .kinematics.posture import posture as _posture
from .kinematics.proportions import human_proportions as _human_proportions
from .kinematics.settings import PostureConfig
from .manifold.isomap import Embedding, isomap
from .manifold.neighbours import Graph, Neighbours, neighbour_graph
from .refine.api import RefineReport
from .skeleton.ghosts import GhostReport, HullBeside, find_ghost_limbs, footprints
from .skeleton.nss import nss_skeleton
from .skeleton.prune import SkeletonCurve
from .skeleton.tree import ShellTree
from .types import Volume

__all__ = ["Status", "Result", "HullBeside", "repose", "run"]


class Status(Enum):
    """What NSS found; each member carries a message for people."""

    OK = "a tree of limbs at one or more branching nodes"
    SINGLE_CURVE = "one curve with no branching (an elongated body without limbs)"
    NO_LIMBS = "only a root: the volume has no elongated parts (a blob or sphere)"
    FAILED = "the frame could not be processed (see the error)"

    @property
    def message(self) -> str:
        return self.value


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Result:
    """Everything :func:`run` did to one volume.

    ``skeleton.point_node`` and ``embedding.coords`` index the graph's points;
    ``embedding.point_indices`` maps them to the volume's occupied voxels (``volume.indices()``).
    """

    volume: Volume
    status: Status
    embedding: Embedding | None
    shell_tree: ShellTree | None
    skeleton: SkeletonCurve | None
    warnings: tuple[str, ...]
    timings: FrozenMap
    error: str | None = None
    posture: Posture | None = None  # when the curve has a human's five limbs, else None
    refinement: RefineReport | None = None  # when run() refined the posture (Config.refine)
    posture_error: str | None = None  # why a curve (status OK) got no posture
    ghosts: GhostReport | None = None  # run(..., cameras=): the ghost-limb test on the first curve
    refused_posture: Posture | None = None  # the posture the proportion rule refused (a start for the sequence's fits)

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    @property
    def n_limbs(self) -> int:
        return 0 if self.skeleton is None else self.skeleton.n_limbs

    def summary(self) -> str:
        if self.skeleton is None:
            return f"{self.status.name}: {self.error or self.status.message}"
        return (
            f"{self.status.name}: {self.skeleton.n_limbs} limb(s) at {len(self.skeleton.branching)} branching "
            f"node(s), {self.skeleton.n_nodes} curve nodes, {len(self.warnings)} warning(s)"
        )


def _graph(volume: Volume, cfg: Config) -> Graph:
    rule = (
        Neighbours(epsilon_mm=cfg.epsilon_mm, components=cfg.components)
        if cfg.epsilon_mm is not None
        else Neighbours(connectivity=cfg.connectivity, components=cfg.components)
    )
    return neighbour_graph(volume, rule)


def _retry_worthy(curve: SkeletonCurve, nss) -> bool:
    """A curve with more limbs or branching nodes than a human's, NSS's own limits unset."""
    if nss.max_limbs is not None or nss.max_branching is not None:
        return False
    return curve.n_limbs > HUMAN_LIMBS or (curve.n_limbs == HUMAN_LIMBS and len(curve.branching) > HUMAN_BRANCHING)


def _posture_step(
    curve: SkeletonCurve, points, config: PostureConfig
) -> tuple[Posture | None, str | None, Posture | None]:
    """The posture stage on one curve: ``(posture, why there is none, the posture the proportion rule
    refused)``; a curve without a human's five limbs (or a degenerate frame on it) gives no posture, and
    the sequence pass fills the frame."""
    try:
        body = _posture(curve, points, config)
    except (TopologyNotFoundError, InvalidInputError) as exc:
        return None, str(exc), None
    why = _human_proportions(body)
    if why is not None:
        return None, f"posture refused: {why}", body
    return body, None, None


def repose(result: Result, posture: PostureConfig) -> Result:
    """``result`` with the posture stage (Chu et al., step 6) redone on its skeleton curve under other
    ``PostureConfig`` settings, NSS not redone: a quick way to see what a posture setting changes
    (``experiments/eval_accuracy.py --cv`` uses it for the posture stage's thresholds).

    The curve is the one the frame ended with: where ``Config.retry_topology`` redid NSS, the retried
    curve; whether another setting would have asked for that retry is not re-decided. Warnings and
    timings are the original run's; a refinement (``Config.refine``) is dropped, not redone.
    """
    if not isinstance(result, Result):
        raise InvalidInputError(f"repose needs an nssjax.Result, got {type(result).__name__}")
    if not isinstance(posture, PostureConfig):
        raise InvalidInputError(f"posture must be a PostureConfig, got {type(posture).__name__}")
    if result.status is not Status.OK or result.skeleton is None or result.embedding is None:
        return result
    body, why, refused = _posture_step(result.skeleton, result.embedding.points, posture)
    return dataclasses.replace(result, posture=body, posture_error=why, refused_posture=refused, refinement=None)


def _status(curve: SkeletonCurve) -> Status:
    if curve.branching and curve.limbs:
        return Status.OK
    if curve.n_nodes > 1:
        return Status.SINGLE_CURVE
    return Status.NO_LIMBS


def run(volume: Volume, config: Config | None = None, *, throw: bool = True, cameras=None) -> Result:
    """Skeleton curve of one voxel volume by Isomap and nonlinear spherical shells.

    Assumes nothing about the body: a volume with k limbs gives a curve with k limbs. With
    ``throw=False`` a volume that cannot be processed gives a Result with status FAILED and
    the error's message instead of raising (for batch use). ``config.refine`` (a
    ``nssjax.refine.RefineConfig``) polishes the posture, when there is one, against the
    voxels (``nssjax.refine.refine_posture``; ``Result.refinement`` its report).

    ``cameras`` (the ``nssjax.capture.Rig`` the volume was carved with) turns on the ghost test
    (``skeleton.ghosts``): limbs of the first curve that no camera sees apart from the rest of
    the hull (exclusivity below ``Config.ghost_threshold``) are ghosts of the visual hull; their
    voxels leave the volume and NSS runs again on the rest (``Result.volume`` is then the
    cleaned volume, ``Result.ghosts`` the test's report). Where the cleaned volume's curve still has
    more than five limbs and no posture, it keeps its five most exclusive (``Config.retry_ghosts``).
    A :class:`HullBeside` gives the rig with the rest of the frame's hull, for a volume that is one
    subject of several.

    Example:
        >>> import nssjax, nssjax.synth
        >>> result = nssjax.run(nssjax.synth.demo_volume(50.0))
        >>> result.status.name, result.n_limbs
        ('OK', 5)
    """
    if config is not None and not isinstance(config, Config):
        raise InvalidInputError(f"config must be an nssjax.Config, got {type(config).__name__} {config!r}")
    cfg = config or Config()
    return _run_frame(volume, cfg, throw=throw, refine=cfg.refine, cameras=cameras)


def _run_frame(volume: Volume, cfg: Config, *, throw: bool, refine, cameras, prepared=None) -> Result:
    """:func:`run` after its argument checks; ``refine``: the posture's refinement (``run``:
    ``cfg.refine``; ``run_sequence``'s frames: None, the motion is refined as a whole); ``prepared``:
    the ``(graph, embedding)`` of ``volume`` already computed (``nssjax.frames_batched``: frames
    batched on a GPU), else None."""
    dropped = ensure_map_headroom()  # a process near the kernel's limit on mappings dies compiling (compiled.py)
    result = _run_frame_on(volume, cfg, throw=throw, refine=refine, cameras=cameras, prepared=prepared)
    return dataclasses.replace(result, warnings=(dropped, *result.warnings)) if dropped else result


def _run_frame_on(volume: Volume, cfg: Config, *, throw: bool, refine, cameras, prepared=None) -> Result:
    if cameras is None:
        return _run(volume, cfg, throw=throw, refine=refine, prepared=prepared)
    t0 = time.perf_counter()
    first = _run(volume, dataclasses.replace(cfg, retry_topology=False), throw=throw, refine=None, prepared=prepared)
    if first.skeleton is None or not first.skeleton.limbs:
        return first
    curve = first.skeleton
    beside = cameras.points if isinstance(cameras, HullBeside) else None  # the rest of the hull: like the trunk
    cameras = cameras.cameras if isinstance(cameras, HullBeside) else cameras
    t = time.perf_counter()
    report, cleaned, n_drop = _ghost_round(volume, first, cameras, beside, cfg.ghost_threshold)
    t_ghosts = time.perf_counter() - t
    if report.removed:
        final = _run(cleaned, cfg, throw=throw, refine=refine)
        shares = ", ".join(f"{x:.2f}" for x in report.removed_exclusivity)
        note = (
            f"the ghost test removed {len(report.removed)} of {curve.n_limbs} limbs ({n_drop} voxels) that no "
            f"camera sees apart from the rest of the hull (exclusivity {shares} < {cfg.ghost_threshold:g}): ghosts of "
            "the visual hull"
        )
        warnings = (note, *final.warnings)
    elif refine is not None or (cfg.retry_topology and first.posture is None and first.status is Status.OK):
        final = _run(volume, cfg, throw=throw, refine=refine, prepared=prepared)
        warnings = final.warnings
    else:
        final, warnings = first, first.warnings
    too_many = final.status is Status.OK and final.skeleton.n_limbs > HUMAN_LIMBS
    if cfg.retry_ghosts and final.posture is None and too_many:
        t = time.perf_counter()  # ``cleaned``: the volume the ghost test left (``volume`` when it removed nothing)
        picked = _five_most_exclusive(cleaned, final, cameras, beside, cfg, throw, refine)
        t_ghosts += time.perf_counter() - t
        if picked is not None:  # the earlier curve's own warnings go with it
            final, retry_note = picked
            warnings = (*([note] if report.removed else []), retry_note, *final.warnings)
    timings = dict(final.timings)
    timings["ghosts"] = t_ghosts
    timings["total"] = time.perf_counter() - t0
    return dataclasses.replace(final, ghosts=report, warnings=tuple(warnings), timings=FrozenMap(timings))


def _ghost_round(volume: Volume, result: Result, cameras, beside, threshold: float, min_limbs: int = 0):
    """The ghost test on ``result``'s curve (of ``volume``): its report, the volume without the
    removed limbs' voxels (``volume`` itself when none) and how many voxels left. ``beside``: the
    rest of the frame's hull (``HullBeside.points``), covering the views like the trunk."""
    curve, emb = result.skeleton, result.embedding
    points = volume.points()[emb.point_indices]
    labels = np.asarray(curve.branch)[np.asarray(curve.point_node)]
    seen, seen_labels = points, labels
    if beside is not None:
        seen = np.concatenate([points, beside])
        seen_labels = np.concatenate([labels, np.full(len(beside), -1, dtype=labels.dtype)])
    uv, radius = footprints(cameras, seen, volume.voxel_mm)
    report = find_ghost_limbs(uv, radius, seen_labels, curve.n_limbs, threshold, min_limbs=min_limbs)
    if not report.removed:
        return report, volume, 0
    drop = np.isin(labels, report.removed)
    occ = volume.occupancy.copy()
    idx = volume.indices()[emb.point_indices[drop]]
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = False
    return report, dataclasses.replace(volume, occupancy=occ), int(drop.sum())


def _five_most_exclusive(volume: Volume, result: Result, cameras, beside, cfg: Config, throw: bool, refine):
    """``Config.retry_ghosts``: a curve that still has more limbs than a body's five after the ghost
    test keeps its five most exclusive (the least exclusive removed one at a time, whatever their
    exclusivity) and NSS runs again; ``(result, note)`` when that gives a posture (the proportion
    rule included), else None."""
    report, cleaned, n_drop = _ghost_round(volume, result, cameras, beside, 1.0, min_limbs=HUMAN_LIMBS)
    if not report.removed:
        return None
    again = _run(cleaned, cfg, throw=throw, refine=refine)
    if again.posture is None:
        return None
    shares = ", ".join(f"{x:.2f}" for x in report.removed_exclusivity)
    return again, (
        f"the curve still had {result.skeleton.n_limbs} limbs after the ghost test: its {len(report.removed)} least "
        f"exclusive ({shares}; {n_drop} voxels) were removed and NSS redone, which gave a posture (Config.retry_ghosts)"
    )


def _run(volume: Volume, cfg: Config, *, throw: bool, refine, prepared=None) -> Result:
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    report = None
    try:
        if not isinstance(volume, Volume):
            raise InvalidInputError(f"run needs an nssjax.Volume, got {type(volume).__name__}")
        volume.require_occupied(cfg.min_voxels, "nssjax.run")
        t = time.perf_counter()
        graph = _graph(volume, cfg) if prepared is None else prepared[0]
        timings["graph"] = time.perf_counter() - t if prepared is None else float(prepared[1].timings["graph"])
        if graph.dropped:
            warnings.append(
                f"the volume has {len(graph.dropped) + 1} connected components; kept the largest "
                f"({graph.n} voxels), dropped {list(graph.dropped)} voxels"
            )
        if graph.n < cfg.min_voxels:
            raise EmptyVolumeError(
                f"the largest connected component has {graph.n} voxels; nssjax.run needs at least "
                f"{cfg.min_voxels}. Check the carving or use a smaller voxel size"
            )
        if prepared is None:
            emb = isomap(graph, n_components=cfg.n_components, landmarks=cfg.landmarks, dtype=cfg.jax_dtype)
        else:
            emb = prepared[1]
        for k in ("geodesics", "mds", "landmarks", "residual"):
            if k in emb.timings:
                timings[k] = float(emb.timings[k])
        t = time.perf_counter()

        def skeleton(nss_cfg):
            return nss_skeleton(graph, emb, nss_cfg, dtype=cfg.jax_dtype)

        tree, curve = skeleton(cfg.nss)
        timings["nss"] = time.perf_counter() - t
        status = _status(curve)
        body = None
        why = None
        refused = None
        if status is Status.OK:
            t = time.perf_counter()
            body, why, refused = _posture_step(curve, emb.points, cfg.posture)
            if body is None and cfg.retry_topology and _retry_worthy(curve, cfg.nss):
                tree2, curve2 = skeleton(
                    dataclasses.replace(cfg.nss, max_limbs=HUMAN_LIMBS, max_branching=HUMAN_BRANCHING)
                )
                try:
                    body = _posture(curve2, emb.points, cfg.posture)
                except (TopologyNotFoundError, InvalidInputError):
                    body = None  # the retried curve gives none: the first curve stays
                if body is not None and _human_proportions(body) is not None:
                    body = None  # pruned and merged into a wrong tree (a limb fused to the body): no posture
                if body is not None:
                    why = None
                    warnings.append(
                        f"the curve had {curve.n_limbs} limbs at {len(curve.branching)} branching nodes, not a human's "
                        f"{HUMAN_LIMBS} at {HUMAN_BRANCHING}: NSS was redone keeping at most that many, its smallest "
                        "side branches pruned and its nearest branching nodes merged (Config.retry_topology)"
                    )
                    tree, curve = tree2, curve2
            timings["posture"] = time.perf_counter() - t
        warnings.extend(curve.warnings)
        if body is not None and not body.torso_seen:
            warnings.append(
                "the five limbs meet at one branching node (the torso's curve collapsed into it): chest and pelvis "
                "are that node's ends, the legs its two longest limbs"
            )
        if body is not None and not body.arms_seen:
            warnings.append(
                f"the arms leave the torso {body.arm_drop_mm:.0f} mm below the neck: the upper arms lie against it, "
                "so the posture's arm joints are those of the parts seen (forearms, hands); Posture.arms_seen is False"
            )
        if refine is not None and body is not None:
            from .sequence.refinement import refine_posture

            t = time.perf_counter()
            body, report = refine_posture(body, volume.points(), refine)
            timings["refine"] = time.perf_counter() - t
    except (DisconnectedVolumeError, EmptyVolumeError, InvalidInputError, NssjaxError) as exc:
        if throw:
            raise
        timings["total"] = time.perf_counter() - t0
        return Result(volume, Status.FAILED, None, None, None, tuple(warnings), FrozenMap(timings), str(exc))
    timings["total"] = time.perf_counter() - t0
    return Result(
        volume, status, emb, tree, curve, tuple(warnings), FrozenMap(timings), posture=body,
        refinement=report, posture_error=None if body is not None else why,
        refused_posture=refused if body is None else None,
    )  # fmt: skip
