"""Reading acquisitions: light files and the image stack they describe.

An :class:`Acquisition` pairs N unit light directions (view frame: +X image
right, +Y image top, +Z toward the camera) with N image files.  Images are
read one at a time (:meth:`Acquisition.iter_images`), each decoded once, so
that fitting never holds a lights × pixels array.
"""
from __future__ import annotations

import warnings
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path, PureWindowsPath
from typing import Iterator

import numpy as np
import png
from PIL import Image

from . import decode_process
from .bases import srgb_to_linear
from .imageio import describe_texels, png_bit_depth, read_file_pixels
from .errors import AcquisitionError, ScmlWarning

UNIT_TOLERANCE = 1e-3
PREFETCH = 3  # images decoded ahead of the consumer
PROCESS_DECODE_BYTES = 64 << 20  # below this much decoded data a thread decodes: forking a decoder costs more
NEAR_ZERO = 1e-6


@dataclass
class LightFile:
    """The content of a light file: directions (N×3, unit), optional file names, the count line (None when absent)
    and the line number of each entry."""

    directions: np.ndarray
    filenames: list[str] | None
    count: int | None = None
    line_numbers: list[int] = field(default_factory=list)


@dataclass
class Acquisition:
    """Light directions plus the images taken under them.

    ``signal`` is the space of the image values: ``"srgb"`` (sRGB-encoded, the
    default for 8-bit JPEG/PNG photographs) or ``"linear"``.  ``source_files``
    are the capture's files besides the photographs (light file, image list,
    intensities, mask); ``skipped`` names light-file entries left out because
    their images are missing (see :func:`read_lp`).
    """

    directions: np.ndarray
    images: list[Path]
    signal: str = "srgb"
    intensities: np.ndarray | None = None
    mask: np.ndarray | None = None
    shape: tuple[int, int, int] = field(default=(0, 0, 0))
    source_files: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def __post_init__(self) -> None:
        if len(self.directions) != len(self.images):
            raise AcquisitionError(f"{len(self.directions)} light directions but {len(self.images)} images")
        if self.signal not in ("srgb", "linear"):
            raise AcquisitionError(f"signal space must be 'srgb' or 'linear', not {self.signal!r}")

    def __len__(self) -> int:
        return len(self.images)

    def image_bytes(self) -> int:
        """Bytes of one decoded image, from the first image's header (no pixels are decoded; 0 if unreadable)."""
        return decoded_bytes(self.images[0]) if self.images else 0

    def iter_pixels(self, prefetch: int = PREFETCH, hold: int | None = None, reduce: int = 1) -> Iterator[np.ndarray]:
        """Yield each image once as its integer texels (uint8 or uint16, H×W×C), in light order.

        Up to ``prefetch`` images are decoded ahead while the caller works, so
        decoding overlaps fitting: in a child process on Linux when the stack
        holds at least 64 MB of texels (the arrays are views of shared memory,
        valid while the caller holds at most ``hold`` of them, by default
        ``prefetch``), on a thread otherwise.  All images must have the
        size of the first.  ``reduce`` asks JPEGs for a reduced decode (see
        :func:`read_pixels`); the acquisition's ``shape`` is then left alone.
        """
        expected = None
        prefetch = max(1, prefetch)
        hold = prefetch if hold is None else hold
        early = self.__dict__.get("_early_decoding")
        if early is not None and early.reduce != reduce:
            early = None  # a pass at another size (PCA-RBF's sampling) leaves it to the pass it was started for
        elif early is not None:
            del self.__dict__["_early_decoding"]
        slot_bytes = self.image_bytes()
        if self._decodes_in_a_process(prefetch, slot_bytes):
            if early is not None and early.settings == (tuple(map(str, self.images)), slot_bytes, prefetch, hold, reduce):
                decoding = early
            else:
                if early is not None:
                    early.close()
                decoding = decode_process.Decoding(self.images, slot_bytes, prefetch, hold, reduce)
            outer, self._pass_decoding = self.__dict__.get("_pass_decoding"), decoding
            try:
                for index, pixels in enumerate(decoding):
                    if expected is None:
                        expected = (pixels.shape, pixels.dtype)
                        if reduce == 1:
                            self.shape = pixels.shape
                    elif (pixels.shape, pixels.dtype) != expected:
                        raise AcquisitionError(f"{self.images[index].name}: "
                                               f"{describe_texels(pixels.shape, pixels.dtype)} "
                                               f"differs from the first image's {describe_texels(*expected)}")
                    yield pixels
            finally:
                self._pass_decoding = outer
                decoding.close()
            return
        if early is not None:
            early.close()
        with ThreadPoolExecutor(max_workers=1) as pool:
            pending = deque(pool.submit(read_pixels, path, reduce) for path in self.images[:prefetch])
            for index, path in enumerate(self.images):
                pixels = pending.popleft().result()
                if index + prefetch < len(self.images):
                    pending.append(pool.submit(read_pixels, self.images[index + prefetch], reduce))
                if expected is None:
                    expected = (pixels.shape, pixels.dtype)
                    if reduce == 1:
                        self.shape = pixels.shape
                elif (pixels.shape, pixels.dtype) != expected:
                    for future in pending:
                        future.cancel()
                    raise AcquisitionError(f"{path.name}: {describe_texels(pixels.shape, pixels.dtype)} differs "
                                           f"from the first image's {describe_texels(*expected)}")
                yield pixels

    def decoding_idle(self) -> bool:
        """Whether the images the running :meth:`iter_pixels` yields come from a decoding process that has decoded
        every image asked of it so far.

        That process then waits, its core free, until the caller takes the
        next image: a caller may use the core meanwhile (the shared pass
        folds a block on two threads then).  False when no decoding process
        is running, as when images are decoded on a thread.
        """
        decoding = self.__dict__.get("_pass_decoding")
        return decoding is not None and decoding.idle()

    def _decodes_in_a_process(self, prefetch: int, slot_bytes: int) -> bool:
        return (decode_process.available() and len(self.images) > prefetch
                and slot_bytes * len(self.images) >= PROCESS_DECODE_BYTES)

    def start_decoding(self, prefetch: int, hold: int) -> bool:
        """Start decoding now, in a child process, for the next :meth:`iter_pixels` with these ``prefetch`` and
        ``hold``: the first images decode while the caller still imports and prepares.

        Only where :meth:`iter_pixels` would decode in a process; returns
        whether decoding started (or, with the same settings, runs already).
        A later full-size :meth:`iter_pixels` with other settings stops it and
        starts afresh, a reduced-size one leaves it running; :meth:`stop_decoding`
        stops it when no pass follows.
        """
        prefetch = max(1, prefetch)
        slot_bytes = self.image_bytes()
        running = self.__dict__.get("_early_decoding")
        if running is not None and running.settings == (tuple(map(str, self.images)), slot_bytes, prefetch, hold, 1):
            return True
        self.stop_decoding()
        if not self._decodes_in_a_process(prefetch, slot_bytes):
            return False
        self._early_decoding = decode_process.Decoding(self.images, slot_bytes, prefetch, hold)
        return True

    def stop_decoding(self) -> None:
        """Stop the decoding :meth:`start_decoding` started, if no pass has taken it over."""
        early = self.__dict__.pop("_early_decoding", None)
        if early is not None:
            early.close()

    def iter_images(self, linear: bool = False) -> Iterator[np.ndarray]:
        """Yield each image once as float32 H×W×C in [0, 1], converted to linear values when asked."""
        for index, pixels in enumerate(self.iter_pixels()):
            image = to_float(pixels, linear=linear and self.signal == "srgb")
            if self.intensities is not None:
                intensity = np.atleast_1d(self.intensities[index]).astype(np.float32)
                image = image / (intensity.mean() if image.shape[-1] != intensity.size else intensity)
            yield image


