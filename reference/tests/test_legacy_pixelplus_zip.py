"""pixel+'s single-file .scml zip: every variant its parser reads, built from known planes, imported exactly; hostile
zips refused with one line; fuzzing; batch discovery of the suffix.

No public .scml sample exists, so each archive here is written from
coefficient planes drawn at random, laid out as pixel+'s
``singleFileScml.js`` looks for them (the archive's root folder first, then
the JSON description, then the images).  Expected values come from pixel+'s
own shader formulas, written out again here, not from the importer.
"""
import io
import json
import struct
import zipfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from PIL import Image

from legacy_checks import (assert_import_refused, assert_only_one_line_errors, imported, mutated,
                           pixelplus_hsh_weights, pixelplus_normals)
from scml.batch.discover import find_items
from scml.cli import main
from scml.gltf import read_file
from scml.legacy.pixelplus_zip import import_pixelplus_zip
from test_legacy_formats import assert_clean

RNG = np.random.default_rng(23)
WIDTH, HEIGHT = 21, 13
LIGHTS = [np.array(v) / np.linalg.norm(v) for v in ([0, 0, 1], [0.5, 0.2, 0.84], [-0.6, 0.3, 0.74],
                                                     [0.1, -0.7, 0.7], [0.8, 0.5, 0.33])]
RELIGHT_PTM = lambda l: [1, l[0], l[1], l[0] ** 2, l[0] * l[1], l[1] ** 2]  # noqa: E731 - pixel+'s ptm weights


def texels(channels=3) -> np.ndarray:
    return RNG.integers(0, 256, (HEIGHT, WIDTH, channels), dtype=np.uint8)


