"""Deliberately wrong decoders and validators: the suite must fail every one of them.

A *decoder mutant* is the suite's own decoder (:class:`~scml_conformance.decoder.Decoder`)
with exactly one step replaced by a plausible mistake, and it names the
requirement that mistake violates.  A *validator mutant* is a real validator
whose report loses every message of one issue code, as a validator that
lacks that one check would.  ``scml-conformance --coverage`` counts a
requirement as covered only where a mutant violating it fails a case.

Command line, usable as the runner's templates::

    python -m scml_conformance.mutants list
    python -m scml_conformance.mutants decoder --mutation NAME FILE --light=X,Y,Z -o OUT.png
    python -m scml_conformance.mutants validator --drop CODE [--command "scml-validate --format json {file}"] FILE
"""
from __future__ import annotations

import argparse
import io
import json
import math
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from .decoder import Decoder, decode_command, srgb_eotf, srgb_oetf


@dataclass(frozen=True)
class DecoderMutant:
    """One wrong decoder: its name, the requirement IDs it violates, what it does wrong, and its class."""

    name: str
    requirements: tuple[str, ...]
    mistake: str
    decoder: type

    def make(self) -> Decoder:
        return self.decoder()


DECODER_MUTANTS: dict[str, DecoderMutant] = {}


def mutant(name: str, requirements: str, mistake: str):
    """Register the decorated Decoder subclass as the mutant ``name``."""
    def register(cls):
        DECODER_MUTANTS[name] = DecoderMutant(name, tuple(requirements.split()), mistake, cls)
        return cls
    return register


# --- the light ---------------------------------------------------------------
@mutant("light-not-normalised", "SCML-MODEL-1", "evaluates the light direction as given, without normalising it")
class _LightNotNormalised(Decoder):
    def light(self, light):
        return np.asarray(light, np.float64).reshape(3)


@mutant("horizon-light-evaluated", "SCML-MODEL-6", "evaluates lights with lz ≤ 0 by clamping lz to a small positive value")
class _HorizonLightEvaluated(Decoder):
    def light(self, light):
        l = np.asarray(light, np.float64).reshape(3)
        return super().light([l[0], l[1], max(l[2], 1e-3)])


