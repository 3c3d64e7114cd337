"""The one pass over the photos that every encode consumer shares.

:func:`run_pass` decodes each image once and hands it, in blocks, to every
consumer: :class:`LinearFold` (least squares whose design matrix is the same
for all pixels: PTM, HSH, least-squares photometric stereo, the ambient
map's weighted mean), :class:`MixedFold` (PCA-RBF's projection) and
:class:`ImageSpool` (the texels of chosen lights, kept in a temporary file
for consumers that need a second look at them without a second decode: the
fit PSNR, robust photometric stereo).
"""
from __future__ import annotations

import functools
import os
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
# Imported with the module, before run_pass limits BLAS to one thread: threadpoolctl limits only the BLAS
# libraries loaded when its limit is set, and SciPy's OpenBLAS (the one scml.fit._blas calls) is not numpy's.
# (Importing it lazily gains nothing: numba's first compiled call imports it anyway.)
import scipy.linalg.cython_blas  # noqa: F401
from threadpoolctl import threadpool_limits

from ..acquisition import Acquisition, linear_lookup_table
from ._blas import accumulate_product, add_weighted_rows
from ._convert_kernel import convert, gather_converted
from ._fold_kernel import TILE_VALUES as FOLD_TILE_VALUES, fold_arrays, load_compiled
from ._idle_core import run_boundaries, share_with_idle_core
from ..bases import srgb_to_linear
from ..errors import FitError, ScmlWarning
from ..models import COMPILED_NORMALS_PIXELS
from ..memory import DEFAULT_BLOCK_BYTES, block_images, populated_zeros  # noqa: F401 - re-exported
from ..scratch import MEMORY_SHARE, in_memory, scratch_file

CONDITION_WARNING = 1e3


