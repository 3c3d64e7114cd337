"""The photos of an acquisition read a band of rows at a time, each photo decoded once, top to bottom.

Photos too large to hold are decoded by libvips in sequential access mode
(pyvips): a JPEG decoder per photo stays open and hands over the next rows
when asked, so only the band's rows of every photo are ever in memory.  A
reduced-size copy of the stack (JPEG DCT-scaled decode, then box means) is
read by :func:`reduced_stack` for the encoder's cheap pre-pass.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..acquisition import Acquisition
from ..errors import AcquisitionError

_FORMATS = {"uchar": np.uint8, "ushort": np.uint16}
# Photos are decoded in crops of a multiple of this many rows, served to bands of any height from a buffer:
# libvips' sequential JPEG reader reads ahead in strips and fails ("out of order read") when the next crop
# starts inside a strip already passed (crops of 36 and of 300 rows did; multiples of 64 and 128 never did).
READ_ROWS = 128


def _pyvips():
    # imported here: libvips starts threads and loads codecs, which only pyramid encodes need
    import pyvips
    pyvips.cache_set_max(0)  # an operation cache would keep decoded regions alive
    return pyvips


def _open(path: Path, **options):
    pyvips = _pyvips()
    try:
        image = pyvips.Image.new_from_file(str(path), **options)
    except pyvips.Error as error:
        raise AcquisitionError(f"{path}: cannot decode image ({_first_line(error)})") from None
    if image.format not in _FORMATS:
        raise AcquisitionError(f"{path}: unsupported sample format {image.format} (8- or 16-bit integers only)")
    if image.bands in (2, 4):
        image = image.extract_band(0, n=image.bands - 1)  # drop alpha, as the flat reader does
    return image


def _first_line(error) -> str:
    text = str(getattr(error, "detail", "") or error).strip()
    return text.splitlines()[0] if text else "libvips error"


def _sequential_options(path: Path) -> dict:
    options = {"access": "sequential"}
    if Path(path).suffix.lower() in (".jpg", ".jpeg", ".png", ".tif", ".tiff"):
        options["fail_on"] = "error"  # a truncated or corrupt photo fails instead of being grey-filled
    return options


class BandReader:
    """Rows [top, top + rows) of every photo of ``acquisition``, requested strictly top to bottom.

    In-memory stacks (:class:`~scml.acquisition.ArrayAcquisition`) are sliced instead.
    """

    def __init__(self, acquisition: Acquisition):
        self.acquisition = acquisition
        self.stack = getattr(acquisition, "stack", None)
        self.images = []
        if self.stack is not None:
            self.height, self.width, self.channels = self.stack.shape[1:]
            self.dtype = self.stack.dtype
            return
        first = None
        for path in acquisition.images:
            image = _open(path, **_sequential_options(path))
            layout = (image.width, image.height, image.bands, image.format)
            if first is None:
                first = layout
            elif layout != first:
                raise AcquisitionError(f"{Path(path).name}: {image.width}x{image.height}, {image.bands} band(s) "
                                       f"{image.format} differs from the first photo's {first[0]}x{first[1]}, "
                                       f"{first[2]} band(s) {first[3]}")
            self.images.append(image)
        if first is None:
            raise AcquisitionError("the acquisition has no images")
        self.width, self.height, self.channels = first[0], first[1], first[2]
        self.dtype = np.dtype(_FORMATS[first[3]])
        self.next_top = 0
        self.decoded = 0  # rows decoded so far, per photo (all alike)
        self.pending = [None] * len(self.images)  # rows decoded but not yet handed out, per photo

    @property
    def shape(self) -> tuple[int, int, int]:
        """(height, width, channels) of every photo."""
        return self.height, self.width, self.channels

    def read(self, top: int, rows: int) -> np.ndarray:
        """L x rows x W x C texels of the band starting at row ``top`` (the band after the previous one)."""
        rows = min(rows, self.height - top)
        if self.stack is not None:
            return self.stack[:, top:top + rows]
        if top != self.next_top:
            raise ValueError("bands must be read top to bottom, each once")
        band = np.empty((len(self.images), rows, self.width, self.channels), self.dtype)
        buffered = 0 if self.pending[0] is None else len(self.pending[0])
        if rows > buffered:
            chunk = min(-(-(rows - buffered) // READ_ROWS) * READ_ROWS, self.height - self.decoded)
            for index in range(len(self.images)):
                fresh = self._decode(index, self.decoded, chunk)
                self.pending[index] = fresh if not buffered else np.concatenate([self.pending[index], fresh])
            self.decoded += chunk
        for index in range(len(self.images)):
            band[index] = self.pending[index][:rows]
            self.pending[index] = self.pending[index][rows:]
        self.next_top = top + rows
        return band

    def _decode(self, index: int, top: int, rows: int) -> np.ndarray:
        pyvips = _pyvips()
        try:
            # a crop is a pipeline of its own, which libvips streams from the sequential decoder; a Region
            # on the image itself would decode the whole photo into memory first
            data = self.images[index].crop(0, top, self.width, rows).write_to_memory()
        except pyvips.Error as error:
            raise AcquisitionError(f"{self.acquisition.images[index]}: cannot decode image ({_first_line(error)})") from None
        return np.frombuffer(data, self.dtype).reshape(rows, self.width, self.channels)


def reduced_stack(acquisition: Acquisition, factor: int) -> np.ndarray:
    """L x ceil(H / factor) x ceil(W / factor) x C texels: each photo shrunk by ``factor`` (box means, rounded).

    JPEGs decode at 1/2, 1/4 or 1/8 of their size by DCT scaling first, several times faster than a full
    decode; the rest of the factor, and other formats, are box means of the decoded rows.
    """
    stack = getattr(acquisition, "stack", None)
    if stack is not None:
        return _box_mean(stack, factor)
    images = []
    for path in acquisition.images:
        load_factor = 1
        if Path(path).suffix.lower() in (".jpg", ".jpeg"):
            load_factor = max(f for f in (1, 2, 4, 8) if f <= factor and factor % f == 0)
        options = _sequential_options(path)
        if load_factor > 1:
            options["shrink"] = load_factor
        image = _open(path, **options)
        rest = factor // load_factor
        pyvips = _pyvips()
        try:
            if rest > 1:
                image = image.shrink(rest, rest)
            data = image.write_to_memory()
        except pyvips.Error as error:
            raise AcquisitionError(f"{path}: cannot decode image ({_first_line(error)})") from None
        images.append(np.frombuffer(data, _FORMATS[image.format]).reshape(image.height, image.width, image.bands))
    shapes = {image.shape for image in images}
    if len(shapes) != 1:
        raise AcquisitionError("all photos of an acquisition must have the same size and bit depth")
    return np.stack(images)


def _box_mean(stack: np.ndarray, factor: int) -> np.ndarray:
    if factor == 1:
        return stack
    lights, height, width, channels = stack.shape
    out_h, out_w = -(-height // factor), -(-width // factor)
    padded = np.zeros((lights, out_h * factor, out_w * factor, channels), np.float64)
    counts = np.zeros((1, out_h * factor, out_w * factor, 1))
    padded[:, :height, :width] = stack
    counts[:, :height, :width] = 1
    sums = padded.reshape(lights, out_h, factor, out_w, factor, channels).sum(axis=(2, 4))
    number = counts.reshape(1, out_h, factor, out_w, factor, 1).sum(axis=(2, 4))
    return (sums / number).astype(stack.dtype)
