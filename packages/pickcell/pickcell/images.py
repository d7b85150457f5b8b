"""numpy <-> ROS images: raw (rgb8, 32FC1, 16UC1, 32SC1), depth in metres from either depth
encoding, and lossless PNG CompressedImage frames; each read checked, ValueError saying why."""

from __future__ import annotations

import zlib

import cv2
import numpy as np
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header

from pickcell.conversions import check_stamp

ENCODINGS = {"rgb8": (np.uint8, 3), "32FC1": (np.float32, 1), "16UC1": (np.uint16, 1), "32SC1": (np.int32, 1)}
# Depth images: metres as float (32FC1), or millimetres as uint16 with 0 for no depth (16UC1, as
# depth-camera drivers such as realsense-ros send aligned depth). DEPTH names either to a reader.
DEPTH_ENCODINGS = ("32FC1", "16UC1")
DEPTH = "depth"
MAX_DEPTH_MM = 65535
# image_transport's compressed plugin: the topic's suffix and the format of a lossless rgb8 frame
COMPRESSED_SUFFIX = "/compressed"
PNG_FORMAT = "rgb8; png compressed bgr8"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_RGB8 = bytes((8, 2, 0, 0, 0))  # IHDR: bit depth 8, colour type 2 (RGB), deflate, adaptive filters, no interlace


def image_msg(array: np.ndarray, encoding: str, header: Header) -> Image:
    """sensor_msgs/Image of an H x W (x C) array in one of ENCODINGS."""
    dtype, channels = ENCODINGS[encoding]
    data = np.ascontiguousarray(array, dtype=dtype)
    height, width = data.shape[:2]
    return Image(
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * data.itemsize,
        data=data.tobytes(),
    )


def image_array(msg: Image, encoding: str, size_px: int) -> np.ndarray:
    """The array of an Image, or ValueError saying what is wrong with it."""
    if msg.encoding != encoding:
        raise ValueError(f"image encoding is {msg.encoding!r}, expected {encoding!r}")
    if (msg.height, msg.width) != (size_px, size_px):
        raise ValueError(f"image is {msg.height}x{msg.width}, expected {size_px}x{size_px}")
    dtype, channels = ENCODINGS[encoding]
    expected = size_px * size_px * channels * np.dtype(dtype).itemsize
    if len(msg.data) != expected or msg.step != size_px * channels * np.dtype(dtype).itemsize:
        raise ValueError(f"image has {len(msg.data)} bytes with step {msg.step}, expected {expected}")
    array = np.frombuffer(bytes(msg.data), dtype=dtype)
    return array.reshape((size_px, size_px, channels) if channels > 1 else (size_px, size_px))


def depth_msg(depth_m: np.ndarray, encoding: str, header: Header) -> Image:
    """sensor_msgs/Image of an H x W depth array in metres, as 32FC1 (m) or 16UC1 (mm, rounded;
    0 where the depth is not finite, the largest value where it is beyond 65.535 m)."""
    if encoding == "32FC1":
        return image_msg(depth_m, encoding, header)
    if encoding != "16UC1":
        raise ValueError(f"depth encoding {encoding!r} is not one of {DEPTH_ENCODINGS}")
    mm = np.where(np.isfinite(depth_m), np.clip(np.rint(np.nan_to_num(depth_m) * 1000.0), 1, MAX_DEPTH_MM), 0)
    return image_msg(mm.astype(np.uint16), encoding, header)


def depth_array_m(msg: Image, size_px: int) -> np.ndarray:
    """The depth of an Image in metres (float32; NaN where a 16UC1 image has 0, no depth), or
    ValueError saying what is wrong with it."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise ValueError(f"depth image encoding is {msg.encoding!r}, expected one of {', '.join(DEPTH_ENCODINGS)} (m, mm)")
    array = image_array(msg, msg.encoding, size_px)
    if msg.encoding == "32FC1":
        return array
    metres = array.astype(np.float32) / np.float32(1000.0)
    metres[array == 0] = np.nan
    return metres


def compressed_msg(rgb: np.ndarray, header: Header) -> CompressedImage:
    """sensor_msgs/CompressedImage of an H x W x 3 uint8 RGB array, PNG (lossless: the
    receiver gets the same pixels), as image_transport's compressed plugin writes it."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR))
    assert ok, "OpenCV failed to encode a PNG"
    return CompressedImage(header=header, format=PNG_FORMAT, data=png.tobytes())


def compressed_array(msg: CompressedImage, size_px: int) -> np.ndarray:
    """The RGB array of a PNG CompressedImage of size_px x size_px, or ValueError saying
    what is wrong with it. The size in its header is checked before it is decoded (no
    image is inflated that is not the one expected)."""
    if msg.format != PNG_FORMAT:
        raise ValueError(f"compressed image format is {msg.format[:60]!r}, expected {PNG_FORMAT!r}")
    data = bytes(msg.data)
    limit = 2 * size_px * size_px * 3 + 4096  # PNG of the worst (random) image stays well below
    if len(data) > limit or len(data) < 33 or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError(f"compressed image of {len(data)} bytes is not a PNG of at most {limit} bytes")
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if (height, width) != (size_px, size_px):
        raise ValueError(f"compressed image is {height}x{width}, expected {size_px}x{size_px}")
    if data[24:29] != PNG_RGB8:
        raise ValueError(f"compressed image is not a plain 8-bit RGB PNG (IHDR depth, colour type, methods {list(data[24:29])})")
    inflated = png_inflated_bytes(data, size_px * (1 + 3 * size_px))
    if inflated != size_px * (1 + 3 * size_px):
        raise ValueError(f"compressed image's pixel data inflate to {inflated} bytes, not the {size_px * (1 + 3 * size_px)} of its size")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape != (size_px, size_px, 3):
        raise ValueError("compressed image does not decode to a colour image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def png_inflated_bytes(png: bytes, expected: int) -> int:
    """How many bytes the IDAT chunks of ``png`` inflate to, counting no further than
    ``expected`` + 1 (a small body that inflates to far more is not decoded); -1 if its
    chunks or its zlib stream are broken."""
    body, at = b"", 8
    while at + 8 <= len(png):
        length, kind = int.from_bytes(png[at : at + 4], "big"), png[at + 4 : at + 8]
        if at + 12 + length > len(png):
            return -1
        body += png[at + 8 : at + 8 + length] if kind == b"IDAT" else b""
        at += 12 + length
        if kind == b"IEND":
            break
    try:
        return len(zlib.decompressobj().decompress(body, expected + 1))
    except zlib.error:
        return -1


def received_image(msg: Image, encoding: str, size_px: int, now_ns: int) -> np.ndarray:
    """The array of an Image that arrived at a node whose clock reads ``now_ns``, or
    ValueError saying what is wrong with it (its stamp, see ``check_stamp``, or its contents);
    ``encoding`` DEPTH: a depth image in either DEPTH_ENCODINGS, in metres."""
    check_stamp(msg.header.stamp, now_ns)
    return depth_array_m(msg, size_px) if encoding == DEPTH else image_array(msg, encoding, size_px)
