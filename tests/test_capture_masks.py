"""Mask and image folders (nssjax.capture.masks): natural order, formats, sizes, errors; and
``nssjax capture --masks`` refusing folders that do not fit the rig or the videos."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PIL import Image

from nssjax.capture.masks import (
    image_files,
    iter_source_frames,
    natural_key,
    read_mask,
    read_masks,
    source_info,
)
from nssjax.errors import DataNotFoundError, InvalidInputError

W, H = 40, 30


def _blob(t: int) -> np.ndarray:
    """Frame t's foreground: a block whose column moves with t."""
    m = np.zeros((H, W), bool)
    m[5:20, 2 + 3 * t : 10 + 3 * t] = True
    return m


def test_natural_order():
    names = ["frame10.png", "frame2.png", "frame1.png", "Frame3.png", "frame02b.png"]
    assert sorted(names, key=natural_key) == ["frame1.png", "frame2.png", "frame02b.png", "Frame3.png", "frame10.png"]
    assert sorted(["0010.png", "0002.png", "0001.png"], key=natural_key) == ["0001.png", "0002.png", "0010.png"]


def test_mask_formats_are_read_as_nonzero_foreground(tmp_path):
    """1-bit, 8-bit grey, colour (one channel nonzero), RGBA (alpha ignored), 16-bit TIFF and BMP."""
    d = tmp_path / "masks"
    d.mkdir()
    Image.fromarray(_blob(0)).convert("1").save(d / "frame1.png")  # 1-bit PNG
    cv2.imwrite(str(d / "frame2.png"), _blob(1).astype(np.uint8) * 7)  # 8-bit grey, any nonzero value
    colour = np.zeros((H, W, 3), np.uint8)
    colour[_blob(2), 2] = 200  # red only
    cv2.imwrite(str(d / "frame3.png"), colour)
    rgba = np.zeros((H, W, 4), np.uint8)
    rgba[..., 3] = 255  # opaque everywhere: the alpha channel is not the mask
    rgba[_blob(3), 1] = 255
    cv2.imwrite(str(d / "frame4.png"), rgba)
    cv2.imwrite(str(d / "frame5.tif"), _blob(4).astype(np.uint16) * 1000)
    cv2.imwrite(str(d / "frame10.bmp"), _blob(5).astype(np.uint8) * 255)
    (d / "notes.txt").write_text("not an image")
    (d / ".hidden.png").write_bytes(b"")
    files = image_files(d)
    assert [f.name for f in files] == ["frame1.png", "frame2.png", "frame3.png", "frame4.png", "frame5.tif",
                                       "frame10.bmp"]  # fmt: skip
    stack = read_masks(d, range(6), size=(W, H))
    assert stack.shape == (6, H, W) and stack.dtype == bool
    for t in range(6):
        np.testing.assert_array_equal(stack[t], _blob(t), err_msg=files[t].name)
    np.testing.assert_array_equal(read_masks(d, [5, 0]), np.stack([_blob(5), _blob(0)]))  # in the order asked


def test_mask_errors(tmp_path):
    d = tmp_path / "m"
    d.mkdir()
    with pytest.raises(InvalidInputError, match="holds no images"):
        image_files(d, what="mask folder")
    with pytest.raises(DataNotFoundError, match="does not exist"):
        image_files(tmp_path / "missing")
    cv2.imwrite(str(d / "0.png"), _blob(0).astype(np.uint8) * 255)
    cv2.imwrite(str(d / "1.png"), np.zeros((H + 2, W), np.uint8))
    with pytest.raises(InvalidInputError, match="not a folder"):
        image_files(d / "0.png")
    with pytest.raises(InvalidInputError, match=r"is 40x30 but its video is 41x30"):
        read_mask(d / "0.png", size=(W + 1, H))
    with pytest.raises(InvalidInputError, match="the folder's first is 40x30"):
        read_masks(d, [0, 1])
    with pytest.raises(InvalidInputError, match="has 2 images; frame 5 has no mask"):
        read_masks(d, [5])
    (d / "2.png").write_bytes(b"not a png")
    with pytest.raises(InvalidInputError, match="cannot read this image"):
        read_masks(d, [2])