@mutant("jpeg-reduced-scale", "SCML-CONF-4", "decodes JPEG planes at half size (DCT scaling) and enlarges them")
class _JpegReducedScale(Decoder):
    def jpeg_texels(self, data):
        image = Image.open(io.BytesIO(data))
        size = image.size
        image.draft(image.mode, (max(1, size[0] // 2), max(1, size[1] // 2)))
        pixels = np.asarray(image.resize(size, Image.Resampling.NEAREST), np.float64)
        return pixels[:, :, None] if pixels.ndim == 2 else pixels


# --- images and quantisation -------------------------------------------------
@mutant("divisor-two-to-the-b", "SCML-QUANT-1", "dequantises with t / 2^b instead of t / (2^b − 1)")
class _DivisorPowerOfTwo(Decoder):
    def dequantise(self, texels, offset, scale, bits):
        return np.asarray(offset) + np.asarray(scale) * texels / 2 ** bits


@mutant("offset-scale-swapped", "SCML-QUANT-1", "reads offset as the scale and scale as the offset")
class _OffsetScaleSwapped(Decoder):
    def dequantise(self, texels, offset, scale, bits):
        return super().dequantise(texels, scale, offset, bits)


@mutant("sixteen-bit-as-eight", "SCML-QUANT-11 SCML-CONF-3",
        "claims full precision but keeps only the most significant byte of 16-bit texels")
class _SixteenBitAsEight(Decoder):
    def dequantise(self, texels, offset, scale, bits):
        if bits == 16:
            return super().dequantise(np.floor(texels / 256), offset, scale, 8)
        return super().dequantise(texels, offset, scale, bits)


@mutant("plane-srgb-decoded", "SCML-QUANT-5", "treats coefficient texels as sRGB colour and linearises them")
class _PlaneSrgbDecoded(Decoder):
    def plane_texels(self, gltf, folder, plane):
        levels = 2 ** plane.get("bitDepth", 8) - 1
        return np.rint(srgb_eotf(super().plane_texels(gltf, folder, plane) / levels) * levels)


@mutant("coefficients-in-plane-order", "SCML-QUANT-13",
        "ignores a plane's coefficients list and fills the vector in plane and channel order")
class _CoefficientsInPlaneOrder(Decoder):
    def coefficients(self, gltf, folder, model):
        renumbered, next_index = [], 0
        for plane in model["planes"]:
            count = len(plane["coefficients"])
            renumbered.append({**plane, "coefficients": list(range(next_index, next_index + count))})
            next_index += count
        return super().coefficients(gltf, folder, {**model, "planes": renumbered})


@mutant("jpeg-ycbcr-kept", "SCML-QUANT-12", "takes a JFIF JPEG's YCbCr components as R, G and B")
class _JpegYcbcrKept(Decoder):
    def jpeg_texels(self, data):
        image = Image.open(io.BytesIO(data))
        if image.mode == "RGB" and "adobe" not in image.info:
            image.draft("YCbCr", image.size)
        pixels = np.asarray(image, np.float64)
        return pixels[:, :, None] if pixels.ndim == 2 else pixels


@mutant("jpeg-bt709", "SCML-QUANT-12", "converts JFIF YCbCr to RGB with BT.709 instead of BT.601 coefficients")
class _JpegBt709(Decoder):
    def jpeg_texels(self, data):
        ycbcr = _JpegYcbcrKept().jpeg_texels(data)
        if ycbcr.shape[-1] != 3 or _is_adobe(data):
            return super().jpeg_texels(data)
        y, cb, cr = ycbcr[..., 0], ycbcr[..., 1] - 128, ycbcr[..., 2] - 128
        rgb = np.stack([y + 1.5748 * cr, y - 0.1873 * cb - 0.4681 * cr, y + 1.8556 * cb], -1)
        return np.clip(np.rint(rgb), 0, 255)


@mutant("jpeg-adobe-converted", "SCML-QUANT-12 SCML-QUANT-10",
        "applies the YCbCr to RGB conversion to every 3-component JPEG, also to Adobe APP14 transform 0 (RGB)")
class _JpegAdobeConverted(Decoder):
    def jpeg_texels(self, data):
        rgb = super().jpeg_texels(data)
        if rgb.shape[-1] != 3 or not _is_adobe(data):
            return rgb
        y, cb, cr = rgb[..., 0], rgb[..., 1] - 128, rgb[..., 2] - 128
        return np.clip(np.rint(np.stack([y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb], -1)), 0, 255)


@mutant("grey-jpeg-dropped", "SCML-QUANT-12 SCML-QUANT-4",
        "expects 3 components in every JPEG and reads a one-component JPEG's grey channel as 0")
class _GreyJpegDropped(Decoder):
    def jpeg_texels(self, data):
        texels = super().jpeg_texels(data)
        return np.zeros_like(texels) if texels.shape[-1] == 1 else texels


def _ycbcr_420_parts(data: bytes):
    """(Y at full size, Cb and Cr as stored) of a 4:2:0 JFIF JPEG, or None for any other JPEG.

    Pillow's half-scale decode gives the stored chroma: libjpeg-turbo then sizes the chroma IDCT so that no
    upsampling is needed."""
    image = Image.open(io.BytesIO(data))
    if image.mode != "RGB" or "adobe" in image.info or [layer[1:3] for layer in image.layer] != [(2, 2), (1, 1), (1, 1)]:
        return None
    width, height = image.size
    if width < 6:  # narrower chroma is repeated, not interpolated (SCML-QUANT-15): nothing to get wrong
        return None
    image.draft("YCbCr", image.size)
    luma = np.asarray(image, np.float64)[..., 0]
    half = Image.open(io.BytesIO(data))
    half.draft("YCbCr", (max(1, width // 2), max(1, height // 2)))
    chroma = np.asarray(half, np.float64)[..., 1:]
    if chroma.shape[:2] != (-(-height // 2), -(-width // 2)):
        return None
    return luma, chroma


def _bt601_rgb(luma, chroma) -> np.ndarray:
    """SCML-QUANT-12's full-range BT.601 conversion, rounded and clamped."""
    cb, cr = chroma[..., 0] - 128, chroma[..., 1] - 128
    return np.clip(np.rint(np.stack([luma + 1.402 * cr, luma - 0.344136 * cb - 0.714136 * cr, luma + 1.772 * cb], -1)),
                   0, 255)


class Chroma420Decoder(Decoder):
    """A decoder whose 4:2:0 JFIF planes get their texels from Y, the stored chroma and its own upsampling
    (:meth:`upsampled_rgb`, which subclasses give); every other image is decoded as the reference does."""

    def jpeg_texels(self, data):
        parts = _ycbcr_420_parts(data)
        if parts is None:
            return super().jpeg_texels(data)
        luma, chroma = parts
        return self.upsampled_rgb(luma, chroma, *luma.shape)


@mutant("jpeg-chroma-nearest", "SCML-QUANT-15 SCML-CONF-11",
        "upsamples 4:2:0 chroma by repeating each sample over its 2 × 2 pixels (nearest, or a box filter)")
class _JpegChromaNearest(Chroma420Decoder):
    def upsampled_rgb(self, luma, chroma, height, width):
        return _bt601_rgb(luma, chroma.repeat(2, 0).repeat(2, 1)[:height, :width])


@mutant("jpeg-chroma-cosited", "SCML-QUANT-15 SCML-CONF-11",
        "interpolates 4:2:0 chroma linearly as if each sample sat on luma pixel 2i (co-sited) instead of centred")
class _JpegChromaCosited(Chroma420Decoder):
    def upsampled_rgb(self, luma, chroma, height, width):

        def cosited(samples, axis):
            after = np.concatenate([np.take(samples, range(1, samples.shape[axis]), axis),
                                    np.take(samples, [-1], axis)], axis)
            out = np.stack([samples, (samples + after) / 2], axis + 1)
            shape = list(samples.shape)
            shape[axis] *= 2
            return out.reshape(shape)

        return _bt601_rgb(luma, np.rint(cosited(cosited(chroma, 0), 1))[:height, :width])


@mutant("jpeg-chroma-rounding", "SCML-QUANT-15 SCML-CONF-11",
        "upsamples 4:2:0 chroma with the triangle filter but rounds both output phases alike (+8/16, not +8 and +7)")
class _JpegChromaRounding(Chroma420Decoder):
    def upsampled_rgb(self, luma, chroma, height, width):
        c = chroma.astype(np.int64)
        above = np.concatenate([c[:1], c[:-1]])
        below = np.concatenate([c[1:], c[-1:]])
        columns = np.stack([3 * c + above, 3 * c + below], 1).reshape(2 * c.shape[0], *c.shape[1:])
        left = np.concatenate([columns[:, :1], columns[:, :-1]], 1)
        right = np.concatenate([columns[:, 1:], columns[:, -1:]], 1)
        rows = np.stack([(3 * columns + left + 8) // 16, (3 * columns + right + 8) // 16], 2)
        upsampled = rows.reshape(columns.shape[0], 2 * columns.shape[1], 2)[:height, :width]
        return _bt601_rgb(luma, upsampled.astype(np.float64))


def _is_adobe(data: bytes) -> bool:
    """Whether a JPEG has an Adobe APP14 marker (as Pillow reports it)."""
    return "adobe" in Image.open(io.BytesIO(data)).info


# --- PTM and HSH ---------------------------------------------------------------
@mutant("ptm-axes-swapped", "SCML-PTM-1", "evaluates the PTM basis with lu = ly and lv = lx")
class _PtmAxesSwapped(Decoder):
    def ptm_terms(self, l):
        return super().ptm_terms([l[1], l[0], l[2]])


@mutant("ptm-basis-reversed", "SCML-PTM-1", "orders the PTM basis 1, lv, lu, lu·lv, lv², lu²")
class _PtmBasisReversed(Decoder):
    def ptm_terms(self, l):
        return super().ptm_terms(l)[::-1]


@mutant("ptm-lrgb-colour-ignored", "SCML-PTM-3", "outputs the LRGB luminance on every channel, ignoring entries 6-8")
class _PtmLrgbColourIgnored(Decoder):
    def lrgb(self, a, basis):
        return np.repeat((a[..., :6] @ basis)[..., None], 3, axis=-1)


@mutant("ptm-lrgb-luminance-clamped", "SCML-MODEL-3", "clamps the LRGB luminance to [0, 1] before multiplying by the colour")
class _PtmLrgbLuminanceClamped(Decoder):
    def lrgb(self, a, basis):
        return a[..., 6:9] * np.clip(a[..., :6] @ basis, 0, 1)[..., None]


@mutant("channels-interleaved", "SCML-PTM-2 SCML-HSH-3",
        "reads entry C·k + c as the coefficient k of channel c instead of n·c + k")
class _ChannelsInterleaved(Decoder):
    def per_channel(self, a, basis, channels):
        n = len(basis)
        return np.stack([a[..., c:n * channels:channels] @ basis for c in range(channels)], -1)


@mutant("hsh-no-theta-clamp", "SCML-HSH-2", "evaluates HSH at the light's own polar angle, without the θ ≤ 1.52 clamp")
class _HshNoThetaClamp(Decoder):
    def hsh_angles(self, l):
        return l[2], math.atan2(l[1], l[0]) % (2 * math.pi)


@mutant("hsh-condon-shortley", "SCML-HSH-1", "uses the Condon-Shortley sign for the m ≠ 0 terms")
class _HshCondonShortley(Decoder):
    SIGNS = np.array([1, -1, 1, -1, -1, -1, 1, -1, -1, -1, -1, -1, 1, -1, -1, -1], np.float64)

    def hsh_terms(self, l, n):
        return super().hsh_terms(l, n) * self.SIGNS[:n]


@mutant("hsh-sin-cos-swapped", "SCML-HSH-1", "swaps the cos mφ and sin mφ terms of each degree (terms ordered l(l+1) + m)")
class _HshSinCosSwapped(Decoder):
    def hsh_terms(self, l, n):
        return super().hsh_terms(l, n)[[_mirror(k) for k in range(n)]]


def _mirror(k: int) -> int:
    """The index of the same degree and opposite order m (k = l(l + 1) − m)."""
    degree = math.isqrt(k)
    centre = degree * (degree + 1)
    return centre + (centre - k)


@mutant("hsh-phi-axes-swapped", "SCML-HSH-1", "takes φ = atan2(lx, ly) instead of atan2(ly, lx)")
class _HshPhiSwapped(Decoder):
    def hsh_angles(self, l):
        return max(l[2], math.cos(1.52)), math.atan2(l[0], l[1]) % (2 * math.pi)


# --- PCA-RBF and bilinear --------------------------------------------------------
@mutant("rbf-centres-not-normalised", "SCML-RBF-8", "uses the kernel-centre directions as stored, without normalising them")
class _RbfCentresNotNormalised(Decoder):
    def centres(self, stored):
        return stored


@mutant("rbf-gaussian-two-sigma-squared", "SCML-RBF-1", "uses the kernel exp(−d² / (2σ²))")
class _RbfTwoSigmaSquared(Decoder):
    def kernel(self, d2, sigma):
        return np.exp(-d2 / (2 * sigma ** 2))


@mutant("rbf-angular-distance", "SCML-RBF-1", "uses the angle between the directions instead of their chord distance")
class _RbfAngularDistance(Decoder):
    def squared_distances(self, l, centres):
        return np.arccos(np.clip(centres @ l, -1, 1)) ** 2


@mutant("rbf-no-cutoff", "SCML-RBF-1", "keeps every kernel weight, ignoring cutoff")
class _RbfNoCutoff(Decoder):
    def cut(self, w, cutoff):
        return w


@mutant("rbf-no-renormalisation", "SCML-RBF-1", "drops the weights at or below cutoff but does not renormalise the rest")
class _RbfNoRenormalisation(Decoder):
    def renormalise(self, w):
        return w


@mutant("rbf-no-nearest-fallback", "SCML-RBF-2", "outputs zero weights when every weight is at or below cutoff")
class _RbfNoNearestFallback(Decoder):
    def fallback_weights(self, d2):
        return np.zeros(len(d2))


@mutant("rbf-tie-to-highest-index", "SCML-RBF-2", "breaks a tie between nearest centres toward the highest index")
class _RbfTieToHighest(Decoder):
    def nearest(self, d2):
        return int(len(d2) - 1 - np.argmin(d2[::-1]))


@mutant("rbf-lights-ignored", "SCML-RBF-5", "takes every acquisition light as a kernel centre, ignoring the model's lights")
class _RbfLightsIgnored(Decoder):
    def centre_indices(self, model, count):
        return list(range(count))


@mutant("rbf-lights-sorted", "SCML-RBF-5", "takes the model's lights in ascending index order instead of the listed order")
class _RbfLightsSorted(Decoder):
    def centre_indices(self, model, count):
        return sorted(super().centre_indices(model, count))


@mutant("rgb-basis-channel-major", "SCML-RBF-9 SCML-BLN-1", "reads the rgb basis as basis[(c · (k + 1) + p) · N + i]")
class _RgbBasisChannelMajor(Decoder):
    def blend_rgb(self, basis, w, k, n):
        return np.einsum("i,cpi->pc", w, basis.reshape(3, k + 1, n))


@mutant("ycc-bt709", "SCML-RBF-9", "converts ycc models to RGB with BT.709 coefficients")
class _YccBt709(Decoder):
    def ycc_to_rgb(self, y, cb, cr):
        return np.stack([y + 1.5748 * cr, y - 0.1873 * cb - 0.4681 * cr, y + 1.8556 * cb], -1)


@mutant("ycocg-as-ycc", "SCML-RBF-9 SCML-BLN-1", "evaluates ycocg models with the YCbCr transform")
class _YcocgAsYcc(Decoder):
    def ycocg_to_rgb(self, y, co, cg):
        return self.ycc_to_rgb(y, co, cg)


@mutant("ycc-clamped-before-transform", "SCML-MODEL-3", "clamps Y, Cb and Cr to [0, 1] before the colour transform")
class _YccClampedEarly(Decoder):
    def ycc_to_rgb(self, y, cb, cr):
        return super().ycc_to_rgb(*(np.clip(v, 0, 1) for v in (y, cb, cr)))

    def ycocg_to_rgb(self, y, co, cg):
        return super().ycocg_to_rgb(*(np.clip(v, 0, 1) for v in (y, co, cg)))


@mutant("bilinear-axes-swapped", "SCML-BLN-1", "swaps the grid axes: x from (ly − lx) and y from (lx + ly)")
class _BilinearAxesSwapped(Decoder):
    def grid_position(self, l, r):
        x, y = super().grid_position(l, r)
        return y, x


@mutant("bilinear-node-transposed", "SCML-BLN-1", "numbers grid node (a, b) as b + a · R")
class _BilinearNodeTransposed(Decoder):
    def node_index(self, a, b, r):
        return b + a * r


# --- maps and the Lambertian model -----------------------------------------------
@mutant("map-offset-scale-ignored", "SCML-MAP-9", "decodes maps with the default offset and scale, ignoring explicit ones")
class _MapOffsetScaleIgnored(Decoder):
    def map_values(self, gltf, folder, entry):
        return super().map_values(gltf, folder, {k: v for k, v in entry.items() if k not in ("offset", "scale")})


@mutant("map-bit-depth-ignored", "SCML-MAP-9", "decodes every map as 8-bit (t / 255)")
class _MapBitDepthIgnored(Decoder):
    def map_values(self, gltf, folder, entry):
        return super().map_values(gltf, folder, {**entry, "bitDepth": 8})


@mutant("normal-not-renormalised", "SCML-MAP-1 SCML-LAMB-1 SCML-CONF-5", "uses decoded normals without renormalising them")
class _NormalNotRenormalised(Decoder):
    def unit_normals(self, n):
        return n


@mutant("albedo-eotf-skipped", "SCML-MAP-3", "uses sRGB albedo texels as linear albedo")
class _AlbedoEotfSkipped(Decoder):
    def linear_albedo(self, rho, transfer):
        return rho


@mutant("albedo-eotf-on-linear", "SCML-MAP-3", "applies the sRGB EOTF to albedo maps whose transfer is linear")
class _AlbedoEotfOnLinear(Decoder):
    def linear_albedo(self, rho, transfer):
        return super().linear_albedo(rho, "srgb")


@mutant("albedo-gamma-2.2", "SCML-MAP-10", "linearises sRGB albedo with a pure power 2.2 instead of the sRGB EOTF")
class _AlbedoGamma22(Decoder):
    def linear_albedo(self, rho, transfer):
        return np.clip(rho, 0, 1) ** 2.2 if transfer == "srgb" else rho


@mutant("albedo-not-clamped-before-eotf", "SCML-MAP-10", "applies the sRGB EOTF to out-of-range albedo values without clamping")
class _AlbedoNotClamped(Decoder):
    def linear_albedo(self, rho, transfer):
        return np.sign(rho) * srgb_eotf(np.abs(rho)) if transfer == "srgb" else rho


@mutant("linear-output-srgb-encoded", "SCML-MODEL-2 SCML-CONF-3", "applies the sRGB OETF to the output of linear models")
class _LinearOutputEncoded(Decoder):
    def in_signal_space(self, values, signal):
        return srgb_oetf(values) if signal == "linear" else values


# --- choosing what to evaluate -----------------------------------------------------
@mutant("band-ignored", "SCML-BAND-5", "takes every model's channel count from band 0")
class _BandIgnored(Decoder):
    def band_channels(self, root, model):
        return super().band_channels(root, {**model, "band": 0})


@mutant("one-channel-as-rgb", "SCML-CONF-10", "writes a one-channel band's output as RGB")
class _OneChannelAsRgb(Decoder):
    def output_channels(self, channels):
        return 3


@mutant("first-material", "SCML-VIEW-3", "evaluates the first material of the file instead of the one view 0 names")
class _FirstMaterial(Decoder):
    def view_material(self, gltf, view, tile):
        return gltf["materials"][0] if tile is None else super().view_material(gltf, view, tile)


@mutant("tile-offsets-ignored", "SCML-TILE-4", "places every tile at the view's top-left corner")
class _TileOffsetsIgnored(Decoder):
    def place(self, out, tile, values):
        super().place(out, {**tile, "x": 0, "y": 0}, values)


@mutant("viewer-model-ignored", "SCML-COMPAT-4", "ignores viewer.model and shows the first supported model")
class _ViewerModelIgnored(Decoder):
    def choose(self, root, models):
        return super().choose({k: v for k, v in root.items() if k != "viewer"}, models)


@mutant("viewer-model-elsewhere-falls-back", "SCML-COMPAT-8",
        "shows the core material when viewer.model names a model that is not in this view")
class _ViewerModelElsewhere(Decoder):
    def choose(self, root, models):
        preferred = root.get("viewer", {}).get("model")
        if preferred is not None and all(m.get("id") != preferred for m in models):
            return None
        return super().choose(root, models)


@mutant("unknown-colour-model-evaluated", "SCML-COMPAT-2",
        "evaluates a model of an unknown colourModel as rgb instead of ignoring it")
class _UnknownColourModelEvaluated(Decoder):
    def supported(self, root, model):
        if model.get("type") == "ptm" and model.get("colorModel") not in ("rgb", "lrgb"):
            return True
        return super().supported(root, model)

    def evaluate_model(self, gltf, root, view, extension, model, folder, l):
        if model.get("type") == "ptm" and model.get("colorModel") not in ("rgb", "lrgb"):
            a = self.coefficients(gltf, folder, model)
            return self.clamp(np.repeat(a[..., :1], self.band_channels(root, model), axis=-1))
        return super().evaluate_model(gltf, root, view, extension, model, folder, l)


@mutant("unknown-type-rejected", "SCML-COMPAT-1", "refuses a view that holds a model of a type it does not know")
class _UnknownTypeRejected(Decoder):
    KNOWN = ("ptm", "hsh", "rbf", "bilinear", "lambertian")

    def choose(self, root, models):
        unknown = [m.get("type") for m in models if m.get("type") not in self.KNOWN]
        if unknown:
            raise ValueError(f"unknown model type {unknown[0]!r}")
        return super().choose(root, models)


@mutant("fallback-black", "SCML-COMPAT-4 SCML-COMPAT-7", "outputs black when no model of the view is supported")
class _FallbackBlack(Decoder):
    def fallback(self, gltf, folder, material, height, width):
        return np.zeros((height, width, 3))


@mutant("fallback-factor-ignored", "SCML-COMPAT-7", "outputs the base colour texture without its baseColorFactor")
class _FallbackFactorIgnored(Decoder):
    def fallback(self, gltf, folder, material, height, width):
        pbr = material.get("pbrMetallicRoughness", {})
        pbr = {k: v for k, v in pbr.items() if k != "baseColorFactor"}
        return super().fallback(gltf, folder, {**material, "pbrMetallicRoughness": pbr}, height, width)


@mutant("fallback-linear", "SCML-COMPAT-7", "outputs the fallback's linear base colour instead of its sRGB encoding")
class _FallbackLinear(Decoder):
    def fallback_encode(self, linear):
        return linear


# --- pyramids (multiresolution views) ---------------------------------------------------
@mutant("pyramid-level-size-floor", "SCML-PYR-1", "sizes level l as floor(W / 2^(maxLevel − l)) instead of rounding up")
class _PyramidLevelSizeFloor(Decoder):
    def level_size(self, width, height, level):
        step = 2 ** (self.max_level(width, height) - level)
        return max(1, width // step), max(1, height // step)


@mutant("pyramid-base-textures", "SCML-PYR-14", "evaluates the material's base-level textures whatever level is asked for")
class _PyramidBaseTextures(Decoder):
    def entry_texels(self, gltf, folder, entry):
        return self.texels(self.image_bytes(gltf, folder, entry["texture"]["index"]))


@mutant("pyramid-coarse-subsampled", "SCML-PYR-14",
        "derives a coarser level from the full level's tiles by taking every 2^k-th texel instead of reading its own tiles")
class _PyramidCoarseSubsampled(Decoder):
    def level_texels(self, folder, view, entry, level):
        finest = self.max_level(view["width"], view["height"])
        step = 2 ** (finest - level)
        return super().level_texels(folder, view, entry, finest)[::step, ::step]


@mutant("pyramid-overlap-off-by-one", "SCML-PYR-5", "takes a tile's first texel as level pixel cT − O + 1 (one overlap pixel too few)")
class _PyramidOverlapOffByOne(Decoder):
    def tile_origin(self, column, row, tile_size, overlap):
        return max(0, column * tile_size - overlap + 1), max(0, row * tile_size - overlap + 1)


@mutant("pyramid-tile-row-column", "SCML-PYR-7", "names the tile of column c and row r {uri}_files/l/r_c")
class _PyramidTileRowColumn(Decoder):
    def tile_name(self, uri, level, column, row, ext):
        return super().tile_name(uri, level, row, column, ext)


@mutant("pyramid-region-flipped", "SCML-PYR-16", "counts the region's rows from the bottom of the level")
class _PyramidRegionFlipped(Decoder):
    def region_slices(self, region, width, height):
        if region is None:
            return super().region_slices(region, width, height)
        x, y, w, h = region
        return super().region_slices((x, height - y - h, w, h), width, height)


@mutant("pyramid-overlap-from-neighbour", "SCML-PYR-15",
        "copies whole tiles in order, so that a JPEG tile's overlap overwrites its neighbour's core")
class _PyramidOverlapFromNeighbour(Decoder):
    def place_tile(self, out, tile, column, row, tile_size, overlap):
        x0, y0 = self.tile_origin(column, row, tile_size, overlap)
        height, width = out.shape[:2]
        out[y0:min(height, y0 + tile.shape[0]), x0:min(width, x0 + tile.shape[1])] = tile[:height - y0, :width - x0]


# --- validators --------------------------------------------------------------------
def drop_code(report, code: str):
    """``report`` (a Khronos-shaped report, or a list whose first element is one) without the messages of ``code``."""
    if isinstance(report, list):
        return [drop_code(report[0], code), *report[1:]] if report else report
    if not isinstance(report, dict) or not isinstance(report.get("issues"), dict):
        return report
    issues = dict(report["issues"])
    kept = [m for m in issues.get("messages", []) if not (isinstance(m, dict) and m.get("code") == code)]
    issues["messages"] = kept
    for severity, key in ((0, "numErrors"), (1, "numWarnings"), (2, "numInfos"), (3, "numHints")):
        if key in issues:
            issues[key] = sum(1 for m in kept if isinstance(m, dict) and m.get("severity") == severity)
    return {**report, "issues": issues}


def default_validator() -> str:
    beside = Path(sys.executable).parent / "scml-validate"
    command = str(beside) if beside.exists() else (shutil.which("scml-validate") or "scml-validate")
    return f"{shlex.quote(command)} --format json {{file}}"


def validator_command(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m scml_conformance.mutants validator",
                                     description="Run a validator and drop every message of one issue code from its report.")
    parser.add_argument("--drop", required=True, metavar="CODE", help="issue code whose messages are dropped")
    parser.add_argument("--command", default=None, help='validator template with {file} (default: "scml-validate --format json {file}")')
    parser.add_argument("file")
    args = parser.parse_args(argv)
    template = args.command or default_validator()
    command = [part.replace("{file}", args.file) for part in shlex.split(template)]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as error:
        print(f"cannot run the validator: {error}", file=sys.stderr)
        return 2
    try:
        report = json.loads(result.stdout)
    except ValueError:
        sys.stdout.write(result.stdout)
        sys.stderr.write(result.stderr)
        return result.returncode
    print(json.dumps(drop_code(report, args.drop)))
    return result.returncode


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["list"]:
        for item in DECODER_MUTANTS.values():
            print(f"{item.name:<34} {' '.join(item.requirements):<28} {item.mistake}")
        return 0
    if argv[:1] == ["validator"]:
        return validator_command(argv[1:])
    if argv[:1] == ["decoder"]:
        parser = argparse.ArgumentParser(prog="python -m scml_conformance.mutants decoder", add_help=False)
        parser.add_argument("--mutation", required=True, choices=sorted(DECODER_MUTANTS))
        known, rest = parser.parse_known_args(argv[1:])
        return decode_command(DECODER_MUTANTS[known.mutation].make(), rest,
                              f"python -m scml_conformance.mutants decoder --mutation {known.mutation}")
    print("usage: python -m scml_conformance.mutants {list | decoder --mutation NAME FILE --light=X,Y,Z -o OUT "
          "| validator --drop CODE FILE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
