"""Other tools' calibration files: TOML (Pose2Sim / Anipose), Qualisys .qca.txt, EasyMocap;
read_rig's dispatch and the video-size policy of fit_rig_to_videos."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nssjax.capture import (
    Camera,
    Rig,
    detect_rig_format,
    fit_rig_to_videos,
    read_easymocap,
    read_qualisys,
    read_rig,
    read_toml_rig,
    write_easymocap,
    write_rig,
    write_toml_rig,
)
from nssjax.errors import DataNotFoundError, InvalidInputError

CALIB = ("multiview", "pose2sim_balancing", "calibration")


def _rig(n: int = 3, seed: int = 0, dist_len: int = 5) -> Rig:
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n):
        K = np.array(
            [
                [rng.uniform(500, 2000), 0, rng.uniform(300, 700)],
                [0, rng.uniform(500, 2000), rng.uniform(200, 500)],
                [0, 0, 1],
            ]
        )
        cams.append(
            Camera(
                K,
                rng.normal(0, 0.05, dist_len),
                rng.normal(0, 1.5, 3),
                rng.normal(0, 3000, 3),
                (int(rng.integers(320, 4000)), int(rng.integers(240, 3000))),
                name=f"cam_{i}",
            )
        )
    return Rig(tuple(cams))


def _assert_same_rig(a: Rig, b: Rig, atol: float = 1e-9) -> None:
    assert a.names == b.names
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x.K, y.K, rtol=0, atol=atol)
        np.testing.assert_allclose(x.dist, y.dist, rtol=0, atol=atol)
        np.testing.assert_allclose(x.R, y.R, rtol=0, atol=atol)
        np.testing.assert_allclose(x.tvec, y.tvec, rtol=1e-12, atol=atol)
        assert x.image_size == y.image_size


# -- round trips -----------------------------------------------------------------------------
@pytest.mark.parametrize("unit", ["m", "mm", "cm"])
def test_toml_round_trip(tmp_path, unit):
    rig = _rig()
    path = write_toml_rig(tmp_path / "calib.toml", rig, unit=unit)
    _assert_same_rig(read_toml_rig(path, unit=unit), rig)
    assert "[metadata]" in path.read_text() and "nssjax" in path.read_text()


def test_toml_unit_scales_translation(tmp_path):
    rig = _rig(1)
    text = write_toml_rig(tmp_path / "m.toml", rig, unit="m").read_text()
    line = next(x for x in text.splitlines() if x.startswith("translation"))
    np.testing.assert_allclose(eval(line.split("=")[1]), rig[0].tvec / 1000, rtol=1e-15)  # noqa: S307 - our own file


def test_toml_unit_contradicting_metadata_raises(tmp_path):
    path = write_toml_rig(tmp_path / "mm.toml", _rig(1), unit="mm")
    with pytest.raises(InvalidInputError, match=r"mm\.toml.*length_unit.*unit='mm'"):
        read_toml_rig(path)  # default "m" would scale by 1000


@given(
    n=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
    dist_len=st.sampled_from([0, 4, 5]),
    unit=st.sampled_from(["m", "cm", "mm"]),
    name=st.text(min_size=1, max_size=12),
)
def test_toml_round_trip_property(tmp_path_factory, n, seed, dist_len, unit, name):
    rig = _rig(n, seed, dist_len)
    rig = Rig(tuple(c.with_name(f"{name}{i}") for i, c in enumerate(rig)))
    path = write_toml_rig(tmp_path_factory.mktemp("h") / "c.toml", rig, unit=unit)
    back = read_toml_rig(path, unit=unit)
    if dist_len == 0:  # the TOML layout always holds 4 coefficients
        assert all(c.dist.tolist() == [0.0] * 4 for c in back)
        back = Rig(tuple(Camera(c.K, np.zeros(0), c.rvec, c.tvec, c.image_size, c.name) for c in back))
    _assert_same_rig(back, rig)


def test_easymocap_round_trip(tmp_path):
    rig = _rig(3, seed=4)
    intri, extri = write_easymocap(tmp_path, rig)
    assert {intri.name, extri.name} == {"intri.yml", "extri.yml"}
    _assert_same_rig(read_easymocap(intri, extri), rig)
    _assert_same_rig(read_easymocap(tmp_path), rig)  # the folder
    _assert_same_rig(read_rig(tmp_path), rig)
    _assert_same_rig(read_easymocap(write_easymocap(tmp_path, rig, unit="mm")[0].parent, unit="mm"), rig)


def test_easymocap_reads_rotation_matrix_only(tmp_path):
    """A file with Rot_ but no R_ (some EasyMocap tools write only one of them)."""
    rig = _rig(1)
    write_easymocap(tmp_path, rig)
    text = (tmp_path / "extri.yml").read_text()
    start = text.index("R_cam_0:")
    end = text.index("Rot_cam_0:")
    (tmp_path / "extri.yml").write_text(text[:start] + text[end:])
    _assert_same_rig(read_easymocap(tmp_path), rig)


# -- the shared Pose2Sim recording: TOML vs the Qualisys original ----------------------------
@pytest.fixture(scope="module")
def shared_rigs(shared_data):
    root = shared_data.joinpath(*CALIB)
    return read_toml_rig(root / "Calib_qualisys.toml"), read_qualisys(root / "Calib.qca.txt")


def test_shared_toml_and_qca_agree(shared_rigs):
    toml_rig, qca_rig = shared_rigs
    assert len(toml_rig) == len(qca_rig) == 4
    assert qca_rig.names == ["cam01", "cam02", "cam03", "cam04"]
    for a, b in zip(toml_rig, qca_rig, strict=True):
        assert np.linalg.norm(a.center - b.center) < 1.0  # mm
        cos = (np.trace(a.R.T @ b.R) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 0.01
        np.testing.assert_allclose(a.K, b.K, rtol=0, atol=0.01)
        np.testing.assert_allclose(a.dist, b.dist, rtol=0, atol=1e-12)  # distortion="pose2sim"
        assert a.image_size == b.image_size == (1088, 1920)
        # the world is Z up: every camera hangs 1.7-2.1 m above the floor
        assert 1500 < a.center[2] < 2200


def test_qca_distortion_as_in_the_file(shared_data):
    rig = read_qualisys(shared_data.joinpath(*CALIB, "Calib.qca.txt"), distortion="file")
    np.testing.assert_allclose(rig[0].dist, [-0.046183, 0.139983, 0.000608, 0.00069])


def test_shared_cameras_see_the_middle_of_the_capture_area(shared_rigs):
    """The point nearest to all four optical axes projects inside every image."""
    for rig in shared_rigs:
        A, b = np.zeros((3, 3)), np.zeros(3)
        for c in rig:
            d = c.R[2]  # optical axis in world coordinates
            P = np.eye(3) - np.outer(d, d)
            A += P
            b += P @ c.center
        middle = np.linalg.solve(A, b)
        assert abs(middle[2]) < 1500  # near the floor's height, not up among the cameras
        for c in rig:
            assert c.sees(middle[None])[0], (c.name, middle, c.project(middle[None]))


# -- read_rig dispatch -----------------------------------------------------------------------
def test_read_rig_dispatches_every_format(tmp_path, shared_data):
    rig = _rig(2, seed=7)
    toml = write_toml_rig(tmp_path / "r.toml", rig)
    toml_mm = write_toml_rig(tmp_path / "r_mm.toml", rig, unit="mm")
    yml = write_rig(tmp_path / "r.yml", rig)
    (tmp_path / "emc").mkdir()
    write_easymocap(tmp_path / "emc", rig)
    assert detect_rig_format(toml) == "toml"
    assert detect_rig_format(yml) == "opencv"
    assert detect_rig_format(tmp_path / "emc") == "easymocap"
    assert detect_rig_format(tmp_path / "emc" / "extri.yml") == "easymocap"
    _assert_same_rig(read_rig(toml), rig)
    _assert_same_rig(read_rig(toml_mm, unit="mm"), rig)
    _assert_same_rig(read_rig(yml), rig)
    _assert_same_rig(read_rig(tmp_path / "emc"), rig)
    sizes = [(640, 480), (800, 600)]
    assert [c.image_size for c in read_rig(toml, image_sizes=sizes)] == sizes
    with pytest.raises(InvalidInputError, match="unit="):
        read_rig(yml, unit="m")

    calib = shared_data.joinpath(*CALIB)
    assert detect_rig_format(calib / "Calib.qca.txt") == "qualisys"
    _assert_same_rig(read_rig(calib / "Calib.qca.txt"), read_qualisys(calib / "Calib.qca.txt"))
    assert read_rig(calib / "Calib_qualisys.toml").names == ["cam_01", "cam_02", "cam_03", "cam_04"]
    uu = shared_data / "multiview" / "uu_4cam"
    assert detect_rig_format(uu) == "opencv_folder"
    assert read_rig(uu).names == ["cam1", "cam2", "cam3", "cam4"]


def test_detect_rig_format_unknown(tmp_path):
    (tmp_path / "rig.csv").write_text("1,2,3\n")
    with pytest.raises(InvalidInputError, match=r"rig\.csv: unknown rig format"):
        detect_rig_format(tmp_path / "rig.csv")
    with pytest.raises(DataNotFoundError):
        read_rig(tmp_path / "missing.toml")
    with pytest.raises(InvalidInputError, match="intri.yml"):
        read_rig(tmp_path)  # a folder with neither layout


# -- video sizes -----------------------------------------------------------------------------
def _portrait_rig() -> Rig:
    K = np.array([[1681.2, 0, 533.0], [0, 1681.1, 948.1], [0, 0, 1]])
    return Rig((Camera(K, np.zeros(4), np.zeros(3), np.array([0, 0, 3000.0]), (1088, 1920), name="cam01"),))


def test_a_few_pixels_off_warns_and_keeps_k():
    rig = _portrait_rig()
    fitted, warnings = fit_rig_to_videos(rig, [(1080, 1920)])
    assert fitted[0].image_size == (1080, 1920)
    np.testing.assert_array_equal(fitted[0].K, rig[0].K)
    assert len(warnings) == 1 and "cam01" in warnings[0] and "1080x1920" in warnings[0] and "1088x1920" in warnings[0]
    assert fit_rig_to_videos(rig, [(1088, 1920)])[1] == []


def test_another_aspect_ratio_raises():
    with pytest.raises(InvalidInputError, match=r"cam01.*1920x1080.*1088x1920.*swapped.*scale=.*recalibrate"):
        fit_rig_to_videos(_portrait_rig(), [(1920, 1080)])
    with pytest.raises(InvalidInputError, match=r"cam01.*544x960.*scale=0\.5"):
        fit_rig_to_videos(_portrait_rig(), [(544, 960)])  # half size without scale=


def test_scale_halves_k():
    rig = _portrait_rig()
    fitted, warnings = fit_rig_to_videos(rig, [(544, 960)], scale=0.5)
    assert warnings == [] and fitted[0].image_size == (544, 960)
    K = fitted[0].K
    np.testing.assert_allclose([K[0, 0], K[1, 1]], [840.6, 840.55])
    np.testing.assert_allclose([K[0, 2], K[1, 2]], [(533.0 + 0.5) * 0.5 - 0.5, (948.1 + 0.5) * 0.5 - 0.5])
    # a point projects to the same place in the half-size image (pixel centres at integers)
    X = np.array([[120.0, -300.0, 500.0]])
    uv = rig[0].project(X)
    np.testing.assert_allclose(fitted[0].project(X), (uv + 0.5) * 0.5 - 0.5, atol=1e-9)
    with pytest.raises(InvalidInputError, match="scale must be a positive"):
        fit_rig_to_videos(rig, [(544, 960)], scale=0)


def test_camera_without_size_takes_the_videos():
    cam = Camera(np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]), name="a")
    fitted, warnings = fit_rig_to_videos(Rig((cam,)), [(640, 480)])
    assert fitted[0].image_size == (640, 480) and warnings == []
    with pytest.raises(InvalidInputError, match="2 video sizes for 1 cameras"):
        fit_rig_to_videos(Rig((cam,)), [(640, 480)] * 2)


def test_shared_videos_fit_their_calibration(shared_rigs):
    sizes = [(1080, 1920), (1080, 1920), (1088, 1920), (1088, 1920)]  # as the README says
    fitted, warnings = fit_rig_to_videos(shared_rigs[0], sizes)
    assert [c.image_size for c in fitted] == sizes
    assert len(warnings) == 2 and "cam_01" in warnings[0] and "cam_02" in warnings[1]


# -- malformed files -------------------------------------------------------------------------
GOOD_CAM = """[cam_01]
name = "cam_01"
size = [ 1088.0, 1920.0]
matrix = [ [ 1681.2, 0.0, 533.0], [ 0.0, 1681.1, 948.1], [ 0.0, 0.0, 1.0]]
distortions = [ -0.0007, 0.002, 9.5e-06, 1.0e-05]
rotation = [ 1.69, 1.05, -0.42]
translation = [ 0.32, 0.96, 2.89]
fisheye = false
"""


def _without(key: str) -> str:
    return "\n".join(x for x in GOOD_CAM.splitlines() if not x.startswith(key)) + "\n"


def _with(key: str, value: str) -> str:
    return "\n".join(f"{key} = {value}" if x.startswith(key + " ") else x for x in GOOD_CAM.splitlines()) + "\n"


BAD_TOML = {
    "empty": ("", "no cameras"),
    "metadata only": ("[metadata]\nadjusted = false\n", "no cameras"),
    "not toml": ("[cam_01\nname = 1\n", "not a valid TOML"),
    "no matrix": (_without("matrix"), r"\[cam_01\] has no 'matrix'"),
    "no distortions": (_without("distortions"), r"\[cam_01\] has no 'distortions'"),
    "no rotation": (_without("rotation"), r"\[cam_01\] has no 'rotation'"),
    "no translation": (_without("translation"), r"\[cam_01\] has no 'translation'"),
    "matrix 2x3": (_with("matrix", "[[1.0, 0.0, 2.0], [0.0, 1.0, 3.0]]"), r"\[cam_01\] 'matrix'.*shape"),
    "matrix ragged": (_with("matrix", "[[1.0, 0.0, 2.0], [0.0, 1.0], [0.0, 0.0, 1.0]]"), r"\[cam_01\] 'matrix'"),
    "matrix text": (_with("matrix", '[[1.0, 0.0, 2.0], [0.0, "f", 3.0], [0.0, 0.0, 1.0]]'), r"'matrix'.*numbers"),
    "matrix not K": (_with("matrix", "[[1.0, 0.0, 2.0], [5.0, 1.0, 3.0], [0.0, 0.0, 1.0]]"), r"\[cam_01\].*upper"),
    "3 distortions": (_with("distortions", "[0.0, 0.0, 0.0]"), r"'distortions'.*4 or 5"),
    "rotation 2": (_with("rotation", "[1.0, 2.0]"), r"'rotation'.*shape"),
    "translation bool": (_with("translation", "[true, 0.0, 1.0]"), r"'translation'.*numbers"),
    "translation nan": (_with("translation", "[nan, 0.0, 1.0]"), r"'translation'.*finite"),
    "size 3": (_with("size", "[1.0, 2.0, 3.0]"), r"'size'"),
    "size fraction": (_with("size", "[1088.5, 1920.0]"), r"'size'.*whole"),
    "name number": (_with("name", "3"), r"'name'.*string"),
    "fisheye": (_with("fisheye", "true"), r"'fisheye'.*not supported"),
    "duplicate names": (GOOD_CAM + GOOD_CAM.replace("[cam_01]", "[cam_02]"), "unique"),
}


@pytest.mark.parametrize("case", list(BAD_TOML))
def test_malformed_toml_names_file_and_key(tmp_path, case):
    text, match = BAD_TOML[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=match) as info:
        read_toml_rig(path)
    assert str(path) in str(info.value)


def test_good_toml_reads(tmp_path):
    """The table's base case is valid: each bad file differs from it in one thing only."""
    (tmp_path / "good.toml").write_text(GOOD_CAM)
    cam = read_toml_rig(tmp_path / "good.toml")[0]
    np.testing.assert_allclose(cam.tvec, [320, 960, 2890])
    assert cam.image_size == (1088, 1920)