def test_image_folder_as_a_video(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    frames = [np.full((H, W, 3), 10 * t, np.uint8) for t in range(12)]
    for t, f in enumerate(frames):
        cv2.imwrite(str(d / f"img{t}.{'png' if t % 2 else 'bmp'}"), f)  # mixed formats, lossless
    info = source_info(d)
    assert info.n_frames == 12 and info.size == (W, H) and info.fps == 0.0
    got = list(iter_source_frames(d, [10, 2, 3]))
    assert [i for i, _ in got] == [2, 3, 10]
    for i, f in got:
        np.testing.assert_array_equal(f, frames[i])
    assert len(list(iter_source_frames(d))) == 12
    with pytest.raises(InvalidInputError, match="frame 12 was asked for"):
        list(iter_source_frames(d, [12]))
    with pytest.raises(DataNotFoundError, match="does not exist"):
        source_info(tmp_path / "nothing.mp4")


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A 2-camera rig, image folders as its videos and one mask folder per camera."""
    from nssjax.capture import Camera, Rig, write_rig

    d = tmp_path_factory.mktemp("mask_cli")
    K = np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]])
    rig = Rig((Camera(K, tvec=(0, 0, 3000.0), image_size=(W, H)),
               Camera(K, rvec=(0, 0.3, 0), tvec=(0, 0, 3000.0), image_size=(W, H))))  # fmt: skip
    rig_path = write_rig(d / "rig.yml", rig)
    videos, masks = [], []
    for c in range(2):
        v, m = d / f"cam{c}", d / f"mask{c}"
        v.mkdir()
        m.mkdir()
        for t in range(3):
            cv2.imwrite(str(v / f"{t}.png"), np.zeros((H, W, 3), np.uint8))
            cv2.imwrite(str(m / f"{t}.png"), _blob(t).astype(np.uint8) * 255)
        videos.append(v)
        masks.append(m)
    small = d / "small"
    small.mkdir()
    for t in range(3):
        cv2.imwrite(str(small / f"{t}.png"), np.zeros((H - 2, W), np.uint8))
    return d, rig_path, videos, masks, small


def _capture(*argv):
    from nssjax.cli import main

    return main(["capture", *map(str, argv)])


def test_capture_masks_must_fit_the_rig_and_videos(folders, capsys):
    d, rig_path, videos, masks, small = folders
    bounds = ["--bounds", -500, -500, -500, 500, 500, 500]
    out = d / "x.npz"
    assert _capture(rig_path, *videos, "--masks", masks[0], *bounds, "-o", out) == 1
    err = capsys.readouterr().err
    assert "the rig has 2 cameras" in err and "but 1 mask folders were given" in err
    assert _capture(rig_path, *videos, "--masks", masks[0], small, *bounds, "-o", out) == 1
    err = capsys.readouterr().err
    assert "is 40x28 but its video is 40x30" in err and err.startswith("nssjax capture: error:")
    assert _capture(rig_path, *videos, "--masks", masks[0], d / "none", *bounds, "-o", out) == 1
    assert "mask folder" in capsys.readouterr().err
    assert not out.exists()
    # masks and a background model are two ways to the silhouettes: a usage error (argparse, 2)
    assert _capture(rig_path, *videos, "--masks", *masks, "--background", *videos, *bounds, "-o", out) == 2
    assert "not allowed with" in capsys.readouterr().err


def test_capture_from_mask_folders_and_image_folders(folders, capsys):
    from nssjax.io import load_sequence
    from nssjax.io.volumes import load_capture

    d, rig_path, videos, masks, _ = folders
    out = d / "ok.npz"
    rc = _capture(rig_path, *videos, "--masks", *masks, "--bounds", -500, -500, -500, 500, 500, 500,
                  "--voxel-mm", 100, "--frames", "1:3", "--quiet", "-o", out)  # fmt: skip
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "frame rate is unknown" in captured.err and captured.out.startswith("wrote ")  # the result on stdout
    assert len(load_sequence(out)) == 2
    rec = load_capture(out)
    assert rec.videos == tuple(str(v.resolve()) for v in videos)
    assert rec.masks == tuple(str(m.resolve()) for m in masks)
    np.testing.assert_array_equal(rec.frame_indices, [1, 2])
