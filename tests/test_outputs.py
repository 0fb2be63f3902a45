"""Output formats by extension (nssjax.io.outputs): each file read back by an independent reader
(the csv module with SciPy's Rotation, numpy, ezc3d, plyfile) and compared with the motion.

The motion is built directly (a model, smooth rotations, forward kinematics), no pipeline run:
the root turns 400 degrees about the vertical over the clip, so the CSV's unwrapping is tested,
and every joint stays within 2 m of the origin, where C3D's 32-bit floats keep 6e-5 mm.
"""

from __future__ import annotations

import csv
from types import MappingProxyType, SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nssjax.errors import InvalidInputError, NssjaxError
from nssjax.io.outputs import DEFAULT_UNITS, OUTPUT_FORMATS, check_output_paths, write_outputs
from nssjax.io.ply import JOINT_EDGES, write_curve_ply, write_joints_ply, write_volume_ply
from nssjax.io.trc import MARKERS, trc_markers
from nssjax.kinematics.model import JOINT_NAMES, KinematicModel, bvh_names, forward_kinematics, rest_rotations
from nssjax.kinematics.posture import BODIES, BODY_PARENTS
from nssjax.kinematics.rotations import local_rotations
from nssjax.sequence import Fill, Motion
from nssjax.types import Volume