@lru_cache(maxsize=4)
def _lookup_table(levels: int, linear: bool) -> np.ndarray:
    values = np.arange(levels, dtype=np.float64) / (levels - 1)
    return (srgb_to_linear(values) if linear else values).astype(np.float32)


def linear_lookup_table(dtype) -> np.ndarray:
    """float32 table from every texel value of ``dtype`` (uint8 or uint16) to its linear value."""
    return _lookup_table(np.iinfo(dtype).max + 1, True)


def to_float(pixels: np.ndarray, linear: bool = False) -> np.ndarray:
    """Integer texels to float32 in [0, 1] by table look-up, undoing the sRGB transfer when ``linear``."""
    if pixels.dtype == np.float32:
        return srgb_to_linear(pixels).astype(np.float32) if linear else pixels
    return np.take(_lookup_table(np.iinfo(pixels.dtype).max + 1, linear), pixels)


def read_pixels(path: Path, reduce: int = 1, into=None) -> np.ndarray:
    """Decode one image (JPEG, 8/16-bit PNG, TIFF, TGA) to its integer texels, uint8 or uint16 H×W×C (C = 1 or 3).

    ``reduce`` (1, 2, 4 or 8) lets a JPEG decode at that fraction of its size
    by DCT scaling, several times faster; other formats ignore it.  With
    ``into`` (a writable buffer of bytes), 8-bit JPEGs are decoded straight
    into it and the result is a view of it (see :func:`_decode_into`); other
    images, or texels that would not fit, come back as a new array.
    """
    path = Path(path)
    if into is not None:
        decoded = _decode_into(path, reduce, into)
        if decoded is not None:
            return decoded
    try:
        if path.suffix.lower() in (".tif", ".tiff"):
            import tifffile
            pixels = tifffile.imread(path)
        elif path.suffix.lower() == ".png" and png_bit_depth(path.read_bytes()[:32]) == 16:
            pixels = read_file_pixels(path)  # Pillow would truncate 16-bit RGB to 8 bits
        else:
            with Image.open(path) as image:
                if reduce > 1 and image.format == "JPEG":
                    image.draft(image.mode, (image.width // reduce, image.height // reduce))
                if image.mode in ("I;16", "I;16B", "I;16L"):
                    pixels = np.asarray(image).astype(np.uint16)
                elif image.mode == "I":
                    pixels = np.clip(np.asarray(image), 0, 65535).astype(np.uint16)
                else:
                    pixels = np.asarray(image if image.mode in ("L", "RGB") else image.convert("RGB"))
    except FileNotFoundError:
        raise AcquisitionError(f"{path}: image file not found") from None
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError, png.Error) as error:
        raise AcquisitionError(f"{path}: cannot decode image ({error})") from None
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 3, 4):
        raise AcquisitionError(f"{path}: unsupported image layout {pixels.shape}")
    if pixels.shape[2] == 4:
        pixels = pixels[:, :, :3]
    if pixels.dtype not in (np.uint8, np.uint16):
        if pixels.dtype.kind == "f":
            return np.clip(pixels, 0, 1).astype(np.float32)
        pixels = np.clip(pixels, 0, 65535).astype(np.uint16)
    return np.ascontiguousarray(pixels)


