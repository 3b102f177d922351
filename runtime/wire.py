"""How numeric arrays and images travel inside JSON messages.

Every message is one UTF-8 JSON object. Arrays that are more than a handful of numbers are
not written as JSON lists (slow to parse, lossy for floats) but as an ``NDArray`` object:

    {"dtype": "float64", "shape": [T, 4], "data": "<base64 of the C-order little-endian bytes>"}

Images are an ``Image`` object: ``{"width", "height", "encoding", "data"}`` where encoding is
``bgr8`` / ``rgb8`` / ``mono8`` (raw rows, base64) or ``png`` / ``jpeg`` (the file, base64).
A client in any language can build both with its base64 and byte-array primitives.
"""

from __future__ import annotations

import base64
import binascii
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

DType = Literal["float32", "float64", "int32", "int64", "uint8", "uint16"]
_CHANNELS = {"bgr8": 3, "rgb8": 3, "mono8": 1}


def _check_length(data: str, n_bytes: int, what: str) -> None:
    """base64 of n bytes is 4 * ceil(n / 3) characters: a size mismatch is refused before decoding."""
    needed = 4 * ((n_bytes + 2) // 3)
    if len(data) != needed:
        raise ValueError(f"{what} needs {n_bytes} bytes ({needed} base64 characters), data has {len(data)}")


class NDArray(BaseModel):
    """A dense numeric array: dtype, shape and base64 little-endian C-order bytes."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dtype: DType
    shape: tuple[int, ...] = Field(max_length=8)
    data: str

    @model_validator(mode="after")
    def _size_matches_shape(self) -> "NDArray":
        if any(n < 0 for n in self.shape):
            raise ValueError(f"shape must be non-negative, got {list(self.shape)}")
        expected = int(np.prod(self.shape, dtype=np.int64)) * np.dtype(self.dtype).itemsize
        _check_length(self.data, expected, f"shape {list(self.shape)} of {self.dtype}")
        return self

    @classmethod
    def from_numpy(cls, array: np.ndarray) -> "NDArray":
        array = np.asarray(array)
        if array.dtype.name not in DType.__args__:  # type: ignore[attr-defined]
            raise ValueError(f"dtype {array.dtype} cannot travel; use one of {DType.__args__}")  # type: ignore[attr-defined]
        raw = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()
        return cls(dtype=array.dtype.name, shape=array.shape, data=base64.b64encode(raw).decode("ascii"))

    def to_numpy(self) -> np.ndarray:
        try:
            raw = base64.b64decode(self.data, validate=True)
        except binascii.Error as exc:
            raise ValueError(f"array data is not valid base64: {exc}") from exc
        return np.frombuffer(raw, dtype=np.dtype(self.dtype).newbyteorder("<")).reshape(self.shape).astype(
            self.dtype, copy=False
        )


class Image(BaseModel):
    """A camera frame. Raw encodings are row-major, 8 bits per channel, no padding."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width: int = Field(gt=0, le=8192)
    height: int = Field(gt=0, le=8192)
    encoding: Literal["bgr8", "rgb8", "mono8", "png", "jpeg"]
    data: str

    @model_validator(mode="after")
    def _raw_size_matches(self) -> "Image":
        channels = _CHANNELS.get(self.encoding)
        if channels is not None:
            _check_length(self.data, self.width * self.height * channels,
                          f"{self.encoding} image {self.width}x{self.height}")
        return self

    @classmethod
    def from_bgr(cls, image: np.ndarray) -> "Image":
        image = np.ascontiguousarray(image, dtype=np.uint8)
        if image.ndim == 2:
            encoding = "mono8"
        elif image.ndim == 3 and image.shape[2] == 3:
            encoding = "bgr8"
        else:
            raise ValueError(f"image must be HxW or HxWx3 uint8, got shape {image.shape}")
        return cls(
            width=image.shape[1],
            height=image.shape[0],
            encoding=encoding,
            data=base64.b64encode(image.tobytes()).decode("ascii"),
        )

    def to_bgr(self) -> np.ndarray:
        """Decode to an HxWx3 BGR uint8 array (mono8 is expanded)."""
        try:
            raw = base64.b64decode(self.data, validate=True)
        except binascii.Error as exc:
            raise ValueError(f"image data is not valid base64: {exc}") from exc
        if self.encoding in ("png", "jpeg"):
            import cv2  # only compressed frames need OpenCV

            decoded = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
            if decoded is None:
                raise ValueError(f"{self.encoding} image data does not decode")
            if decoded.shape[:2] != (self.height, self.width):
                raise ValueError(
                    f"{self.encoding} image is {decoded.shape[1]}x{decoded.shape[0]}, header says "
                    f"{self.width}x{self.height}"
                )
            return decoded
        pixels = np.frombuffer(raw, np.uint8).reshape(self.height, self.width, _CHANNELS[self.encoding])
        if self.encoding == "mono8":
            return np.repeat(pixels, 3, axis=2)
        if self.encoding == "rgb8":
            return pixels[:, :, ::-1].copy()
        return pixels
