"""The settings of the model-based refinement, validated in one place: ``RefineConfig`` holds what
is fitted (``FitProblem``: the objective and its bounds), how (``solver``: an optimistix
least-squares solver object, or ``LBFGSB`` for jaxopt's bounded L-BFGS-B; with the iteration
limits ``max_steps`` and ``shape_steps``) and on which voxels (``Sampling``).

>>> import optimistix as optx
>>> cfg = RefineConfig(FitProblem(smoothness_mm=1.0), optx.Dogleg(rtol=1e-5, atol=1e-5), Sampling(n_points=256))

Every piece is frozen and hashable: a ``RefineConfig`` is the static argument of one compilation
per setting and shape. It compares and hashes its solver by the solver's fields (arrays by value):
optimistix's solvers mostly hash themselves, but ``optx.GaussNewton`` holds a JAX array.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import numpy as np
import optimistix as optx

from ..constraints import InstanceOf, Integer, OneOf, Real, validate
from ..errors import InvalidInputError

__all__ = [
    "CAPS",
    "LBFGSB",
    "SOLVERS",
    "FitProblem",
    "RefineConfig",
    "Sampling",
    "Solver",
    "solver_name",
    "solver_named",
    "same_solver",
    "solver_settings",
    "solver_tolerances",
]

CAPS = ("none", "free", "all")

SOLVERS = ("lm", "gauss_newton", "dogleg", "lbfgsb")
"""The solvers by the names users type (``--refine``, a settings file's ``[pipeline.refine.solver] name``;
``solver_named``): ``lm``, ``gauss_newton``, ``dogleg``: ``optimistix.least_squares`` with
``optx.LevenbergMarquardt``, ``optx.GaussNewton``, ``optx.Dogleg`` (unbounded); ``lbfgsb``:
jaxopt's bounded L-BFGS-B (``LBFGSB``) on the sum of squares, with the box of
``FitProblem.max_rotation_deg`` / ``max_shift_mm`` around the model-free pose (optimistix has no
bounds)."""

_OPTX = {"lm": optx.LevenbergMarquardt, "gauss_newton": optx.GaussNewton, "dogleg": optx.Dogleg}


@dataclass(frozen=True)
class LBFGSB:
    """jaxopt's bounded L-BFGS-B as the refinement's solver (on the sum of squares, boxed by
    ``FitProblem.max_rotation_deg``, ``max_shift_mm`` and ``max_shape``).

    Args:
        tol: the gradient tolerance: converged when the projected gradient's norm is at most this.
    """

    tol: float = 1e-6

    _constraints = {"tol": Real(0.0, lo_open=True)}

    def __post_init__(self) -> None:
        validate(self)


Solver = optx.AbstractLeastSquaresSolver | LBFGSB
"""What ``RefineConfig.solver`` takes: any optimistix least-squares solver object, or ``LBFGSB``."""

_TOLERANCE = Real(0.0, lo_open=True)


def solver_named(name: str, rtol: float = 1e-6, atol: float = 1e-6) -> Solver:
    """The solver object of a name in ``SOLVERS`` (what ``--refine`` and a settings file type):
    ``optx.LevenbergMarquardt(rtol, atol)``, ``optx.GaussNewton``, ``optx.Dogleg``, or
    ``LBFGSB(tol=atol)``."""
    if not (isinstance(name, str) and name in SOLVERS):
        raise InvalidInputError(f"the refinement's solver must be one of {', '.join(SOLVERS)}, got {name!r}")
    for what, v in (("rtol", rtol), ("atol", atol)):
        if not _TOLERANCE.ok(v):
            raise InvalidInputError(f"the solver's {what} must be {_TOLERANCE.describe()}, got {v!r}")
    if name == "lbfgsb":
        return LBFGSB(tol=float(atol))
    return _OPTX[name](rtol=float(rtol), atol=float(atol))


def solver_name(solver: Solver) -> str:
    """The name in ``SOLVERS`` of a solver object (of the class ``solver_named`` makes), else its
    class's name (a user's own optimistix solver): what reports and summaries print."""
    if isinstance(solver, LBFGSB):
        return "lbfgsb"
    return next((n for n, cls in _OPTX.items() if type(solver) is cls), type(solver).__name__)


def solver_settings(solver: Solver) -> dict:
    """A solver as plain data: its ``name`` (``solver_name``) and tolerances (``rtol``, ``atol``;
    ``LBFGSB``: ``tol``), what the run report and a settings file's ``[pipeline.refine.solver]`` table hold;
    ``solver_named(**it)`` (``tol`` as ``atol``) gives back a solver ``solver_named`` made."""
    if isinstance(solver, LBFGSB):
        return {"name": "lbfgsb", "tol": solver.tol}
    out: dict = {"name": solver_name(solver)}
    for k in ("rtol", "atol"):
        if hasattr(solver, k):
            out[k] = float(getattr(solver, k))
    return out


def solver_tolerances(solver: Solver) -> tuple[float, float]:
    """``(rtol, atol)`` of a solver (``LBFGSB``: its ``tol`` for both): what a solver named instead
    of it (``--refine`` over a settings file) keeps."""
    if isinstance(solver, LBFGSB):
        return solver.tol, solver.tol
    return float(getattr(solver, "rtol", 1e-6)), float(getattr(solver, "atol", 1e-6))


@dataclass(frozen=True)
class FitProblem:
    """What the refinement fits: the objective (its terms and weights) and the bounds of the
    bounded solver.

    Args:
        tau_mm: softness of the minimum over bodies (and over voxels in the coverage term).
        hinge_mm: softness of the outside-only data term ``h softplus(d / h)``: a voxel inside the
            model costs (almost) nothing, one outside costs its distance to the surface.
        slack_voxels: tolerance, in voxels, before a voxel outside the model or a model point
            outside the volume costs. 0 by measurement (experiments/results/refine.md): at 25 mm
            the mean per-clip joint-error reduction was 18% with half a voxel, 24% with a quarter,
            27% with none; a slack is a dead zone in which the joints drift by up to its size.
        robust_mm: scale ``c`` of the Cauchy loss on the data term, ``c sqrt(log(1 + (r / c)^2))``:
            voxels much farther than ``c`` from the model (a foot cut off the leg, carving
            artefacts) stop pulling on it; 0 is plain least squares.
        volume_weight: weight of the term that asks the model's points (``surface_samples``) to lie
            inside the volume, read from its signed distance field (limbs cannot shrink into the
            torso or leave the voxels); 0 switches it off.
        samples_per_body, samples_around: stations per body axis of that term, and points around
            the circumference at each station.
        caps: which capsule caps that term also samples (``model.cap_samples``: each cap's pole and
            a ring of ``samples_around`` points 45 degrees off it): ``"none"``, ``"free"`` (the
            distal caps of the bodies nothing continues, the hands' and feet's ends) or ``"all"``
            (both caps of every capsule). Without them nothing in that term stops a limb's end
            from reaching past the volume's. ``"none"`` by measurement
            (experiments/results/refine.md, LM at 25 mm): the mean per-clip joint-error
            reduction was 22% without caps, 20% with ``"free"``, 20% with ``"all"``. The
            sequence pass's limb lengths are off by several percent (waving: upper arm -8%, lower
            arm +4%), and a too-long limb's cap held inside the volume's end turns the pose to
            absorb the length (the elbow moves off the arm's axis) instead of leaving the
            length error where it is.
        prior_mm: weight (mm per radian, per 100 mm of root shift) of the closeness to the
            model-free pose; keeps directions the surface does not see (a limb's twist) in place.
        trunk_prior_mm: the same for the root's shift and the torso's rotation (see ``residuals``).
        smoothness_mm: weight (mm per radian per frame^2) of the second difference over frames of
            the increments; > 0 solves a sequence's frames jointly, 0 frame by frame (batched).
        shape_rounds: rounds of the sequence-level shape stage in ``refine_motion`` (``refine.shape``):
            each fits the lengths, radii and limb-root offsets shared by all frames (sides tied) to
            every frame with its pose fixed, then refits every frame's pose on the new model; 0
            keeps the sequence pass's model (the default, by measurement: at 25 mm the shape stage
            lowers the surface cost by a third yet raises the joint error on 4 of the 5 clips of
            experiments/results/refine.md, mean per-clip reduction 27% -> 23% after one round: the
            capsules' best surface fit, the torso's radius 14-17% thinner, is not the joints'
            best). ``refine_frame`` (one frame) never fits a shape.
        shape_prior_mm: weight (mm per unit of log-scale, per 100 mm of offset, per frame) of the
            closeness to the sequence pass's model.
        max_shape: the box of ``LBFGSB`` on each shape component (log-scale; 100 mm of offset).
        max_rotation_deg, max_shift_mm: the box of ``LBFGSB`` (per rotation-vector component of each
            joint's increment, per root coordinate).
    """

    tau_mm: float = 5.0
    hinge_mm: float = 3.0
    slack_voxels: float = 0.0
    robust_mm: float = 10.0
    volume_weight: float = 1.0
    samples_per_body: int = 10
    samples_around: int = 6
    caps: str = "none"
    prior_mm: float = 10.0
    trunk_prior_mm: float = 3000.0
    smoothness_mm: float = 0.0
    shape_rounds: int = 0
    shape_prior_mm: float = 20.0
    max_shape: float = 0.3
    max_rotation_deg: float = 30.0
    max_shift_mm: float = 100.0

    _constraints = {
        "caps": OneOf(*CAPS),
        **dict.fromkeys(("samples_per_body", "samples_around"), Integer(1)),
        "shape_rounds": Integer(0),
        **dict.fromkeys(
            ("tau_mm", "hinge_mm", "max_rotation_deg", "max_shift_mm", "max_shape"), Real(0.0, lo_open=True)
        ),
        # zero allowed: with prior_mm == smoothness_mm == 0 the solver's damping still regularizes unseen directions
        **dict.fromkeys(
            ("slack_voxels", "robust_mm", "volume_weight", "prior_mm", "trunk_prior_mm", "smoothness_mm"), Real(0.0)
        ),
        "shape_prior_mm": Real(0.0),
    }

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Sampling:
    """Which voxels of a frame the refinement fits.

    Args:
        n_points: voxels used per frame: more are subsampled (fixed seed), fewer padded and masked,
            so one compilation serves every frame.
        min_points: fewer voxels than this in a frame is an ``EmptyVolumeError``.
        seed: subsampling seed.
    """

    n_points: int = 384
    min_points: int = 20
    seed: int = 0

    _constraints = dict.fromkeys(("n_points", "min_points"), Integer(1))

    def __post_init__(self) -> None:
        validate(self)


def _solver_key(solver) -> tuple:
    """What a solver is compared and hashed by: its pytree structure (static fields, the class)
    and its leaves, arrays by value. Not every optimistix solver hashes itself (``optx.GaussNewton``
    holds its learning rate as a JAX array); this key does, so that equal solvers are one jit key."""
    leaves, treedef = jax.tree_util.tree_flatten(solver)
    return treedef, tuple(_leaf_key(x) for x in leaves)


def _leaf_key(x):
    if isinstance(x, jax.Array | np.ndarray | np.generic):
        a = np.asarray(x)
        return ("array", a.dtype.str, a.shape, a.tobytes())
    return x


def same_solver(a: Solver, b: Solver) -> bool:
    """Whether two solvers are equal (``RefineConfig``'s comparison of its solver)."""
    return _solver_key(a) == _solver_key(b)


@dataclass(frozen=True, eq=False)
class RefineConfig:
    """Settings of the refinement (hashable: one compilation per setting and shape).

    Args:
        problem: what is fitted (``FitProblem``: the objective's terms, weights and bounds).
        solver: how: an optimistix least-squares solver object (default
            ``optx.LevenbergMarquardt(rtol=1e-6, atol=1e-6)``; ``optx.GaussNewton``, ``optx.Dogleg``
            or any ``optx.AbstractLeastSquaresSolver``: unbounded) or ``LBFGSB`` (jaxopt's bounded
            L-BFGS-B, boxed by the problem's ``max_rotation_deg``, ``max_shift_mm``, ``max_shape``).
            ``solver_named`` makes one from its name in ``SOLVERS``.
        sampling: on which voxels (``Sampling``: how many per frame, the fewest, the seed).
        max_steps: iterations at most (per frame, or for the whole sequence when solved jointly).
        shape_steps: iterations at most of each shape fit.
    """

    problem: FitProblem = field(default_factory=FitProblem)
    solver: Solver = field(default_factory=lambda: optx.LevenbergMarquardt(rtol=1e-6, atol=1e-6))
    sampling: Sampling = field(default_factory=Sampling)
    max_steps: int = 40
    shape_steps: int = 40

    _constraints = {
        "problem": InstanceOf(FitProblem, "a nssjax.refine.FitProblem"),
        "solver": InstanceOf(
            (optx.AbstractLeastSquaresSolver, LBFGSB), "an optimistix least-squares solver or a nssjax.refine.LBFGSB"
        ),
        **dict.fromkeys(("max_steps", "shape_steps"), Integer(1)),
        "sampling": InstanceOf(Sampling, "a nssjax.refine.Sampling"),
    }

    def __post_init__(self) -> None:
        validate(self)
        try:
            hash(self)
        except TypeError as exc:
            raise InvalidInputError(f"RefineConfig.solver must be hashable by its fields, got {self.solver!r}") from exc

    def _key(self) -> tuple:
        return self.problem, _solver_key(self.solver), self.sampling, self.max_steps, self.shape_steps

    def __eq__(self, other) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())
