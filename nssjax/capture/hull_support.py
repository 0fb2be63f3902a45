"""The subject's hull in the plate-free silhouettes (:mod:`nssjax.capture.plate_free`, step 3): the
subject's component of each frame's carved occupancy, and its projection into every camera."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi

from .cameras import Rig
from .carving import VoxelGrid
from .pixel_foreground import _disk


def _subject(occ: np.ndarray, shape, gap: int) -> np.ndarray:
    """The subject in each frame's occupancy (T, V) -> (T, V): the voxels of the largest
    26-connected component, where pieces at most ``2 gap`` empty voxels apart count as one (each
    grown by ``gap`` voxels before labelling; a hull the silhouettes break at a knee or an ankle
    keeps its legs)."""
    out = np.zeros_like(occ)
    cross = ndi.generate_binary_structure(3, 1)
    for i, o in enumerate(occ):
        g = o.reshape(shape)
        joined = ndi.binary_dilation(g, cross, iterations=gap) if gap > 0 else g
        lab, n = ndi.label(joined, np.ones((3, 3, 3)))
        if n:
            lab = np.where(g, lab, 0)
            sizes = np.bincount(lab.ravel())
            sizes[0] = 0
            out[i] = (lab == int(np.argmax(sizes))).ravel()
    return out


def _project(rig: Rig, grid: VoxelGrid, occ: np.ndarray, margin: int, convex: bool) -> list[np.ndarray]:
    """Per camera the (T, h, w) image of each frame's voxels, each voxel drawn as a disk of its
    projected radius, dilated by ``margin`` px (or the convex hull of the projections)."""
    centres = grid.centres()
    half = 0.87 * float(np.max(grid.voxel_size))
    out = []
    for cam in rig:
        w, h = cam.image_size
        img = np.zeros((len(occ), h, w), dtype=bool)
        for i, o in enumerate(occ):
            pts = centres[o]
            if len(pts) == 0:
                continue
            uv, seen = cam.project_visible(pts)
            uv = uv[seen]
            if len(uv) == 0:
                continue
            depth = cam.to_camera(pts[seen])[:, 2]
            r = float(np.median(half * cam.K[0, 0] / depth))
            canvas = np.zeros((h, w), dtype=np.uint8)
            if convex:
                hull = cv2.convexHull(np.round(uv).astype(np.int32))
                cv2.fillConvexPoly(canvas, hull, 1)
                rr = int(np.ceil(r)) + margin
            else:
                col_row = np.floor(uv + 0.5).astype(int)
                canvas[col_row[:, 1], col_row[:, 0]] = 1
                rr = int(np.ceil(r)) + margin
            if rr > 0:
                canvas = cv2.dilate(canvas, _disk(rr))
            img[i] = canvas > 0
        out.append(img)
    return out
