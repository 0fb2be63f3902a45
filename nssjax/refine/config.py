"""``RefineConfig``: the settings of the model-based refinement, validated in one place."""

from __future__ import annotations

from dataclasses import dataclass

from ..constraints import Integer, OneOf, Real, validate

__all__ = ["CAPS", "SOLVERS", "RefineConfig"]

CAPS = ("none", "free", "all")

SOLVERS = ("lm", "gauss_newton", "dogleg", "lbfgsb")
"""``lm``, ``gauss_newton``, ``dogleg``: ``optimistix.least_squares`` (unbounded);
``lbfgsb``: jaxopt's bounded L-BFGS-B on the sum of squares, with the box of
``max_rotation_deg`` / ``max_shift_mm`` around the model-free pose (optimistix has no bounds)."""


@dataclass(frozen=True)
class RefineConfig:
    """Settings of the refinement (hashable: one compilation per setting and shape).

    Args:
        solver: one of ``SOLVERS``.
        max_steps: iterations at most (per frame, or for the whole sequence when solved jointly).
        rtol, atol: the solver's convergence tolerances (optimistix's meaning; for ``lbfgsb`` the
            gradient tolerance is ``atol``).
        n_points: voxels used per frame: more are subsampled (fixed seed), fewer padded and masked,
            so one compilation serves every frame.
        min_points: fewer voxels than this in a frame is an ``EmptyVolumeError``.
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
        shape_steps: iterations at most of each shape fit.
        shape_prior_mm: weight (mm per unit of log-scale, per 100 mm of offset, per frame) of the
            closeness to the sequence pass's model.
        max_shape: the box of ``lbfgsb`` on each shape component (log-scale; 100 mm of offset).
        max_rotation_deg, max_shift_mm: the box of ``lbfgsb`` (per rotation-vector component of each
            joint's increment, per root coordinate).
        seed: subsampling seed.
    """

    solver: str = "lm"
    max_steps: int = 40
    rtol: float = 1e-6
    atol: float = 1e-6
    n_points: int = 384
    min_points: int = 20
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
    shape_steps: int = 40
    shape_prior_mm: float = 20.0
    max_shape: float = 0.3
    max_rotation_deg: float = 30.0
    max_shift_mm: float = 100.0
    seed: int = 0

    _constraints = {
        "solver": OneOf(*SOLVERS),
        "caps": OneOf(*CAPS),
        **dict.fromkeys(
            ("max_steps", "n_points", "min_points", "samples_per_body", "samples_around", "shape_steps"), Integer(1)
        ),
        "shape_rounds": Integer(0),
        **dict.fromkeys(
            ("rtol", "atol", "tau_mm", "hinge_mm", "max_rotation_deg", "max_shift_mm", "max_shape"),
            Real(0.0, lo_open=True),
        ),
        # zero allowed: with prior_mm == smoothness_mm == 0 the solver's damping still regularizes unseen directions
        **dict.fromkeys(
            ("slack_voxels", "robust_mm", "volume_weight", "prior_mm", "trunk_prior_mm", "smoothness_mm"), Real(0.0)
        ),
        "shape_prior_mm": Real(0.0),
    }

    def __post_init__(self) -> None:
        validate(self)