def normal_texels() -> np.ndarray:
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH] / WIDTH
    n = np.stack([np.sin(4 * x) * 0.5, np.cos(3 * y) * 0.4, np.ones_like(x)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.rint((n + 1) / 2 * 255).astype(np.uint8)


def encoded(pixels: np.ndarray, kind: str) -> bytes:
    buffer = io.BytesIO()
    if kind == "jpg":
        Image.fromarray(pixels).save(buffer, format="JPEG", quality=90, subsampling=0)
    else:
        Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


class Archive:
    """The entries of a pixel+ .scml zip under construction, and the numbers it was built from."""

    def __init__(self, kind="png", root="object/"):
        self.kind, self.root, self.files, self.truth = kind, root, {}, {}

    def image(self, stem: str, pixels: np.ndarray) -> str:
        name = f"{stem}.{self.kind}"
        self.files[name] = encoded(pixels, self.kind)
        self.truth[stem] = pixels if self.kind == "png" else np.asarray(Image.open(io.BytesIO(self.files[name])))
        return name

    def write(self, path: Path, description: dict, compression=zipfile.ZIP_STORED) -> Path:
        with zipfile.ZipFile(path, "w", compression) as archive:
            if self.root:
                archive.writestr(zipfile.ZipInfo(self.root), b"")
            archive.writestr(f"{self.root}object.scml", json.dumps(description))
            for name, data in self.files.items():
                archive.writestr(f"{self.root}{name}", data)
        return path


def before_one(archive: Archive, pld=True, hsh=True, ptm=True) -> dict:
    """A description of the generation before SCML 1.0: one-element lists, scalar HSH and comma-list PTM numbers."""
    description = {"width": WIDTH, "height": HEIGHT, "layout": "image"}
    if pld:
        description["pld"] = [{"pld_wl_nor": [{"file": archive.image("nor", normal_texels()), "scale": "1", "bias": "0"}],
                               "pld_wl_alb": [{"file": archive.image("alb", texels()), "scale": "1", "bias": "0"}],
                               "pld_wl_amb": [{"file": archive.image("amb", texels()), "scale": "1", "bias": "0"}]}]
    if hsh:
        archive.truth["hsh_scale"] = [0.9, 0.45, 0.4, 0.42]
        archive.truth["hsh_bias"] = [0.05, -0.2, -0.25, -0.21]
        description["hsh"] = [{f"hsh_plane_{k}": [{"file": archive.image(f"hsh{k}", texels()),
                                                   "scale": str(archive.truth["hsh_scale"][k]),
                                                   "bias": str(archive.truth["hsh_bias"][k])}] for k in range(4)}]
    if ptm:
        archive.truth["ptm_scale"] = [[0.8, 0.7, 0.9], [1.1, 1.2, 1.0]]  # B, G, R order, as pixel+ swizzles
        archive.truth["ptm_bias"] = [[140, 120, 128], [110, 130, 20]]
        description["ptm"] = [{f"ptm_plane_{j}": [{"file": archive.image(f"ptm{j}", texels()),
                                                   "scale": ",".join(map(str, archive.truth["ptm_scale"][j])),
                                                   "bias": ",".join(map(str, archive.truth["ptm_bias"][j]))}]
                               for j in range(2)}]
        description["ptm"][0]["ptm_plane_rgb"] = [{"file": archive.image("ptmrgb", texels()), "scale": "1", "bias": "0"}]
    return description


def plane(archive: Archive, stem: str, pixels, scale=(1, 1, 1), bias=(0, 0, 0)) -> dict:
    return {"file": archive.image(stem, pixels), "scale": [str(s) for s in scale], "bias": [str(b) for b in bias]}


def version_one(archive: Archive, pld=True, hsh=True, ptm=True, rotation=None) -> dict:
    """A description of SCML 1.0: side_0 with objects of {file, scale[3], bias[3]}, Relight-like planes."""
    side = {"metadata": {"width": str(WIDTH), "height": str(HEIGHT)}}
    if pld:
        side["pld"] = {"wl_nor": plane(archive, "nor", normal_texels(), (2, 2, 2), (0.5, 0.5, 0.5)),
                       "wl_alb": plane(archive, "alb", texels()), "wl_amb": plane(archive, "amb", texels())}
    for kind, count in (("hsh", 6), ("ptm", 6)):
        if (hsh if kind == "hsh" else ptm):
            scales = RNG.uniform(0.5, 2.0, (count, 3)).round(3)
            biases = RNG.uniform(0.1, 0.6, (count, 3)).round(3)
            archive.truth[f"{kind}_scale"], archive.truth[f"{kind}_bias"] = scales, biases
            side[kind] = {f"plane_{j}": plane(archive, f"{kind}{j}", texels(), scales[j], biases[j]) for j in range(count)}
    description = {"SCML Version": 1.0, "layout": "image", "side_0": side}
    if rotation is not None:
        description["viewersettings"] = {"zrotation": rotation}
    return description


def _maps_exact(view, archive: Archive) -> None:
    assert np.array_equal(np.rint(view.map("albedo").values * 255).astype(np.uint8), archive.truth["alb"])
    assert np.abs(view.map("normal").values - pixelplus_normals(archive.truth["nor"])).max() < 1e-5
    assert np.array_equal(np.rint(view.map("ambient").values * 255).astype(np.uint8), archive.truth["amb"])


@pytest.mark.parametrize("kind", ["png", "jpg"])
@pytest.mark.parametrize("compression", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
def test_a_zip_before_version_one_imports_pld_hsh_and_lrgb_ptm_exactly(tmp_path, capsys, kind, compression):
    archive = Archive(kind)
    source = archive.write(tmp_path / "object.scml", before_one(archive), compression)
    decoded = imported(source, tmp_path / "object.glb", capsys)
    view, truth = decoded.views[0], archive.truth
    _maps_exact(view, archive)
    assert set(view.models) == {"ps", "hsh1", "ptm"}
    for light in LIGHTS:
        hsh = sum(w * (s * t / 255 + b) for w, s, b, t in
                  zip(pixelplus_hsh_weights(light), truth["hsh_scale"], truth["hsh_bias"], (truth[f"hsh{k}"] for k in range(4))))
        assert np.abs(view.models["hsh1"].relight(light) - np.clip(hsh, 0, 1)).max() < 2e-5
        # pixel+'s ptm shader: texture j read as B, G, R; a = scale · (byte − bias); lum = Σ a P(l) / 255 (its
        # display gain aside); colour = lum · rgb / 255; P = lu², lv², lu·lv for texture 0 and lu, lv, 1 for texture 1.
        terms = [[light[0] ** 2, light[1] ** 2, light[0] * light[1]], [light[0], light[1], 1.0]]
        lum = sum(truth["ptm_scale"][j][i] * (truth[f"ptm{j}"][..., 2 - i].astype(float) - truth["ptm_bias"][j][i])
                  * terms[j][i] for j in range(2) for i in range(3)) / 255
        expected = np.clip(lum[..., None] * truth["ptmrgb"] / 255, 0, 1)
        assert np.abs(view.models["ptm"].relight(light) - expected).max() < 2e-5
    root = decoded.root
    assert root["viewer"]["model"] == "ps"  # pixel+ opens a .scml holding pld in its pld program
    assert root["processing"][0]["parameters"]["root"] == "object/"
    if kind == "jpg":  # 4:4:4 JPEG planes travel byte for byte
        glb = (tmp_path / "object.glb").read_bytes()
        for k in range(4):
            assert archive.files[f"hsh{k}.jpg"] in glb
    assert_clean(tmp_path / "object.glb")


@pytest.mark.parametrize("part", ["pld", "hsh", "ptm"])
def test_each_part_of_a_zip_before_version_one_imports_alone(tmp_path, capsys, part):
    archive = Archive()
    source = archive.write(tmp_path / "part.scml", before_one(archive, **{p: p == part for p in ("pld", "hsh", "ptm")}))
    decoded = imported(source, tmp_path / "part.glb", capsys)
    expected = {"pld": {"ps"}, "hsh": {"hsh1"}, "ptm": {"ptm"}}[part]
    assert set(decoded.views[0].models) == expected and decoded.root["viewer"]["model"] in expected
    assert_clean(tmp_path / "part.glb")


def test_a_version_one_zip_imports_relight_like_hsh_and_ptm_planes_exactly(tmp_path, capsys):
    archive = Archive()
    source = archive.write(tmp_path / "v1.scml", version_one(archive, rotation="90"))
    main(["import", str(source), "-o", str(tmp_path / "v1.glb")])
    error = capsys.readouterr().err
    assert "zrotation" in error and "plane_4 and plane_5 are not imported" in error
    decoded = read_file(tmp_path / "v1.glb")
    view, truth = decoded.views[0], archive.truth
    _maps_exact(view, archive)
    for light in LIGHTS:
        # pixel+'s scml shaders: coefficient of plane j, channel c = scale_c · (t / 255 − bias_c), summed with the
        # light's weights (hsh: planes 0..3 with the HSH weights; ptm: planes 0..5 with 1, lu, lv, lu², lu·lv, lv²).
        for kind, weights in (("hsh", pixelplus_hsh_weights(light)), ("ptm", RELIGHT_PTM(light))):
            relit = sum(w * truth[f"{kind}_scale"][j] * (truth[f"{kind}{j}"] / 255 - truth[f"{kind}_bias"][j])
                        for j, w in enumerate(weights))
            model = view.models["hsh1" if kind == "hsh" else "ptm"]
            assert np.abs(model.relight(light) - np.clip(relit, 0, 1)).max() < 2e-5, kind
    assert decoded.root["viewer"]["model"] == "ps"
    assert decoded.root["processing"][0]["parameters"]["viewersettings"] == {"zrotation": "90"}
    assert_clean(tmp_path / "v1.glb")


def test_version_one_maps_with_their_own_scale_and_bias_are_requantised_with_a_warning(tmp_path, capsys):
    archive = Archive()
    description = version_one(archive, hsh=False, ptm=False)
    description["side_0"]["pld"]["wl_alb"] = plane(archive, "alb", texels(), (0.5, 0.5, 0.5), (0.0, 0.0, 0.0))
    source = archive.write(tmp_path / "scaled.scml", description)
    assert main(["import", str(source), "-o", str(tmp_path / "scaled.glb")]) == 0
    assert "re-quantised" in capsys.readouterr().err
    albedo = read_file(tmp_path / "scaled.glb").views[0].map("albedo").values
    assert np.abs(albedo - np.rint(archive.truth["alb"] * 0.5) / 255).max() < 1e-6
    assert_clean(tmp_path / "scaled.glb")


def test_a_multispectral_version_one_zip_gives_five_bands(tmp_path, capsys):
    archive = Archive()
    pld = {f"{b}_nor": plane(archive, f"{b}nor", normal_texels(), (2, 2, 2), (0.5, 0.5, 0.5))
           for b in ("ir", "r", "g", "b", "uv")}
    for packing in ("rgb", "iruv"):
        for suffix in ("alb", "amb"):
            pld[f"{packing}_{suffix}"] = plane(archive, f"{packing}{suffix}", texels())
    description = {"SCML Version": 1.0, "layout": "image",
                   "side_0": {"metadata": {"width": WIDTH, "height": HEIGHT}, "pld": pld}}
    source = archive.write(tmp_path / "ms.scml", description)
    decoded = imported(source, tmp_path / "ms.glb", capsys)
    assert [b["name"] for b in decoded.root["bands"]] == ["IR", "R", "G", "B", "UV"]
    view = decoded.views[0]
    assert set(view.models) == {"ps_IR", "ps_R", "ps_G", "ps_B", "ps_UV"}
    for band, (packing, channel) in enumerate([("iruv", 0), ("rgb", 0), ("rgb", 1), ("rgb", 2), ("iruv", 1)]):
        albedo = view.map("albedo", band=band).values[..., 0]
        assert np.array_equal(np.rint(albedo * 255).astype(np.uint8), archive.truth[f"{packing}alb"][..., channel])
    assert_clean(tmp_path / "ms.glb")


def test_the_glTF_like_json_now_imports_its_lrgb_ptm(tmp_path, capsys):
    folder = tmp_path / "pp"
    folder.mkdir()
    truth = {j: texels() for j in ("0", "1", "RGB")}
    for key, pixels in truth.items():
        Image.fromarray(pixels).save(folder / f"ptm{key}.png")
    scale, bias = [[1.5, 0.5, 1.0], [0.7, 0.8, 0.9]], [[128, 100, 90], [120, 125, 10]]
    data = {"width": WIDTH, "height": HEIGHT, "ptm": [{
        "ptmCoef0": [{"path": "ptm0.png", "scale": ",".join(map(str, scale[0])), "bias": ",".join(map(str, bias[0]))}],
        "ptmCoef1": [{"path": "ptm1.png", "scale": ",".join(map(str, scale[1])), "bias": ",".join(map(str, bias[1]))}],
        "ptmCoefRGB": [{"path": "ptmRGB.png", "scale": "1", "bias": "0"}]}]}
    (folder / "object.gltf").write_text(json.dumps(data))
    decoded = imported(folder / "object.gltf", tmp_path / "ptm.glb", capsys)
    light = LIGHTS[2]
    terms = [[light[0] ** 2, light[1] ** 2, light[0] * light[1]], [light[0], light[1], 1.0]]
    lum = sum(scale[j][i] * (truth[str(j)][..., 2 - i].astype(float) - bias[j][i]) * terms[j][i]
              for j in range(2) for i in range(3)) / 255
    assert np.abs(decoded.views[0].models["ptm"].relight(light) - np.clip(lum[..., None] * truth["RGB"] / 255, 0, 1)).max() < 2e-5
    assert_clean(tmp_path / "ptm.glb")


# ---------------------------------------------------------------- hostile and broken archives

def _valid(tmp_path: Path, compression=zipfile.ZIP_STORED) -> tuple[Archive, Path]:
    archive = Archive()
    return archive, archive.write(tmp_path / "ok.scml", before_one(archive, ptm=False), compression)


def _entries_with(path: Path, entries: dict, first_dir: str | None = "object/") -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        if first_dir:
            archive.writestr(zipfile.ZipInfo(first_dir), b"")
        for name, data in entries.items():
            if isinstance(name, zipfile.ZipInfo):
                archive.writestr(name, data)
            else:
                archive.writestr(name, data)
    return path


def _bomb_entry(size: int) -> bytes:
    return b"\0" * size


def bad_archives(tmp_path: Path) -> dict:
    archive, valid = _valid(tmp_path)
    data = valid.read_bytes()
    description = json.dumps(before_one(Archive(), hsh=False, ptm=False))
    cases = {}
    cases["truncated"] = (data[:len(data) // 2], "not a readable zip")
    cases["not a zip at all"] = (b"PK\x03\x04" + b"\x00" * 40, "not a readable zip")
    cases["traversal entry name"] = (_entries_with(tmp_path / "t.scml", {"object/object.scml": description,
                                                                         "../evil.png": b"x"}).read_bytes(),
                                     "leads outside the archive")
    cases["absolute entry name"] = (_entries_with(tmp_path / "a.scml", {"/etc/object.scml": description}).read_bytes(),
                                    "leads outside the archive")
    link = zipfile.ZipInfo("object/nor.png")
    link.external_attr = 0o120777 << 16
    cases["symbolic link entry"] = (_entries_with(tmp_path / "l.scml", {"object/object.scml": description,
                                                                         link: b"/etc/passwd"}).read_bytes(),
                                    "symbolic link")
    cases["no description"] = (_entries_with(tmp_path / "n.scml", {"object/nor.png": b"x"}).read_bytes(),
                               "no .scml description")
    cases["missing image entry"] = (_entries_with(tmp_path / "m.scml", {"object/object.scml": description}).read_bytes(),
                                    "is not in the archive")
    with zipfile.ZipFile(tmp_path / "bomb.scml", "w", zipfile.ZIP_DEFLATED) as bomb:
        bomb.writestr(zipfile.ZipInfo("object/"), b"")
        bomb.writestr("object/object.scml", description)
        bomb.writestr("object/nor.png", _bomb_entry(64 << 20), zipfile.ZIP_DEFLATED)
    cases["deflate bomb"] = ((tmp_path / "bomb.scml").read_bytes(), "more than the")
    cases["lying small size"] = (_lie_about_size(tmp_path / "bomb.scml", "object/nor.png", 1000), "damaged")
    cases["lying large size"] = (_lie_about_size(valid, "object/alb.png", None), "bytes, not the")
    cases["patched data entry"] = (_with_flag_bit(valid, "object/alb.png", 5), "is patched data (zip flag bit 5)")
    cases["strongly encrypted entry"] = (_with_flag_bit(valid, "object/nor.png", 6),
                                         "uses strong encryption (zip flag bit 6)")
    cases["description bomb"] = (_entries_with(tmp_path / "d.scml", {"object/object.scml": b" " * (17 << 20)}).read_bytes(),
                                 "more than the")
    cases["not json"] = (_entries_with(tmp_path / "j.scml", {"object/object.scml": b"{nope"}).read_bytes(), "is not JSON")
    for label, change, message in (("unknown version", {"SCML Version": 2.0}, "not one pixel+ reads"),
                                   ("deepzoom layout", {"layout": "deepzoom"}, "layout 'deepzoom' is not read"),
                                   ("fractional width", {"width": 20.5}, "whole number of pixels")):
        edited = dict(json.loads(description), **change)
        cases[label] = (_entries_with(tmp_path / "e.scml", {"object/object.scml": json.dumps(edited)}).read_bytes(), message)
    wrong = Archive()
    wrong_description = before_one(wrong, hsh=False, ptm=False)
    wrong.files["alb.png"] = encoded(RNG.integers(0, 256, (HEIGHT + 1, WIDTH, 3), dtype=np.uint8), "png")
    cases["wrong image size"] = (wrong.write(tmp_path / "w.scml", wrong_description).read_bytes(), "was expected")
    return cases


def _with_header_field(path: Path, entry: str, field: str, local: int, central: int, value) -> bytes:
    """The archive with one field (struct format ``field``) of ``entry``'s headers set to ``value(info)``: at byte
    ``local`` of its local header and byte ``central`` of its central directory record."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(entry)
    new = value(info)
    struct.pack_into(field, data, info.header_offset + local, new)
    record = data.find(b"PK\x01\x02")
    while record >= 0:
        name_length = struct.unpack_from("<H", data, record + 28)[0]
        if bytes(data[record + 46:record + 46 + name_length]) == entry.encode():
            struct.pack_into(field, data, record + central, new)
            break
        record = data.find(b"PK\x01\x02", record + 4)
    return bytes(data)


def _lie_about_size(path: Path, entry: str, size: int | None) -> bytes:
    """The archive with ``entry``'s uncompressed size in its local and central headers replaced (None: doubled)."""
    return _with_header_field(path, entry, "<I", 22, 24, lambda info: size if size is not None else info.file_size * 2)


def _with_flag_bit(path: Path, entry: str, bit: int) -> bytes:
    """The archive with general-purpose flag ``bit`` of ``entry`` set in its local and central headers."""
    return _with_header_field(path, entry, "<H", 6, 8, lambda info: info.flag_bits | 1 << bit)


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    return bad_archives(tmp_path_factory.mktemp("hostile"))


@pytest.mark.parametrize("case", ["truncated", "not a zip at all", "traversal entry name", "absolute entry name",
                                  "symbolic link entry", "no description", "missing image entry", "deflate bomb",
                                  "lying small size", "lying large size", "patched data entry",
                                  "strongly encrypted entry", "description bomb", "not json",
                                  "unknown version", "deepzoom layout", "fractional width", "wrong image size"])
def test_a_hostile_or_broken_zip_gives_one_line_and_no_output(tmp_path, capsys, hostile, case):
    data, message = hostile[case]
    source = tmp_path / "bad.scml"
    source.write_bytes(data)
    # 48 MiB: the 64 MiB bomb is refused on its declared size, before inflating.
    assert_import_refused(source, tmp_path, capsys, message, 48 << 20)


def test_a_scml_that_is_not_a_zip_is_refused_by_name(tmp_path, capsys):
    (tmp_path / "info.scml").write_text("{}")
    assert main(["import", str(tmp_path / "info.scml"), "-o", str(tmp_path / "out.glb")]) == 1
    error = capsys.readouterr().err
    assert "not a zip archive" in error and error.count("\n") == 1


# ---------------------------------------------------------------- fuzzing: only one-line errors, bounded time and memory

FUZZ = settings(max_examples=60, deadline=timedelta(seconds=20), suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(st.booleans(), st.integers(0, 400),
       st.lists(st.tuples(st.integers(0, 10 ** 5), st.integers(0, 255)), max_size=8))
def test_fuzzed_scml_zips_give_only_one_line_errors(tmp_path, deflated, cuts, flips):
    seed = tmp_path / f"seed{int(deflated)}.scml"
    if not seed.exists():
        archive = Archive()
        archive.write(seed, before_one(archive, pld=True, hsh=True, ptm=False),
                      zipfile.ZIP_DEFLATED if deflated else zipfile.ZIP_STORED)
    source = tmp_path / "fuzz.scml"
    source.write_bytes(mutated(seed.read_bytes(), cuts, flips))
    # 15 CPU seconds: a hang bound, far above what one import takes.
    assert_only_one_line_errors(lambda: import_pixelplus_zip(source, tmp_path / "fuzz.glb"), 64 << 20, 15)


# ---------------------------------------------------------------- batch discovery

def test_batch_finds_scml_zips_beside_other_legacy_files_and_skips_other_scml_files(tmp_path):
    archive = Archive()
    archive.write(tmp_path / "tablet.scml", before_one(archive, hsh=False, ptm=False))
    (tmp_path / "tablet.zun").write_bytes((tmp_path / "tablet.scml").read_bytes()[:0] + b"CUN01")  # found by suffix
    (tmp_path / "info.scml").write_text("{}")  # pixel+'s multi-file description: not a zip, not an item
    items = {item.source: item.output for item in find_items(tmp_path)}
    assert items["tablet.scml"] == "tablet_scml.glb" and items["tablet.zun"] == "tablet_zun.glb"
    assert "info.scml" not in items