def test_toml_unknown_unit_and_missing_file(tmp_path):
    (tmp_path / "good.toml").write_text(GOOD_CAM)
    with pytest.raises(InvalidInputError, match=r"good\.toml.*unknown length unit 'inch'"):
        read_toml_rig(tmp_path / "good.toml", unit="inch")
    with pytest.raises(DataNotFoundError, match="nothere.toml"):
        read_toml_rig(tmp_path / "nothere.toml")


GOOD_QCA = """<?xml version='1.0' encoding='ASCII'?>
<calibration source="test" type="regular">
  <cameras>
    <camera active="1" avg-residual="0.4" model="none" serial="cam01" viewrotation="0">
      <fov_video bottom="1919" left="0" right="1087" top="0"/>
      <transform r11="1" r12="0" r13="0" r21="0" r22="1" r23="0" r31="0" r32="0" r33="1" x="10" y="20" z="3000"/>
      <intrinsic centerPointU="34110.3" centerPointV="60680.8" focalLengthU="107599.7" focalLengthV="107588.8"
        radialDistortion1="-0.046" radialDistortion2="0.14" radialDistortion3="0.0" sensorMaxU="69568"
        sensorMaxV="122816" tangentalDistortion1="0.0006" tangentalDistortion2="0.0007"/>
    </camera>
  </cameras>
</calibration>
"""

