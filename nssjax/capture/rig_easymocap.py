"""EasyMocap calibrations: :func:`read_easymocap` and :func:`write_easymocap`.

*EasyMocap*: ``intri.yml`` (``names``, ``K_<name>``, ``dist_<name>``, optional ``H_``/``W_``)
and ``extri.yml`` (``R_<name>`` Rodrigues 3x1, ``Rot_<name>`` 3x3, ``T_<name>`` 3x1 in
metres), OpenCV FileStorage YAML.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataNotFoundError, InvalidInputError
from ..io.atomic import atomic_open
from ._filestorage import _open_storage, _storage_text, existing_file
from ._rigfile_common import _make_rig, _unit_mm
from .cameras import Camera, Rig

__all__ = ["read_easymocap", "write_easymocap"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _easymocap_paths(intri_path, extri_path) -> tuple[Path, Path]:
    p = Path(intri_path)
    if extri_path is None:
        if not p.is_dir():
            if not p.exists():
                raise DataNotFoundError(f"EasyMocap calibration {p} does not exist")
            raise InvalidInputError(f"{p}: give the folder holding intri.yml and extri.yml, or both files")
        p, q = p / "intri.yml", p / "extri.yml"
    else:
        q = Path(extri_path)
    for f in (p, q):
        existing_file(f, "EasyMocap calibration file")
    return p, q


def read_easymocap(
    intri_path: str | os.PathLike, extri_path: str | os.PathLike | None = None, *, unit: str = "m"
) -> Rig:
    """Read EasyMocap's ``intri.yml`` + ``extri.yml`` (or a folder holding both).

    ``unit`` is the length unit of ``T_<name>`` (EasyMocap works in metres).
    """
    ip, ep = _easymocap_paths(intri_path, extri_path)
    mm = _unit_mm(unit, str(ep))
    _, fi = _open_storage(ip)
    _, fe = _open_storage(ep)
    try:
        names_node = fi.getNode("names")
        if names_node.empty() or not names_node.isSeq() or names_node.size() == 0:
            raise InvalidInputError(f"{ip}: no 'names' list of cameras")
        names = []
        for i in range(names_node.size()):
            n = names_node.at(i)
            names.append(n.string() if n.isString() else str(int(n.real())))

        def mat(fs, p, key, sizes):
            node = fs.getNode(key)
            if node.empty() or node.isNone():
                raise InvalidInputError(f"{p}: camera {key.split('_', 1)[1]!r} has no '{key}'")
            m = node.mat()
            if m is None:
                raise InvalidInputError(f"{p}: '{key}' is not a matrix")
            m = np.asarray(m, dtype=np.float64)
            if m.size not in sizes or not np.all(np.isfinite(m)):
                raise InvalidInputError(
                    f"{p}: '{key}' must hold {' or '.join(map(str, sizes))} finite numbers, has {m.size}"
                )
            return m

        def opt_int(key):
            node = fi.getNode(key)
            return None if node.empty() or node.isNone() else int(node.real())

        cams = []
        for name in names:
            K = mat(fi, ip, f"K_{name}", (9,)).reshape(3, 3)
            dist = mat(fi, ip, f"dist_{name}", (4, 5, 8, 12, 14)).reshape(-1)
            rot_node = fe.getNode(f"R_{name}")
            if rot_node.empty() or rot_node.isNone():
                R = mat(fe, ep, f"Rot_{name}", (9,)).reshape(3, 3)
            else:
                R = mat(fe, ep, f"R_{name}", (3, 9))
                R = cv2.Rodrigues(R.reshape(3))[0] if R.size == 3 else R.reshape(3, 3)
                rot_mat = fe.getNode(f"Rot_{name}")
                if not rot_mat.empty() and not np.allclose(
                    mat(fe, ep, f"Rot_{name}", (9,)).reshape(3, 3), R, atol=1e-6
                ):
                    raise InvalidInputError(f"{ep}: 'R_{name}' and 'Rot_{name}' are different rotations")
            T = mat(fe, ep, f"T_{name}", (3,)).reshape(3) * mm
            w, h = opt_int(f"W_{name}"), opt_int(f"H_{name}")
            try:
                cams.append(Camera(K, dist, R, T, None if w is None or h is None else (w, h), name=name))
            except InvalidInputError as exc:
                raise InvalidInputError(f"{ip}: camera {name!r}: {exc}") from exc
    finally:
        fi.release()
        fe.release()
    return _make_rig(ip, cams)


def write_easymocap(path: str | os.PathLike, rig: Rig, *, unit: str = "m") -> tuple[Path, Path]:
    """Write ``intri.yml`` and ``extri.yml`` into the folder ``path`` (translations in ``unit``).

    Image sizes go in as ``W_<name>``/``H_<name>`` (EasyMocap ignores them). Returns both paths.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: give an existing folder for intri.yml and extri.yml")
    mm = _unit_mm(unit, str(folder))
    for c in rig:
        if not _BARE_KEY.fullmatch(c.name):
            raise InvalidInputError(
                f"camera name {c.name!r} cannot be an EasyMocap key (letters, digits, _ and - only); rename it"
            )

    def intri(fs):
        fs.write("names", rig.names)
        for c in rig:
            fs.write(f"K_{c.name}", c.K)
            d = c.dist if c.dist.size >= 5 else np.r_[c.dist, np.zeros(5 - c.dist.size)]
            fs.write(f"dist_{c.name}", d.reshape(1, -1))
            if c.image_size is not None:
                fs.write(f"W_{c.name}", int(c.image_size[0]))
                fs.write(f"H_{c.name}", int(c.image_size[1]))

    def extri(fs):
        fs.write("names", rig.names)
        for c in rig:
            fs.write(f"R_{c.name}", c.rvec.reshape(3, 1))
            fs.write(f"Rot_{c.name}", c.R)
            fs.write(f"T_{c.name}", (c.tvec / mm).reshape(3, 1))

    out = []
    for name, write in (("intri.yml", intri), ("extri.yml", extri)):
        with atomic_open(folder / name, "w", encoding="utf-8") as f:
            f.write(_storage_text(".yml", write))
        out.append(folder / name)
    return out[0], out[1]
