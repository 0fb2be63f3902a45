"""OpenCV FileStorage files (XML / YAML / JSON) opened and written in memory: shared by ``formats``
(nssjax's camera and rig files) and ``rig_easymocap`` (EasyMocap's), so that neither imports the other."""

from __future__ import annotations

from pathlib import Path

import cv2

from ..errors import DataNotFoundError, InvalidInputError

_FS_SUFFIXES = (".xml", ".yml", ".yaml", ".json")
_XML_HEADER = '<?xml version="1.0"?>\n'


def existing_file(path, what: str, give: str | None = None) -> Path:
    """``path`` as a Path when it names an existing file; else nssjax's error naming ``what``."""
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"{what} {p} does not exist")
    if p.is_dir():
        raise InvalidInputError(f"{p} is a folder; give {give or f'the {what} itself'}")
    return p


def _exists(path) -> Path:
    return existing_file(path, "camera file", "a camera file (.xml, .yml, .yaml, .json)")


def _open_storage(path) -> tuple[Path, cv2.FileStorage]:
    p = _exists(path)
    if p.suffix.lower() not in _FS_SUFFIXES:
        raise InvalidInputError(f"{p}: camera files are OpenCV FileStorage {', '.join(_FS_SUFFIXES)}; got '{p.suffix}'")
    text = p.read_text(encoding="utf-8", errors="replace")
    if p.suffix.lower() == ".xml" and not text.lstrip().startswith("<?xml"):
        if "<opencv_storage>" not in text:
            raise InvalidInputError(f"{p}: not an OpenCV FileStorage XML file (no <opencv_storage>)")
        # uu_4cam's intrinsics.xml: FileStorage refuses XML without the header line.
        text = _XML_HEADER + text.lstrip()
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except cv2.error as exc:
        raise InvalidInputError(f"{p}: OpenCV cannot parse this FileStorage file ({exc})") from exc
    except SystemError as exc:  # OpenCV's Python binding reports some parse errors like this
        raise InvalidInputError(f"{p}: OpenCV cannot parse this FileStorage file") from exc
    if not fs.isOpened():
        raise InvalidInputError(f"{p}: OpenCV cannot open this FileStorage file")
    return p, fs


def _storage_text(suffix: str, write) -> str:
    fs = cv2.FileStorage("out" + suffix, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    write(fs)
    return fs.releaseAndGetString()