def solve_operator(design: np.ndarray, what: str, ridge: float | None = None) -> tuple[np.ndarray, float]:
    """Return (M×N operator mapping N samples to M coefficients, condition number of ``design``).

    More terms than lights is refused.  Above a condition number of 1e3 the
    fit is regularised (Tikhonov, λ = 1e-3 · largest eigenvalue of DᵀD unless
    ``ridge`` is given) and a :class:`ScmlWarning` says so.
    """
    lights, terms = design.shape
    if terms > lights:
        raise FitError(f"{what} needs at least {terms} lights, the acquisition has {lights}")
    singular = np.linalg.svd(design, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    gram = design.T @ design
    if ridge is None and condition > CONDITION_WARNING:
        ridge = 1e-3 * float(singular[0] ** 2)
        warnings.warn(f"{what}: the light layout is ill-conditioned (condition number {condition:.3g}); "
                      f"fitting with Tikhonov regularisation λ={ridge:.3g}", ScmlWarning, stacklevel=3)
    if ridge:
        gram = gram + ridge * np.eye(terms)
    return np.linalg.solve(gram, design.T), condition


class LinearFold:
    """Consumer of :func:`run_pass`: Σ_i operator[:, i] ⊗ image_i, float32 coefficients.

    ``operator`` is M×N (M terms, N lights).  ``linear`` folds the linear
    values of sRGB inputs (table look-up), else the texels / their maximum.
    Per-light intensities are divided out.  The accumulator ``result`` is
    term-major, M × P·C (one row per term, see :mod:`scml.fit._fold_kernel`);
    after the pass, :meth:`values` gives it as H×W×C×M.
    """

    def __init__(self, operator: np.ndarray, linear: bool = False):
        self.operator = np.asarray(operator, np.float64)
        self.linear = linear
        self.result: np.ndarray | None = None
        self.shape: tuple | None = None
        self.columns: list = []

    def values(self) -> np.ndarray:
        """The accumulated H×W×C×M float32 coefficients: a view of the accumulator, whose terms are its slowest
        axis (``np.moveaxis(values, -1, 0)`` is C-contiguous)."""
        if self.result is None:
            raise FitError("the acquisition has no images")
        return np.moveaxis(self.result.reshape((self.operator.shape[0],) + self.shape), 0, -1)


class MixedFold:
    """Consumer of :func:`run_pass`: Σ_i image_i (P×C) @ weights[i] (C×K), float32 P×K.

    Unlike :class:`LinearFold` the channels mix (PCA coefficients of a pixel's
    RGB responses).  Texel normalisation is applied here; per-light factors
    belong in ``weights`` (N×C×K).
    """

    def __init__(self, weights: np.ndarray, linear: bool = False):
        self.weights = np.asarray(weights, np.float32)
        self.linear = linear
        self.result: np.ndarray | None = None


class ImageSpool:
    """Consumer of :func:`run_pass`: the integer texels of the ``lights`` asked for, kept in a scratch file.

    The file (see :func:`scml.scratch.scratch_file`) is anonymous or unlinked
    from the start, so it disappears with the process whatever happens.  It
    is made in memory when the whole spool takes at most ``memory_share``
    (0-1) of the available memory, else on disk; either way its pages are
    not the process's resident memory.  :meth:`read_rows` reads rows of spooled lights back
    without decoding; :meth:`acquisition` wraps the spool as an
    :class:`~scml.acquisition.Acquisition` when every light and row was
    spooled.  ``row_step`` > 1 (or a callable giving it from the first
    photo's H×W×C shape) keeps only every ``row_step``-th row of each photo,
    from row 0: all that the sampled fit PSNR reads (see
    :func:`~scml.fit_quality.psnr_row_step`).

    :meth:`add` only queues a photo: a thread of the spool's own writes it
    (``os.pwrite`` releases the GIL), so the writing overlaps the pass's
    folds on the core the decoder leaves idle.  The caller must keep each
    photo's texels unchanged until :meth:`flush`, which waits for the writes
    queued so far; every read flushes first.
    """

    def __init__(self, lights, row_step=1, memory_share: float = MEMORY_SHARE):
        self.lights = sorted(set(int(light) for light in lights))
        self.memory_share = memory_share
        self._slot = {light: slot for slot, light in enumerate(self.lights)}
        self._file = None
        self._texels = None
        self.shape: tuple | None = None  # the photos' H×W×C
        self.dtype = None
        # Every row_step-th image row is kept (from row 0); a callable picks it from the first photo's shape.
        self._row_step = row_step
        self.row_step = row_step if isinstance(row_step, int) else None
        self._writer: ThreadPoolExecutor | None = None
        self._pending: list = []

    def __contains__(self, light: int) -> bool:
        return light in self._slot

    def add(self, light: int, pixels: np.ndarray) -> None:
        """Queue ``pixels`` (H×W×C texels of ``light``, left unchanged until :meth:`flush`) if that light is spooled."""
        slot = self._slot.get(light)
        if slot is None:
            return
        if self._file is None:
            self.shape, self.dtype = pixels.shape, pixels.dtype
            if self.row_step is None:
                self.row_step = max(1, int(self._row_step(pixels.shape)))
            spool_bytes = len(self.lights) * int(np.prod(self.stored_shape)) * pixels.dtype.itemsize
            self._file = scratch_file(spool_bytes, "scml-spool-", self.memory_share)
            self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scml-spool")
        self._pending.append(self._writer.submit(self._write, slot, pixels))

    def _write(self, slot: int, pixels: np.ndarray) -> None:
        data = memoryview(np.ascontiguousarray(pixels[::self.row_step]).reshape(-1)).cast("B")
        offset, descriptor = slot * len(data), self._file.fileno()
        while len(data):  # pwrite may write less than asked
            written = os.pwrite(descriptor, data, offset)
            data, offset = data[written:], offset + written

    def flush(self) -> None:
        """Wait until every queued photo is written; a failed write raises here (e.g. ``OSError`` on a full disk)."""
        pending, self._pending = self._pending, []
        for write in pending:
            write.result()

    @property
    def stored_shape(self) -> tuple:
        """H'×W×C of each spooled photo as kept: H' = ceil(H / row_step) rows."""
        height = -(-self.shape[0] // self.row_step)
        return (height,) + tuple(self.shape[1:])

    @property
    def in_memory(self) -> bool:
        """Whether the spool's file lives in memory (see :func:`scml.scratch.scratch_file`); False before the first photo."""
        return self._file is not None and in_memory(self._file)

    @property
    def backing(self):
        """The scratch file (flushed): slot after slot of H×W×C texels (the layout of a :class:`~scml.fit._stack.TexelStack`)."""
        self.flush()
        return self._file

    def texels(self) -> np.ndarray:
        """Read-only memory map L×H×W×C of the spooled lights, in light order."""
        self.flush()
        if self._texels is None:
            if self._file is None:
                raise FitError("the acquisition has no images")
            self._texels = np.memmap(self._file, dtype=self.dtype, mode="r",
                                     shape=(len(self.lights),) + self.stored_shape)
        return self._texels

    def read_rows(self, slots, top: int, bottom: int, step: int = 1) -> np.ndarray:
        """Texels J×r×W×C of image rows ``range(top, bottom, step)`` of the spool ``slots``, read into a new array.

        Only kept rows can be read: ``top`` and ``step`` must be multiples of
        :attr:`row_step`.  Plain reads rather than the memory map of
        :meth:`texels`: the pages read stay in the page cache, out of the
        process's resident memory.
        """
        self.flush()
        if self._file is None:
            raise FitError("the acquisition has no images")
        if top % self.row_step or step % self.row_step:
            raise ValueError(f"the spool keeps every {self.row_step}-th row only")
        height, width, channels = self.shape
        stored = range(top // self.row_step, -(-min(bottom, height) // self.row_step), step // self.row_step)
        band = np.empty((len(slots), len(stored), width, channels), self.dtype)
        row_bytes = width * channels * self.dtype.itemsize
        slot_bytes = self.stored_shape[0] * row_bytes
        descriptor = self._file.fileno()
        # Contiguous rows come in one read per slot; strided rows one read each.
        runs = [(stored.start, len(stored))] if stored.step == 1 else [(row, 1) for row in stored]
        for index, slot in enumerate(slots):
            at = 0
            for first, count in runs:
                if not count:
                    continue
                target = memoryview(band[index, at:at + count]).cast("B")
                offset = int(slot) * slot_bytes + first * row_bytes
                if hasattr(os, "preadv"):
                    got = os.preadv(descriptor, [target], offset)
                else:
                    data = os.pread(descriptor, count * row_bytes, offset)
                    got = len(data)
                    target[:got] = data
                if got != count * row_bytes:
                    raise FitError(f"the photo spool was cut short (slot {slot}, rows {top}-{bottom})")
                at += count
        return band

    def acquisition(self, source: Acquisition) -> Acquisition:
        """``source`` with its images read from this spool (every light must be spooled)."""
        if self.lights != list(range(len(source))) or self.row_step != 1:
            raise ValueError("only a spool of every light and row stands in for its acquisition")
        return SpooledAcquisition(source, self)

    def close(self) -> None:
        """Drop the memory map and the scratch file (after the queued writes, whose failures are dropped too)."""
        self._texels = None
        if self._writer is not None:
            self._writer.shutdown(wait=True)
            self._writer, self._pending = None, []
        if self._file is not None:
            self._file.close()
            self._file = None


class SpooledAcquisition(Acquisition):
    """An acquisition whose images are read back from an :class:`ImageSpool` instead of being decoded again."""

    def __init__(self, source: Acquisition, spool: ImageSpool):
        super().__init__(source.directions, list(source.images), signal=source.signal, intensities=source.intensities,
                         mask=source.mask, shape=spool.shape)
        self.spool = spool

    def image_bytes(self) -> int:
        return int(np.prod(self.spool.shape)) * self.spool.dtype.itemsize

    def iter_pixels(self, prefetch: int = 0, hold: int | None = None, reduce: int = 1):
        texels = self.spool.texels()
        for index in range(len(texels)):
            yield np.asarray(texels[index])


@dataclass
class FitPlan:
    """A fit split around the shared pass: the consumers it adds to :func:`run_pass`, and ``finish``,
    which makes the model from their results once the pass is over."""

    label: str
    finish: Callable[[], object]
    folds: list = field(default_factory=list)
    mixed: list = field(default_factory=list)
    # For fits whose basis comes from a pass of their own (PCA-RBF): the same fit, basis kept, for another
    # acquisition of the same lights, e.g. a band of rows of a streamed encode.
    rows: Callable[[object], "FitPlan"] | None = None


def run_plans(acquisition, plans: list, spool: ImageSpool | None = None, progress=None,
              block_bytes: int = DEFAULT_BLOCK_BYTES) -> list:
    """One shared pass for every plan (and the ``spool``); returns the plans' models in order."""
    run_pass(acquisition, [f for p in plans for f in p.folds], [f for p in plans for f in p.mixed], spool, progress,
             block_bytes)
    return [plan.finish() for plan in plans]


def block_images_for(acquisition, block_bytes: int) -> int:
    """Images per folded block of :func:`run_pass` (see :func:`block_images`)."""
    return block_images(block_bytes, acquisition.image_bytes(), len(acquisition))


def run_pass(acquisition, folds=(), mixed=(), spool: ImageSpool | None = None, progress=None,
             block_bytes: int = DEFAULT_BLOCK_BYTES) -> None:
    """Decode every image of ``acquisition`` once and feed it to every consumer; BLAS runs single-threaded meanwhile.

    Each image's texels are kept, as integers, in a block; the block and the
    next one, decoded meanwhile, take at most ``block_bytes`` (and at least
    three images, see :func:`block_images`).  A full block is folded into
    every :class:`LinearFold` tile by tile: a tile of texels is turned into
    floats once per conversion (cast, or for linear folds of sRGB inputs
    looked up in the sRGB table) and added to each fold by one in-place BLAS
    product, so the coefficients are read and written once per block rather
    than once per image.  :class:`MixedFold` consumers fold the same block;
    the :class:`ImageSpool` keeps the images it was asked for.  Memory holds
    the consumers' results plus one block, whatever the number of lights.

    The decoder already keeps one core busy, and a multi-threaded BLAS on the
    other core only contends with it: on 2 cores the first fold (which also
    faults in the coefficient memory) took 1.46 s with two BLAS threads and
    0.30 s with one.
    """
    folds, mixed = list(folds), list(mixed)
    with threadpool_limits(limits=1, user_api="blas"):
        _run_pass(acquisition, folds, mixed, spool, progress, block_bytes)


def _run_pass(acquisition, folds: list, mixed: list, spool, progress, block_bytes: int) -> None:
    lights = len(acquisition)
    hold = block_images_for(acquisition, block_bytes)
    block, shape, dtype, first, filled = [], None, None, 0, 0
    channel_scale, allocating = None, None
    images = acquisition.iter_pixels(prefetch=hold, hold=hold)
    idle = _idle_decoder(acquisition)
    for index, pixels in enumerate(images):
        if shape is None:
            shape, dtype = pixels.shape, pixels.dtype
            allocating = _allocate_results(folds, mixed, shape)
            channel_scale = np.ones((hold, shape[-1]), np.float32)
            if compiled_folds(folds, dtype) or np.prod(shape[:2]) >= COMPILED_NORMALS_PIXELS:
                # About 0.5-1 s in a fresh process, spent while the results are allocated and the rest of the
                # first block decodes; an encode this large loads numba anyway after the pass (to quantise the
                # planes, compute the normals), when no other work would fill the other core.
                load_compiled()
        if pixels.dtype != dtype or pixels.shape != shape:
            raise FitError("all images of an acquisition must have the same size and bit depth")
        if spool is not None:
            spool.add(index, pixels)
        if folds or mixed:
            block.append(pixels.reshape(-1))  # the decoded array itself: no copy
        channel_scale[filled] = 1.0
        divisor = None
        if acquisition.intensities is not None:
            intensity = np.atleast_1d(np.asarray(acquisition.intensities[index], np.float32))
            if intensity.size == shape[-1]:
                channel_scale[filled] = 1.0 / intensity
            else:
                divisor = float(intensity.mean())
        for fold in folds:
            converts = fold.linear and acquisition.signal == "srgb"
            factor = 1.0 if dtype == np.float32 or converts else 1.0 / np.iinfo(dtype).max
            if divisor is not None:
                factor /= divisor
            fold.columns.append(fold.operator[:, index] * factor)
        filled += 1
        if filled == hold or index == lights - 1:
            if allocating is not None:
                allocating.result()
                allocating = None
            _fold_block(folds, mixed, block, first, channel_scale[:filled], acquisition.signal == "srgb", idle)
            if spool is not None:
                spool.flush()  # the decoder may reuse the block's memory once the next photo is asked for
            first += filled
            filled, block = 0, []
        if progress is not None:
            progress.update(1)
    if shape is None:
        raise FitError("the acquisition has no images")
    if allocating is not None:
        allocating.result()
    if filled:
        _fold_block(folds, mixed, block, first, channel_scale[:filled], acquisition.signal == "srgb", idle)
    if spool is not None:
        spool.flush()


def _idle_decoder(acquisition):
    """What tells :func:`_fold` that the pass's decoding process is waiting, so that a second thread may fold
    (None on a single core, or for acquisitions that decode otherwise)."""
    if fold_threads() < 2 or not hasattr(acquisition, "decoding_idle"):
        return None
    return acquisition.decoding_idle


def _allocate_results(folds: list, mixed: list, shape: tuple) -> Future:
    """Start making every consumer's zero-filled result for photos of H×W×C ``shape``, on a thread while the first
    block of photos is still decoding; the future's ``result()`` re-raises what the allocation raised.

    Populating the pages of the coefficients (0.25 ms per MB, 0.2-0.3 s for
    an 8-megapixel HSH fit) releases the GIL, so it no longer delays the
    first fold.
    """
    for fold in folds:
        fold.shape = shape
    values = int(np.prod(shape))

    def allocate() -> None:
        for fold in folds:
            fold.result = populated_zeros((fold.operator.shape[0], values), np.float32)
        for fold in mixed:
            fold.result = populated_zeros((values // shape[-1], fold.weights.shape[2]), np.float32)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scml-allocate")
    allocation = pool.submit(allocate)
    pool.shutdown(wait=False)  # the submitted allocation still runs; the thread ends with it
    return allocation


def _fold_block(folds: list, mixed: list, block: list, first: int, channel_scale: np.ndarray, srgb: bool,
                idle=None) -> None:
    if not mixed:
        _fold_linear(folds, block, channel_scale, srgb, idle)
        return
    # The mixed folds' pixel runs go to a thread per core; the linear folds run on this thread meanwhile.
    flat = [image.reshape(-1, channel_scale.shape[1]) for image in block]
    with ThreadPoolExecutor(max_workers=fold_threads()) as pool:
        pending = [future for fold in mixed
                   for future in _fold_mixed(fold.result, flat, fold.weights[first:first + len(block)], fold.linear,
                                             pool)]
        try:
            _fold_linear(folds, block, channel_scale, srgb)
        finally:
            for future in pending:
                future.result()


def _fold_linear(folds: list, block: list, channel_scale: np.ndarray, srgb: bool, idle=None) -> None:
    groups = {}
    for fold in folds:
        groups.setdefault(fold.linear and srgb, []).append(fold)
    for linear, members in groups.items():
        _fold(members, block, channel_scale, linear, idle)
    for fold in folds:
        fold.columns = []


def accumulate(acquisition, operator: np.ndarray, linear: bool = False, progress=None,
               block_bytes: int = DEFAULT_BLOCK_BYTES) -> np.ndarray:
    """Σ_i operator[:, i] ⊗ image_i in one pass over the images: float32 H×W×C×M (see :func:`run_pass`)."""
    fold = LinearFold(operator, linear)
    run_pass(acquisition, [fold], progress=progress, block_bytes=block_bytes)
    return fold.values()


TILE_VALUES = 64 * 1024


# Folds of at most this many terms go through the compiled loop, larger ones through BLAS.  On blocks of ten
# 8-megapixel photos, with the coefficients term-major (see scml.fit._fold_kernel), in the same runs on the 2-core
# VM: HSH2's 9 terms with the ambient map's 1 took 0.21-0.25 s compiled against 0.35-0.65 s through BLAS, PTM's 6
# with the ambient map 0.16 s against 0.37-0.45 s, least-squares PS's 3 0.08-0.12 s against 0.34-0.38 s; HSH3's 16
# terms 0.33-0.52 s against 0.27-0.32 s (OpenBLAS's product gains on the loop as the terms grow).  A one-term fold
# (the ambient map) joins BLAS's folds when there are any, rather than convert the texels a second time.
COMPILED_FOLD_TERMS = 9


def compiled_folds(folds: list, dtype) -> list:
    """The ``folds`` that :func:`_fold` gives the compiled loop for texels of ``dtype`` (see :data:`COMPILED_FOLD_TERMS`)."""
    if dtype == np.float32:
        return []
    terms = [fold.operator.shape[0] for fold in folds]
    blas = any(count > COMPILED_FOLD_TERMS for count in terms)
    return [fold for fold, count in zip(folds, terms) if count <= COMPILED_FOLD_TERMS and not (blas and count == 1)]


# Runs per block and kind of fold that the idle core may take (see scml.fit._idle_core): some 40 ms each for
# blocks of ten 8-megapixel photos, so that the second thread joins soon after the decoder falls idle.
IDLE_CORE_RUNS = 16


def _fold(folds: list, block: list, channel_scale: np.ndarray, linear: bool, idle=None) -> None:
    """fold.result (M×P, C order) += weightsᵀ (M×b) @ float(block) (b×P) for every fold, in place.

    Integer texels of folds of up to :data:`COMPILED_FOLD_TERMS` terms go to
    the compiled loop of :mod:`scml.fit._fold_kernel`, which converts each
    tile once for all of them; the other folds (and float texels, rare: float
    TIFFs) take :func:`_fold_blas`, with the one-term folds when there are
    any.  A fit's coefficients so depend only on its own number of terms,
    never on the other folds of the pass.  The values are folded in runs of
    whole tiles, which a second thread shares whenever ``idle()`` says
    another core is free (see :func:`~scml.fit._idle_core.share_with_idle_core`).
    """
    dtype = block[0].dtype
    compiled = compiled_folds(folds, dtype)
    others = [fold for fold in folds if not any(fold is chosen for chosen in compiled)]
    values = len(block[0])
    tasks = []
    if compiled:
        table = linear_lookup_table(dtype) if linear else np.empty(0, np.float32)
        weights = np.concatenate([np.stack(fold.columns, axis=1) for fold in compiled]).astype(np.float32)  # T×b
        images = [np.ascontiguousarray(image) for image in block]
        results = [fold.result for fold in compiled]
        tasks += [functools.partial(fold_arrays, images, table, channel_scale, weights, results, start, stop)
                  for start, stop in run_boundaries(values, FOLD_TILE_VALUES, IDLE_CORE_RUNS)]
    if others:
        tile = _blas_tile(channel_scale.shape[1])
        tasks += [functools.partial(_fold_blas, others, block, channel_scale, linear, start, stop)
                  for start, stop in run_boundaries(values, tile, IDLE_CORE_RUNS)]
    share_with_idle_core(tasks, idle)


def _blas_tile(channels: int) -> int:
    """Values per tile of :func:`_fold_blas`: whole pixels of ``channels`` channels."""
    return TILE_VALUES - TILE_VALUES % channels


def _fold_blas(folds: list, block: list, channel_scale: np.ndarray, linear: bool, first: int = 0,
               stop: int | None = None) -> None:
    """:func:`_fold` through BLAS for the values [first, stop) (``first`` a multiple of the tile), a tile at a time:
    the tile's texels are converted to floats once for all ``folds``, then each fold adds one in-place product
    to its term-major result."""
    weights = [np.ascontiguousarray(np.stack(fold.columns, axis=1), np.float32) for fold in folds]  # M×b
    channels = channel_scale.shape[1]
    scaled = not np.all(channel_scale == 1.0)
    dtype = block[0].dtype
    table = linear_lookup_table(dtype) if linear and dtype != np.float32 else None
    tile = _blas_tile(channels)
    stop = len(block[0]) if stop is None else stop
    floats = np.empty((len(block), tile), np.float32)
    for start in range(first, stop, tile):
        width = min(tile, stop - start)
        out = floats[:, :width]
        for row, image in zip(out, block):
            part = image[start:start + width]
            if table is not None:
                convert(part, table, row)
            elif linear:
                row[:] = srgb_to_linear(part)
            else:
                np.copyto(row, part, casting="unsafe")
        if scaled:
            out.reshape(len(block), -1, channels)[:] *= channel_scale[:, None, :]
        # Through ctypes, which leaves the GIL free for a second folding thread: the call SciPy's sgemm wrapper
        # makes (whose wrapper holds the GIL), so the same sums.
        for fold, weight in zip(folds, weights):
            add_weighted_rows(weight, out, fold.result[:, start:start + width])


def accumulate_mixed(acquisition, weights: np.ndarray, linear: bool = False, progress=None,
                     block_bytes: int = DEFAULT_BLOCK_BYTES) -> np.ndarray:
    """Σ_i image_i (P×C) @ weights[i] (C×K) in one pass over the images: float32 P×K (see :class:`MixedFold`)."""
    fold = MixedFold(weights, linear)
    run_pass(acquisition, mixed=[fold], progress=progress, block_bytes=block_bytes)
    return fold.result


MIXED_TILE_PIXELS = 1 << 14


def fold_threads() -> int:
    """Threads that fold a block of :class:`MixedFold`: one per core this process may run on, at most 4."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(4, cores))


def _fold_mixed(result: np.ndarray, block: list, weights: np.ndarray, linear: bool, pool=None) -> list:
    """result (P×K) += [float(image_j) for j in block] (P×b·C) @ weights (b·C×K), in place, a tile at a time.

    The pixels are split into one contiguous run per core, each folded by its
    own thread: the conversion (compiled, ``nogil``) and the product (BLAS
    through :mod:`ctypes`, see :mod:`scml.fit._blas`) both run without the GIL.
    With ``pool`` (an executor) the runs are submitted there and their futures
    returned, for the caller to wait on; without, they are done on return (and
    the list is empty).
    """
    b, channels, k = weights.shape
    dtype = block[0].dtype
    factor = 1.0 if dtype == np.float32 or linear else 1.0 / np.iinfo(dtype).max
    stacked_t = np.ascontiguousarray((weights * np.float32(factor)).reshape(b * channels, k).T)  # K × b·C
    if dtype == np.float32:
        table = None
    else:
        table = linear_lookup_table(dtype) if linear else np.arange(np.iinfo(dtype).max + 1, dtype=np.float32)
    pixels = len(block[0])
    threads = min(fold_threads(), -(-pixels // MIXED_TILE_PIXELS))
    tiles = -(-pixels // MIXED_TILE_PIXELS)
    bounds = [min(pixels, (tiles * part // threads) * MIXED_TILE_PIXELS) for part in range(threads + 1)]

    def fold_run(part: int) -> None:
        floats = np.empty((MIXED_TILE_PIXELS, b, channels), np.float32)
        for start in range(bounds[part], bounds[part + 1], MIXED_TILE_PIXELS):
            width = min(MIXED_TILE_PIXELS, pixels - start)
            out = floats[:width]
            # Gather the tile of every image pixel-major, converting as it goes (one compiled loop per image).
            for index, image in enumerate(block):
                if table is not None:
                    gather_converted(image[start:start + width], table, out, index)
                else:
                    out[:, index, :] = srgb_to_linear(image[start:start + width]) if linear else image[start:start + width]
            accumulate_product(stacked_t, out.reshape(width, b * channels), result[start:start + width])

    if pool is not None:
        return [pool.submit(fold_run, part) for part in range(threads)]
    if threads == 1:
        fold_run(0)
        return []
    with ThreadPoolExecutor(max_workers=threads) as own:
        list(own.map(fold_run, range(threads)))
    return []