def _decode_into(path: Path, reduce: int, buffer) -> np.ndarray | None:
    """:func:`read_pixels` of an 8-bit greyscale or RGB image that Pillow reads (JPEG, TGA, BMP) straight into
    ``buffer`` (a writable buffer of bytes): the texels as a view of it, or None for any other image or when the
    texels would not fit.

    Pillow keeps RGB at four bytes a pixel and packs them on the way out;
    packed here chunk by chunk into ``buffer`` rather than into a bytes
    object that is then copied again, a decoding process spent 80 instead
    of 133 ms per 8-megapixel JPEG (65 of them decoding).
    """
    path = Path(path)
    if path.suffix.lower() in (".tif", ".tiff", ".png"):
        return None  # 16-bit PNGs and TIFFs need read_pixels; 8-bit PNGs are rare in captures
    try:
        with Image.open(path) as image:
            if reduce > 1 and image.format == "JPEG":
                image.draft(image.mode, (image.width // reduce, image.height // reduce))
            if image.mode not in ("L", "RGB"):
                return None
            channels = 1 if image.mode == "L" else 3
            shape = (image.height, image.width, channels)
            if image.width * image.height * channels > len(buffer) or not image.width * image.height:
                return None
            image.load()
            _pack_into(image, memoryview(buffer).cast("B"))
    except FileNotFoundError:
        raise AcquisitionError(f"{path}: image file not found") from None
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as error:
        raise AcquisitionError(f"{path}: cannot decode image ({error})") from None
    return np.frombuffer(buffer, np.uint8, int(np.prod(shape))).reshape(shape)


def _pack_into(image, target: memoryview) -> None:
    """Pillow's packed raw texels of a loaded ``image``, written into ``target`` as its raw encoder emits them
    (what ``Image.tobytes`` joins into one bytes object)."""
    from PIL import ImageFile
    encoder = Image._getencoder(image.mode, "raw", image.mode)
    try:
        encoder.setimage(image.im, (0, 0, *image.size))
        chunk, at = max(ImageFile.MAXBLOCK, image.width * 4), 0
        while True:
            _, status, data = encoder.encode(chunk)
            target[at:at + len(data)] = data
            at += len(data)
            if status:
                break
        if status < 0:
            raise OSError(f"encoder error {status} while unpacking the texels")
    finally:
        encoder.cleanup()


def decoded_bytes(path: Path) -> int:
    """Bytes of the texels :func:`read_pixels` returns for ``path``, from its header alone (0 if unreadable).

    Pillow names a 16-bit RGB PNG or TIFF ``RGB``, as if it had 8 bits, so
    PNG depth comes from the IHDR chunk and TIFF layout from tifffile.
    """
    path = Path(path)
    try:
        suffix = path.suffix.lower()
        if suffix in (".tif", ".tiff"):
            import tifffile
            with tifffile.TiffFile(path) as tiff:
                page = tiff.pages[0]
                shape, itemsize = page.shape, page.dtype.itemsize
            channels = min(shape[2], 3) if len(shape) == 3 else 1
            height, width = shape[:2]
            itemsize = 4 if page.dtype.kind == "f" else min(2, itemsize)
        else:
            with Image.open(path) as image:
                width, height = image.size
                channels = 1 if image.mode in ("L", "I", "I;16", "I;16B", "I;16L") else 3
                itemsize = 2 if image.mode.startswith("I") else 1
            if suffix == ".png":
                with path.open("rb") as stream:
                    itemsize = 2 if png_bit_depth(stream.read(32)) == 16 else 1
    except (OSError, ValueError, IndexError, Image.DecompressionBombError):
        return 0
    return width * height * channels * itemsize


def read_image(path: Path) -> np.ndarray:
    """Decode one image to float32 H×W×C in [0, 1] (texel / 255 or / 65535)."""
    return to_float(read_pixels(path))


def _normalise(directions: np.ndarray, source: str) -> np.ndarray:
    lengths = np.linalg.norm(directions, axis=1)
    if np.any(lengths < NEAR_ZERO):
        first = int(np.argmax(lengths < NEAR_ZERO))
        raise AcquisitionError(f"{source}: light {first + 1} has a near-zero direction vector")
    off = np.abs(lengths - 1) > UNIT_TOLERANCE
    if np.any(off):
        warnings.warn(f"{source}: {int(off.sum())} light directions were not unit vectors "
                      f"(lengths {lengths.min():.3f}-{lengths.max():.3f}); normalised", ScmlWarning, stacklevel=3)
    return directions / lengths[:, None]


def read_lp(path: Path, check_count: bool = True) -> LightFile:
    """Read an RTIBuilder/Relight ``.lp`` light file, or a list of bare ``x y z`` lines.

    Accepts a count line (with trailing spaces), blank lines, CRLF line ends,
    Windows backslash paths and file names with spaces; non-unit vectors are
    normalised with a :class:`ScmlWarning`.  A count that does not match the
    lines (unless ``check_count`` is false: :func:`open_lp` then pairs the
    entries with the folder), a near-zero vector or an unparsable line raises
    :class:`AcquisitionError`.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig", errors="replace")
    except OSError as error:
        raise AcquisitionError(f"{path}: cannot read light file ({error.strerror})") from None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        raise AcquisitionError(f"{path}: empty light file")
    count = None
    first = lines[0].split()
    if len(first) == 1 and first[0].isdigit():
        count = int(first[0])
        lines = lines[1:]
    names, vectors, numbers = [], [], []
    for number, line in enumerate(lines, start=2 if count is not None else 1):
        tokens = line.split()
        try:
            vector = [float(token) for token in tokens[-3:]]
        except ValueError:
            raise AcquisitionError(f"{path}:{number}: expected 'filename x y z' or 'x y z', got {line[:60]!r}") from None
        if len(tokens) < 3:
            raise AcquisitionError(f"{path}:{number}: expected three numbers, got {line[:60]!r}")
        vectors.append(vector)
        numbers.append(number)
        names.append(line.rsplit(None, 3)[0] if len(tokens) > 3 else None)
    if check_count and count is not None and count != len(vectors):
        raise AcquisitionError(f"{path}: the count line says {count} lights but {len(vectors)} are listed")
    if any(name is None for name in names) and not all(name is None for name in names):
        raise AcquisitionError(f"{path}: some lines name an image and others do not")
    directions = _normalise(np.array(vectors, dtype=np.float64), str(path))
    filenames = None if names[0] is None else [PureWindowsPath(name).as_posix() if "\\" in name else name
                                               for name in names]
    return LightFile(directions, filenames, count, numbers)


def open_lp(path: Path, signal: str | None = None) -> Acquisition:
    """Open an acquisition from a ``.lp`` file (or a folder holding exactly one) and its images.

    When the count line disagrees with the entries, the entries are paired
    with the images present only if that pairing is unambiguous (see
    :func:`pair_with_folder`); the entries left out are named in a
    :class:`ScmlWarning` and in the acquisition's ``skipped``.
    """
    path = Path(path)
    if path.is_dir():
        candidates = sorted(path.glob("*.lp"))
        if len(candidates) != 1:
            raise AcquisitionError(f"{path}: expected one .lp file in the folder, found {len(candidates)}")
        path = candidates[0]
    lights = read_lp(path, check_count=False)
    if lights.filenames is None:
        if lights.count is not None and lights.count != len(lights.directions):
            raise AcquisitionError(f"{path}: the count line says {lights.count} lights but {len(lights.directions)} are listed")
        raise AcquisitionError(f"{path}: the light file names no images")
    skipped = []
    if lights.count is not None and lights.count != len(lights.directions):
        keep = pair_with_folder(path, lights)
        skipped = [f"{lights.filenames[i]} (line {lights.line_numbers[i]})" for i in range(len(lights.filenames))
                   if i not in keep]
        warnings.warn(f"{path}: the count line says {lights.count} lights but {len(lights.directions)} are listed; "
                      f"the entries naming missing images were skipped: {', '.join(skipped)}", ScmlWarning, stacklevel=2)
        lights = LightFile(lights.directions[keep], [lights.filenames[i] for i in keep], lights.count,
                           [lights.line_numbers[i] for i in keep])
    images = [_locate(path.parent, name) for name in lights.filenames]
    return Acquisition(lights.directions, images, signal=signal or default_signal(images[0]), source_files=[path],
                       skipped=skipped)


def pair_with_folder(path: Path, lights: LightFile) -> list[int]:
    """Indices of the entries of ``lights`` to keep when its count line disagrees with its entries.

    The pairing is accepted only when it is unambiguous: no file name is
    listed twice, the count line equals the number of listed images that are
    present, and every image in their folders with their extensions is
    listed.  Otherwise :class:`AcquisitionError` says why, in one line.
    """
    listed = f"{path}: the count line says {lights.count} lights but {len(lights.directions)} are listed"
    folder = path.parent
    names = lights.filenames
    resolved = [_find(folder, name) for name in names]
    keys = [str(p.resolve()) if p is not None else name for p, name in zip(resolved, names)]
    duplicates = sorted({name for name, key in zip(names, keys) if keys.count(key) > 1})
    if duplicates:
        raise AcquisitionError(f"{listed}, and {duplicates[0]!r} is listed more than once; refusing to guess the pairing")
    present = [i for i, p in enumerate(resolved) if p is not None]
    if len(present) != lights.count:
        raise AcquisitionError(f"{listed}, and {len(present)} of the listed images are present: the count matches "
                               f"neither; refusing to guess the pairing")
    found = {keys[i] for i in present}
    suffixes = {resolved[i].suffix.lower() for i in present}
    for directory in sorted({resolved[i].parent for i in present}):
        for candidate in sorted(directory.iterdir()):
            if candidate.is_file() and candidate.suffix.lower() in suffixes and str(candidate.resolve()) not in found:
                raise AcquisitionError(f"{listed}, and the image {candidate.name!r} in the folder is not listed; "
                                       f"refusing to guess the pairing")
    return present


def _find(folder: Path, name: str) -> Path | None:
    """The image file ``name`` names (as :func:`_locate` finds it), or None when it is not there."""
    for candidate in (folder / name, folder / Path(name).name):
        if candidate.is_file():
            return candidate
    return None


def default_signal(image: Path) -> str:
    """The assumed signal space of an image file: ``srgb`` for JPEG and 8-bit PNG photographs,
    ``linear`` for 16-bit images, TGA and TIFF (the classic photometric-stereo and DiLiGenT sets)."""
    suffix = Path(image).suffix.lower()
    if suffix in (".jpg", ".jpeg"):
        return "srgb"
    if suffix == ".png":
        return "linear" if read_image_bits(image) == 16 else "srgb"
    return "linear"


def _locate(folder: Path, name: str) -> Path:
    found = _find(folder, name)
    if found is not None:
        return found
    raise AcquisitionError(f"{folder}: image {name!r} named in the light file is missing")


class ArrayAcquisition(Acquisition):
    """An acquisition whose images are already in memory (N×H×W×C float array in [0, 1]).

    For tests and for callers that render or import stacks themselves.
    """

    def __init__(self, directions: np.ndarray, stack: np.ndarray, signal: str = "linear") -> None:
        self.stack = np.asarray(stack, dtype=np.float32)
        super().__init__(np.asarray(directions, dtype=np.float64), [Path(f"<array {i}>") for i in range(len(stack))],
                         signal=signal)

    def image_bytes(self) -> int:
        return int(self.stack[0].nbytes) if len(self.stack) else 0

    def iter_pixels(self, prefetch: int = PREFETCH, hold: int | None = None, reduce: int = 1) -> Iterator[np.ndarray]:
        self.shape = self.stack.shape[1:]
        yield from self.stack

    def iter_images(self, linear: bool = False) -> Iterator[np.ndarray]:
        for image in self.iter_pixels():
            yield srgb_to_linear(image).astype(np.float32) if linear and self.signal == "srgb" else image


def read_vectors(path: Path, with_count: bool | None = None) -> np.ndarray:
    """Read lines of three numbers (optionally after a count line), e.g. DiLiGenT or classic PS light files."""
    path = Path(path)
    try:
        lines = [line.split() for line in path.read_text(encoding="utf-8-sig", errors="replace").splitlines() if line.strip()]
    except OSError as error:
        raise AcquisitionError(f"{path}: cannot read ({error.strerror})") from None
    count = None
    if lines and len(lines[0]) == 1 and with_count is not False:
        count = int(float(lines[0][0]))
        lines = lines[1:]
    try:
        values = np.array([[float(v) for v in line[:3]] for line in lines], dtype=np.float64)
    except ValueError:
        raise AcquisitionError(f"{path}: expected lines of three numbers") from None
    if values.ndim != 2 or values.shape[1] != 3:
        raise AcquisitionError(f"{path}: expected lines of three numbers")
    if count is not None and count != len(values):
        raise AcquisitionError(f"{path}: the count line says {count} but {len(values)} lines follow")
    return values


def _read_mask(path: Path) -> np.ndarray:
    return read_image(path)[..., 0] > 0.5


def open_diligent(folder: Path, signal: str | None = None) -> Acquisition:
    """A DiLiGenT-style folder: ``filenames.txt``, ``light_directions.txt``, optional ``light_intensities.txt`` and ``mask.png``."""
    folder = Path(folder)
    names = [line.strip() for line in (folder / "filenames.txt").read_text().splitlines() if line.strip()]
    directions = _normalise(read_vectors(folder / "light_directions.txt", with_count=False), str(folder))
    intensities = None
    if (folder / "light_intensities.txt").is_file():
        intensities = read_vectors(folder / "light_intensities.txt", with_count=False)
        if np.any(intensities <= 0):
            raise AcquisitionError(f"{folder}: light intensities must be positive")
    if len(names) != len(directions):
        raise AcquisitionError(f"{folder}: {len(names)} file names but {len(directions)} light directions")
    images = [_locate(folder, name) for name in names]
    mask = _read_mask(folder / "mask.png") if (folder / "mask.png").is_file() else None
    files = [folder / name for name in ("filenames.txt", "light_directions.txt", "light_intensities.txt", "mask.png")
             if (folder / name).is_file()]
    return Acquisition(directions, images, signal=signal or default_signal(images[0]), intensities=intensities, mask=mask,
                       source_files=files)


def read_image_bits(path: Path) -> int:
    """Bits per channel of an image file, from its header (8 or 16).

    A PNG's depth is read from its IHDR: Pillow names a 16-bit RGB PNG ``RGB``.
    """
    try:
        if Path(path).suffix.lower() == ".png":
            with Path(path).open("rb") as stream:
                header = stream.read(32)
            if png_bit_depth(header):
                return 16 if png_bit_depth(header) == 16 else 8
        with Image.open(path) as image:
            return 16 if image.mode.startswith("I") else 8
    except (OSError, ValueError):
        raise AcquisitionError(f"{path}: cannot read image header") from None


def open_ps_set(image_list: Path, lights: Path, signal: str | None = None) -> Acquisition:
    """A classic photometric-stereo set: a light file (count, then ``x y z``) and an image list (count, paths, optional mask)."""
    image_list, lights = Path(image_list), Path(lights)
    directions = _normalise(read_vectors(lights), str(lights))
    entries = [line.strip() for line in image_list.read_text().splitlines() if line.strip()]
    if entries and entries[0].isdigit():
        count, entries = int(entries[0]), entries[1:]
    else:
        count = len(entries)
    names, rest = entries[:count], entries[count:]
    if len(names) != len(directions):
        raise AcquisitionError(f"{image_list}: {len(names)} images but {lights.name} has {len(directions)} lights")
    base = image_list.parent
    images = [_locate_any(base, name) for name in names]
    mask = _read_mask(_locate_any(base, rest[0])) if rest else None
    return Acquisition(directions, images, signal=signal or default_signal(images[0]), mask=mask)


def _locate_any(base: Path, name: str) -> Path:
    """Find ``name`` relative to ``base``, its parent, or by its last two path parts."""
    posix = PureWindowsPath(name).as_posix() if "\\" in name else name
    for candidate in (base / posix, base.parent / posix, base / Path(posix).parent.name / Path(posix).name,
                      base / Path(posix).name):
        if candidate.is_file():
            return candidate
    raise AcquisitionError(f"{base}: image {name!r} not found")


def open_acquisition(path: Path, signal: str | None = None) -> Acquisition:
    """Open any supported acquisition: a ``.lp`` file, a folder with one ``.lp``, or a DiLiGenT-style folder."""
    path = Path(path)
    if not path.exists():
        raise AcquisitionError(f"{path}: no such file or folder")
    if path.is_dir() and (path / "filenames.txt").is_file() and (path / "light_directions.txt").is_file():
        return open_diligent(path, signal)
    return open_lp(path, signal)