T, FPS = 9, 30.0
SCALE = {"mm": 1.0, "cm": 0.1, "m": 0.001}
# world (Z up) -> file axes, as the BVH/CSV (W) and the TRC/C3D/PLY (index permutation) write them
BVH_UP = {"z": np.eye(3), "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])}
MARKER_UP = {"z": [0, 1, 2], "y": [1, 2, 0]}


def _model() -> KinematicModel:
    L = {"torso": 520.0, "head": 250.0, "arm_upper": 290.0, "arm_lower": 420.0, "leg_upper": 430.0, "leg_lower": 470.0}
    lengths, offsets = np.zeros(len(BODIES)), np.zeros((len(BODIES), 3))
    for b, name in enumerate(BODIES):
        kind = name if name in L else f"{name[:3]}_{name.split('_')[1]}"  # arm1_upper -> arm_upper
        lengths[b] = L[kind]
        sign = 1.0 if name[3:4] == "1" else -1.0
        if name == "head":
            offsets[b] = (0.0, 0.0, L["torso"])
        elif kind == "arm_upper":
            offsets[b] = (0.0, sign * 180.0, L["torso"] - 30.0)
        elif kind == "leg_upper":
            offsets[b] = (0.0, sign * 90.0, 0.0)
        elif kind.endswith("lower"):
            offsets[b] = (0.0, 0.0, L[kind.replace("lower", "upper")])
    radii = np.full(len(BODIES), 50.0)
    return KinematicModel(lengths, radii, offsets, bodies=BODIES, parents=BODY_PARENTS)


def _motion(side="left", seed=0) -> Motion:
    rng = np.random.default_rng(seed)
    model = _model()
    t = np.arange(T)
    axes = rng.normal(size=(len(BODIES), 3))
    amp = rng.uniform(20.0, 70.0, len(BODIES))
    G = np.empty((T, len(BODIES), 3, 3))
    rest = rest_rotations(model)
    for k in range(T):
        for b in range(len(BODIES)):
            wobble = Rotation.from_rotvec(np.radians(amp[b] * np.sin(0.7 * k + b)) * axes[b] / np.linalg.norm(axes[b]))
            G[k, b] = wobble.as_matrix() @ rest[b]
        turn = Rotation.from_euler("z", 50.0 * k, degrees=True).as_matrix()  # the whole body turns 400 degrees
        G[k] = turn @ G[k]
    root = np.stack([200.0 * np.sin(0.3 * t), 100.0 * np.cos(0.2 * t), 950.0 + 30.0 * np.sin(t)], axis=1)
    segments = np.asarray(forward_kinematics(model, root, G))
    fill = tuple([Fill.MEASURED, Fill.INTERPOLATED, Fill.HELD, Fill.FITTED] * 3)[:T]
    reasons = tuple(None if f is Fill.MEASURED else f"frame {k}: no posture (test)" for k, f in enumerate(fill))
    from nssjax.kinematics.model import joint_positions

    joints = joint_positions(segments)
    measured = np.where(np.array([f is Fill.MEASURED for f in fill])[:, None, None], joints, np.nan)
    return Motion(
        model=model, fps=FPS, root_positions=root, global_rotations=G,
        local_rotations=local_rotations(G, BODY_PARENTS), segments=segments, fill=fill,
        reasons=reasons, postures=(None,) * T, measured_joints=measured, results=None, warnings=(),
        timings=MappingProxyType({}), cutoff_hz=None, arm1_side=side,
    )  # fmt: skip


@pytest.fixture(scope="module")
def motion() -> Motion:
    return _motion()


def _rest_relative(motion: Motion, up: str) -> np.ndarray:
    """Each body's rotation from its rest frame, relative to its parent's (BVH's meaning), file axes."""
    W, Q, G = BVH_UP[up], rest_rotations(motion.model), motion.global_rotations
    out = np.empty_like(G)
    for b, p in enumerate(motion.model.parents):
        gb = W @ G[:, b] @ Q[b].T @ W.T  # rest frames turned into the file's world as well
        out[:, b] = gb if p < 0 else np.swapaxes(W @ G[:, p] @ Q[p].T @ W.T, -1, -2) @ gb
    return out


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    c = (np.trace(np.swapaxes(A, -1, -2) @ B, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def test_formats_known_and_defaults():
    assert set(OUTPUT_FORMATS) == {".bvh", ".trc", ".csv", ".npz", ".c3d", ".ply"} == set(DEFAULT_UNITS)
    assert DEFAULT_UNITS[".trc"] == "m" and DEFAULT_UNITS[".csv"] == "mm"


@pytest.mark.parametrize("order, up, units", [("ZXY", "z", "mm"), ("XYZ", "y", "m"), ("YZX", "z", "cm")])
def test_csv_angles_rebuild_the_rotations(tmp_path, motion, order, up, units):
    (path,) = write_outputs(motion, [tmp_path / "a.csv"], units=units, up=up, channel_order=order)
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], rows[1:]
    assert head[:6] == ["frame", "time_s", "fill", f"root_X_{units}", f"root_Y_{units}", f"root_Z_{units}"]
    assert len(data) == T and [int(r[0]) for r in data] == list(range(T))
    np.testing.assert_allclose([float(r[1]) for r in data], np.arange(T) / FPS, atol=1e-12)
    assert [r[2] for r in data] == [f.name.lower() for f in motion.fill]
    values = np.array([[float(v) for v in r[3:]] for r in data])
    root = values[:, :3] / SCALE[units]
    np.testing.assert_allclose(root, motion.root_positions @ BVH_UP[up].T, atol=1e-4, rtol=0)
    names = bvh_names(motion.arm1_side)
    expect = _rest_relative(motion, up)
    seen = set()
    for k in range(6, len(head), 3):
        cols = head[k : k + 3]
        joint = cols[0].rsplit("_", 2)[0]
        assert cols == [f"{joint}_{a}rot_deg" for a in order], cols
        b = names.index(joint)
        seen.add(b)
        R = Rotation.from_euler(order, values[:, k - 3 : k], degrees=True).as_matrix()  # upper case: intrinsic
        assert _angle_deg(R, expect[:, b]).max() < 1e-4, joint
        assert np.abs(np.diff(values[:, k - 3 : k], axis=0)).max() < 180.0, f"{joint}: angles jump"
    assert seen == set(range(len(BODIES)))
    if order == "ZXY" and up == "z":  # the turn about the vertical is the root's first angle, unwrapped
        hips = values[:, 3]
        assert hips.max() - hips.min() > 360.0


def test_csv_equals_the_bvh_channels(tmp_path, motion):
    from nssjax.io.bvh import read_bvh

    bvh_path, csv_path = write_outputs(motion, [tmp_path / "m.bvh", tmp_path / "m.csv"], up="y")
    bvh = read_bvh(bvh_path)
    with open(csv_path, newline="", encoding="utf-8") as f:
        values = np.array([[float(v) for v in r[3:]] for r in list(csv.reader(f))[1:]])
    np.testing.assert_allclose(values, bvh.motion, atol=1e-5, rtol=0)


def test_npz_holds_the_motion(tmp_path, motion):
    (path,) = write_outputs(motion, [tmp_path / "m.npz"], units="m", up="y")  # the archive ignores both
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    np.testing.assert_allclose(d["joints"], motion.joints, atol=1e-4, rtol=0)
    np.testing.assert_allclose(d["local_rotations"], motion.local_rotations, atol=1e-12)
    np.testing.assert_allclose(d["global_rotations"], motion.global_rotations, atol=1e-12)
    np.testing.assert_allclose(d["root_positions"], motion.root_positions, atol=1e-12)
    np.testing.assert_array_equal(d["measured_joints"], motion.measured_joints)
    assert list(d["fill"]) == [f.name.lower() for f in motion.fill]
    assert list(d["reasons"]) == [r or "" for r in motion.reasons]
    assert tuple(d["joint_names"]) == JOINT_NAMES and tuple(d["body_names"]) == BODIES
    assert tuple(d["parents"]) == BODY_PARENTS and tuple(d["bvh_names"]) == bvh_names(motion.arm1_side)
    np.testing.assert_array_equal(d["offsets"], motion.model.offsets)
    np.testing.assert_array_equal(d["lengths"], motion.model.lengths)
    np.testing.assert_array_equal(d["radii"], motion.model.radii)
    assert float(d["fps"]) == FPS and str(d["arm1_side"]) == "left" and np.isnan(d["cutoff_hz"])
    assert str(d["length_unit"]) == "mm" and str(d["up_axis"]) == "z"
    np.testing.assert_allclose(d["time_s"], np.arange(T) / FPS)


@pytest.mark.parametrize("units, up", [("mm", "z"), ("m", "y")])
def test_c3d_points_read_back_by_ezc3d(tmp_path, motion, units, up):
    ezc3d = pytest.importorskip("ezc3d")
    (path,) = write_outputs(motion, [tmp_path / "m.c3d"], units=None if units == "mm" else units, up=up)
    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    assert tuple(point["LABELS"]["value"]) == MARKERS
    assert point["UNITS"]["value"] == [units] and point["RATE"]["value"][0] == FPS
    assert c["header"]["points"]["frame_rate"] == FPS
    pts = np.transpose(c["data"]["points"][:3], (2, 1, 0)) / SCALE[units]  # (T, M, 3) mm, file axes
    names, expect, _ = trc_markers(motion)
    assert names == MARKERS
    np.testing.assert_allclose(pts, expect[..., MARKER_UP[up]], atol=1e-4, rtol=0)
    # arm1 is the left arm: LWrist is arm1's wrist
    descriptions = point["DESCRIPTIONS"]["value"]
    assert descriptions[MARKERS.index("LWrist")] == "arm1_wrist" and descriptions[MARKERS.index("RKnee")] == "leg2_bend"
    assert c["parameters"]["NSSJAX"]["FILL"]["value"] == [f.name.lower() for f in motion.fill]
    assert np.all(c["data"]["meta_points"]["residuals"] == 0)


def test_c3d_without_ezc3d_is_a_clear_error(tmp_path, monkeypatch, motion):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ezc3d" else real(name, *a))
    with pytest.raises(NssjaxError, match=r"pip install 'nssjax\[c3d\]'"):
        check_output_paths([tmp_path / "m.bvh", tmp_path / "m.c3d"])
    with pytest.raises(NssjaxError, match="needs ezc3d"):
        write_outputs(motion, [tmp_path / "m.c3d"])
    assert not list(tmp_path.iterdir())


def _read_ply(path):
    plyfile = pytest.importorskip("plyfile")
    return plyfile.PlyData.read(str(path))


@pytest.mark.parametrize("up", ["z", "y"])
def test_ply_joints_of_every_frame(tmp_path, motion, up):
    (path,) = write_outputs(motion, [tmp_path / "m.ply"], up=up, units="cm")
    ply = _read_ply(path)
    v = ply["vertex"]
    J = len(JOINT_NAMES)
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1) / SCALE["cm"]
    np.testing.assert_allclose(xyz, motion.joints.reshape(-1, 3)[:, MARKER_UP[up]], atol=1e-4, rtol=0)
    np.testing.assert_array_equal(v["frame"], np.repeat(np.arange(T), J))
    np.testing.assert_array_equal(v["joint"], np.tile(np.arange(J), T))
    e = np.stack([ply["edge"]["vertex1"], ply["edge"]["vertex2"]], axis=1)
    bones = np.array([[JOINT_NAMES.index(a), JOINT_NAMES.index(b)] for a, b in JOINT_EDGES])
    np.testing.assert_array_equal(e, np.concatenate([bones + t * J for t in range(T)]))
    # bones join joints of one frame, and their lengths are the model's (torso: pelvis to chest)
    torso = xyz[e[0, 1]] - xyz[e[0, 0]]
    assert np.linalg.norm(torso) == pytest.approx(motion.model.lengths[0], abs=1e-4)
    one = _read_ply(write_joints_ply(tmp_path / "f4.ply", motion, 4))
    np.testing.assert_allclose(np.stack([one["vertex"][a] for a in "xyz"], 1), motion.joints[4], atol=1e-4, rtol=0)
    assert len(one["edge"]) == len(JOINT_EDGES) and set(one["vertex"]["frame"]) == {4}
    with pytest.raises(InvalidInputError, match="frame must be an index"):
        write_joints_ply(tmp_path / "x.ply", motion, T)


def _box_volume():
    occ = np.zeros((7, 6, 8), bool)
    occ[1:5, 2:5, 1:7] = True  # 4 x 3 x 6 voxels
    occ[5, 3, 3] = True  # and one more on a side
    return Volume(occ, np.array([20.0, 25.0, 30.0]), np.array([100.0, -50.0, 7.0]))


def test_ply_volume_voxel_centres(tmp_path):
    vol = _box_volume()
    ply = _read_ply(write_volume_ply(tmp_path / "v.ply", vol, up="y", units="m"))
    xyz = np.stack([ply["vertex"][a] for a in "xyz"], axis=1) * 1000.0
    np.testing.assert_allclose(xyz, vol.points()[:, [1, 2, 0]], atol=1e-4, rtol=0)
    assert "face" not in [el.name for el in ply.elements]


def test_ply_volume_surface_by_marching_cubes(tmp_path):
    pytest.importorskip("skimage")
    vol = _box_volume()
    ply = _read_ply(write_volume_ply(tmp_path / "s.ply", vol, surface=True))
    xyz = np.stack([ply["vertex"][a] for a in "xyz"], axis=1)
    faces = np.stack(ply["face"]["vertex_indices"])
    assert faces.shape[1] == 3 and len(faces) > 50
    # the level-0.5 surface lies half a voxel outside the outermost voxel centres
    pts, half = vol.points(), vol.voxel_size / 2
    np.testing.assert_allclose(xyz.min(0), pts.min(0) - half, atol=1e-6)
    np.testing.assert_allclose(xyz.max(0), pts.max(0) + half, atol=1e-6)
    # a closed surface: every edge belongs to two triangles; its enclosed volume lies between the
    # box of the centres and the voxels' own volume
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    a, b, c = (xyz[faces[:, k]] for k in range(3))
    enclosed = abs(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    assert 3 * 2 * 5 * np.prod(vol.voxel_size) < enclosed < vol.n_occupied * np.prod(vol.voxel_size)


def test_ply_curve_points_and_edges(tmp_path):
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 100.0], [50.0, 0.0, 150.0], [10.0, 0.0, 40.0]])
    edges = np.array([[0, 3], [3, 1], [1, 2]])
    curve = SimpleNamespace(polyline=lambda: (pts, edges), n_nodes=3, n_limbs=1)
    ply = _read_ply(write_curve_ply(tmp_path / "c.ply", curve))
    np.testing.assert_array_equal(np.stack([ply["vertex"][a] for a in "xyz"], 1), pts)
    np.testing.assert_array_equal(ply["vertex"]["node"], [1, 1, 1, 0])
    np.testing.assert_array_equal(np.stack([ply["edge"]["vertex1"], ply["edge"]["vertex2"]], 1), edges)


def test_output_paths_checked(tmp_path, motion):
    with pytest.raises(InvalidInputError, match="unknown format '.txt'"):
        check_output_paths([tmp_path / "m.bvh", tmp_path / "m.txt"])
    with pytest.raises(InvalidInputError, match="the same file twice"):
        check_output_paths([tmp_path / "m.csv", tmp_path / "." / "m.csv"])
    with pytest.raises(InvalidInputError, match="does not exist"):
        write_outputs(motion, [tmp_path / "m.csv", tmp_path / "no" / "m.npz"])
    assert not list(tmp_path.iterdir())  # nothing written when one path is bad
    written = write_outputs(motion, [tmp_path / f"m{e}" for e in (".bvh", ".trc", ".npz", ".ply")])
    assert [p.name for p in written] == ["m.bvh", "m.trc", "m.npz", "m.ply"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.bvh", "m.npz", "m.ply", "m.trc"]  # no temporaries