BAD_QCA = {
    "empty": ("", "not a readable Qualisys"),
    "no cameras": ("<calibration><cameras/></calibration>", "found none"),
    "no transform": (GOOD_QCA.replace("<transform", "<transfxrm"), r"'cam01' has no <transform>"),
    "no focal length": (GOOD_QCA.replace('focalLengthU="107599.7"', ""), r"'cam01' <intrinsic> has no 'focalLengthU'"),
    "text focal length": (
        GOOD_QCA.replace('focalLengthU="107599.7"', 'focalLengthU="big"'),
        r"'focalLengthU' is not a number",
    ),
    "no fov_video": (GOOD_QCA.replace("<fov_video", "<fov_marker"), r"'cam01' has no <fov_video>"),
    "not a rotation": (GOOD_QCA.replace('r11="1"', 'r11="2"'), r"'cam01' <transform> r11\.\.r33 is not a rotation"),
    "viewrotation": (GOOD_QCA.replace('viewrotation="0"', 'viewrotation="90"'), r"'cam01' 'viewrotation' is '90'"),
    "marker cameras only": (GOOD_QCA.replace('model="none"', 'model="Miqus M3"'), "no cameras"),
}


@pytest.mark.parametrize("case", list(BAD_QCA))
def test_malformed_qca_names_file_and_key(tmp_path, case):
    text, match = BAD_QCA[case]
    path = tmp_path / "bad.qca.txt"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=match) as info:
        read_qualisys(path)
    assert str(path) in str(info.value)


