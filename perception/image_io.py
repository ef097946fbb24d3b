"""Reading an engineer's image file: PNG, JPEG, TIFF, 8/16-bit or float, grey or colour, as the
detector's intensity array, or one InputError naming the file. A truncated or corrupt file is
refused, never decoded in part (a JPEG missing its end cut the holes in half); data of a lower
bit depth than its container (10-bit in a 16-bit PNG) is scaled by its own depth."""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from models.errors import InputError

MAX_IMAGE_PIXELS = 1 << 28      # 268 MP: larger headers are refused before decoding (a corrupt or hostile file)


def _header_size(data: bytes):
    """(width, height) from a PNG or JPEG header, or None."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] == b"\xff\xd8":
        i = 2
        while i + 9 < len(data):
            if data[i] != 0xFF:
                return None
            marker = data[i + 1]
            if marker == 0xFF:
                i += 1
                continue
            seg = int.from_bytes(data[i + 2:i + 4], "big")
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
            i += 2 + seg
    return None


def _jpeg_truncated(data: bytes) -> bool:
    """A JPEG without its end-of-image marker after the last scan: cut off (entropy-coded data
    never holds 0xFFD9: a 0xFF byte there is stuffed as 0xFF00)."""
    sos = data.rfind(b"\xff\xda")
    return sos < 0 or data.find(b"\xff\xd9", sos) < 0


def _imread_quiet(path: str, flags):
    """cv2.imread with libpng's / libjpeg's messages on fd 2 caught instead of printed;
    returns (image or None, the messages)."""
    import tempfile

    import cv2

    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        return cv2.imread(path, flags), ""
    with tempfile.TemporaryFile() as tmp:
        try:
            os.dup2(tmp.fileno(), 2)
            img = cv2.imread(path, flags)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        return img, tmp.read().decode("utf-8", "replace")


_CORRUPT_WORDS = ("corrupt", "premature end", "truncat", "crc error", "read error", "invalid", "bad ")


def read_image(path, notes=None):
    """An image file as a numpy array, or an InputError naming the file. A truncated or corrupt
    file is refused (libjpeg decodes a cut-off JPEG to a partly grey frame without an error);
    a header claiming more than 268 MP is refused before decoding. ``notes`` (a list) collects
    what the caller should say, e.g. that only page 1 of a multipage TIFF was read."""
    import cv2

    p = Path(path)
    if p.is_dir():
        raise InputError(str(path), "image", "is a directory, not an image file")
    if not p.exists():
        raise InputError(str(path), "image", "no such file")
    if not p.is_file():
        raise InputError(str(path), "image", "not a regular file")
    try:
        with open(p, "rb") as f:
            data = f.read()
    except OSError as e:
        raise InputError(str(path), "image", e.strerror or str(e)) from None
    if not data:
        raise InputError(str(path), "image", "empty file")
    size = _header_size(data[:1 << 16])
    if size is not None and size[0] * size[1] > MAX_IMAGE_PIXELS:
        raise InputError(str(path), "image", f"the header claims {size[0]}x{size[1]} px "
                                             f"({size[0] * size[1] / 1e6:.0f} MP, over the {MAX_IMAGE_PIXELS / 1e6:.0f} MP "
                                             "limit): a corrupt or hostile file")
    if data[:2] == b"\xff\xd8" and _jpeg_truncated(data):
        raise InputError(str(path), "image", "truncated or corrupt image (the JPEG has no end-of-image marker "
                                             "after its last scan)")
    try:
        img, messages = _imread_quiet(str(p), cv2.IMREAD_UNCHANGED)
    except (cv2.error, MemoryError, OverflowError) as e:
        first = (str(e).strip().splitlines() or ["?"])[-1]
        raise InputError(str(path), "image", f"not a readable image (OpenCV: {first[:160]})") from None
    bad = [m for m in messages.splitlines() if any(w in m.lower() for w in _CORRUPT_WORDS)]
    if img is None or img.size == 0:
        if bad:
            raise InputError(str(path), "image", f"truncated or corrupt image ({bad[0].strip()[:120]})")
        raise InputError(str(path), "image", "not a readable image (OpenCV could not decode it)")
    # A decoded JPEG is refused only for libjpeg's data errors, not for its harmless warnings
    # (e.g. "Invalid SOS parameters for sequential JPEG").
    cut = [m for m in messages.splitlines() if "premature end" in m.lower() or "corrupt jpeg data" in m.lower()]
    if cut and data[:2] == b"\xff\xd8":
        raise InputError(str(path), "image", f"truncated or corrupt image ({cut[0].strip()[:120]})")
    if notes is not None:
        try:
            pages = cv2.imcount(str(p)) if data[:4] in (b"II*\x00", b"MM\x00*", b"GIF8") else 1
        except cv2.error:
            pages = 1
        if pages > 1:
            notes.append(f"{pages} pages (frames) in the file: only the first was read")
    return img


def normalise_image(img, source=None, notes=None):
    """The image as detect_holes is tuned for it: intensities on a 0..255 scale. 8-bit images
    are returned as they are (the detector's numbers on them do not change). 16-bit images are
    scaled by their data's bit depth, found from the largest value (10-bit data, 0..1023 in a
    16-bit PNG, is shifted left by 6 bits; full 16-bit data is left for the detector's /257).
    Float images are taken as 0..1 when their largest value is at most 1, as 0..255 DN when at
    most 255, else by bit depth like integers. Non-finite or negative values, integer data below 64 (6 bits) and float data below 16 of 255 are
    refused as too dark to measure."""
    a = np.asarray(img)
    if a.dtype == np.uint8:
        return a
    if a.dtype.kind not in "uif":
        raise InputError(source, "image", f"unsupported pixel type {a.dtype}")
    vals = a[..., :3] if a.ndim == 3 and a.shape[2] in (3, 4) else a
    if a.dtype.kind == "f":
        if not np.isfinite(vals).all():
            raise InputError(source, "image", "has NaN or infinite pixel values")
    mn, mx = float(vals.min()), float(vals.max())
    if mn < 0:
        raise InputError(source, "image", f"has negative pixel values (down to {mn:.4g}): not an intensity image")
    if a.dtype.kind == "f":
        if mx <= 1.0:
            scale, what = 255.0, "float 0..1"
        elif mx <= 255.0:
            scale, what = 1.0, "float 0..255"
        else:
            bits = int(math.ceil(math.log2(mx + 1.0)))
            scale, what = 255.0 / (2 ** bits - 1), f"float {bits}-bit data"
        if mx * scale < 16.0:
            raise InputError(source, "image", f"image range {mn:.4g}..{mx:.4g} ({what}) too dark to measure: "
                                              f"at most {mx * scale:.3g} of 255")
        if notes is not None and scale != 1.0:
            notes.append(f"{what} (values {mn:.4g}..{mx:.4g}) scaled to 0..255")
        return (a.astype(np.float32) * np.float32(scale)) if scale != 1.0 else a.astype(np.float32)
    full_bits = a.dtype.itemsize * 8
    bits = max(int(mx).bit_length(), 1)
    if mx < 64:
        raise InputError(source, "image", f"image range {mn:.0f}..{mx:.0f} ({full_bits}-bit) too dark to measure: "
                                          "fewer than 64 grey levels")
    if a.dtype == np.uint16:
        if bits < 16:
            if notes is not None:
                notes.append(f"16-bit image with values {mn:.0f}..{mx:.0f}: read as {bits}-bit data "
                             f"(scaled by 2^{16 - bits})")
            return (a << np.uint16(16 - bits)).astype(np.uint16)
        return a
    if notes is not None:
        notes.append(f"{a.dtype} image with values {mn:.0f}..{mx:.0f}: read as {bits}-bit data")
    return (a.astype(np.float64) * (255.0 / (2 ** bits - 1))).astype(np.float32)
