"""Background subtraction: foreground found, cast shadows suppressed, speckle removed, for
the median (HSV) model and OpenCV's MOG2 / KNN."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from nssjax.capture import BackgroundModel, SilhouetteSettings
from nssjax.errors import InvalidInputError


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    base = cv2.resize(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8), (320, 240),
                      interpolation=cv2.INTER_CUBIC)
    base = (base // 2 + 90).astype(np.uint8)  # a bright, textured, coloured studio
    empties = [np.clip(base.astype(int) + rng.integers(-4, 5, base.shape), 0, 255).astype(np.uint8)
               for _ in range(12)]
    frame = empties[0].copy()
    body = np.zeros((240, 320), bool)
    cv2.ellipse(body.view(np.uint8), (160, 110), (30, 70), 0, 0, 360, 1, -1)
    shadow = np.zeros((240, 320), bool)
    cv2.ellipse(shadow.view(np.uint8), (215, 200), (60, 18), 0, 0, 360, 1, -1)
    shadow &= ~body
    frame[shadow] = (frame[shadow] * 0.7).astype(np.uint8)  # darker, same hue
    frame[body] = (40, 60, 200)
    speck = (rng.random((240, 320)) < 0.002) & ~body & ~shadow
    frame[speck] = 255 - frame[speck]
    return empties, frame, body, shadow


@pytest.mark.parametrize("method", ["median", "mog2", "knn"])
def test_foreground_without_shadow_or_speckle(method):
    empties, frame, body, shadow = _scene()
    model = BackgroundModel.fit(empties * (3 if method != "median" else 1),
                                SilhouetteSettings(method=method))
    mask = model.mask(frame)
    recall = np.sum(mask & body) / body.sum()
    false_pos = np.sum(mask & ~body) / body.sum()
    in_shadow = np.sum(mask & shadow) / shadow.sum()
    print(f"{method}: recall {recall:.3f}, false positives {false_pos:.3f} of the body, shadow {in_shadow:.3f}")
    assert recall > 0.97
    assert false_pos < 0.05
    assert in_shadow < 0.05


def test_shadow_suppression_matters():
    empties, frame, body, shadow = _scene()
    s = SilhouetteSettings(shadow_ratio=(0.99, 1.0))  # shadow test effectively off
    mask = BackgroundModel.fit(empties, s).mask(frame)
    assert np.sum(mask & shadow) / shadow.sum() > 0.5


def test_silhouette_input_errors():
    with pytest.raises(InvalidInputError, match="method"):
        SilhouetteSettings(method="magic")
    with pytest.raises(InvalidInputError, match="at least one"):
        BackgroundModel.fit([])
    model = BackgroundModel.fit([np.zeros((10, 10, 3), np.uint8)])
    with pytest.raises(InvalidInputError, match="background is 10x10"):
        model.mask(np.zeros((12, 10, 3), np.uint8))