def test_good_qca_reads(tmp_path):
    (tmp_path / "good.qca.txt").write_text(GOOD_QCA)
    cam = read_qualisys(tmp_path / "good.qca.txt")[0]
    np.testing.assert_allclose(cam.center, [10, 20, 3000])
    np.testing.assert_allclose(cam.R, np.diag([1, -1, -1]), atol=1e-12)  # looks down: the Qualisys -z
    assert cam.image_size == (1088, 1920)
    assert detect_rig_format(tmp_path / "good.qca.txt") == "qualisys"


def _write_easymocap_pair(folder, K=None, drop=None):
    fi = cv2.FileStorage(str(folder / "intri.yml"), cv2.FILE_STORAGE_WRITE)
    fe = cv2.FileStorage(str(folder / "extri.yml"), cv2.FILE_STORAGE_WRITE)
    values = {
        (fi, "names"): ["1"],
        (fi, "K_1"): np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]) if K is None else K,
        (fi, "dist_1"): np.zeros((1, 5)),
        (fe, "names"): ["1"],
        (fe, "R_1"): np.zeros((3, 1)),
        (fe, "Rot_1"): np.eye(3),
        (fe, "T_1"): np.array([[0.0], [0.0], [3.0]]),
    }
    for (fs, key), v in values.items():
        if key != drop:
            fs.write(key, v)
    fi.release()
    fe.release()


BAD_EASYMOCAP = {
    "no names": (dict(drop="names"), r"intri\.yml: no 'names'"),
    "no K": (dict(drop="K_1"), r"intri\.yml: camera '1' has no 'K_1'"),
    "no dist": (dict(drop="dist_1"), r"intri\.yml: camera '1' has no 'dist_1'"),
    "no T": (dict(drop="T_1"), r"extri\.yml: camera '1' has no 'T_1'"),
    "K 2x2": (dict(K=np.eye(2)), r"intri\.yml: 'K_1' must hold 9"),
}


@pytest.mark.parametrize("case", list(BAD_EASYMOCAP))
def test_malformed_easymocap_names_file_and_key(tmp_path, case):
    kwargs, match = BAD_EASYMOCAP[case]
    _write_easymocap_pair(tmp_path, **kwargs)
    with pytest.raises(InvalidInputError, match=match):
        read_easymocap(tmp_path)


def test_good_easymocap_reads_and_missing_files(tmp_path):
    _write_easymocap_pair(tmp_path)
    cam = read_easymocap(tmp_path)[0]
    assert cam.name == "1"
    np.testing.assert_allclose(cam.center, [0, 0, -3000])
    (tmp_path / "extri.yml").unlink()
    with pytest.raises(DataNotFoundError, match=r"extri\.yml"):
        read_easymocap(tmp_path)
    (tmp_path / "intri.yml").write_text("")
    with pytest.raises(InvalidInputError, match=r"intri\.yml"):
        read_easymocap(tmp_path / "intri.yml", tmp_path / "intri.yml")
