"""Write the docs' evidence pages from the committed benchmark results (docs/evidence/results.json).

``docs/choosing-a-method.md`` and ``docs/performance.md`` are generated, never
edited by hand: run ``scml bench -o docs/evidence`` and then
``python tools/evidence_pages.py`` (``make evidence`` does both);
``--charts`` redraws the charts from the committed results alone, and
``--bench-charts`` only those of the benchmarks whose JSON the ``make bench-*``
and ``evidence-encode`` targets leave in ``docs/evidence/`` (encode, viewer,
pyramid).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EVIDENCE = ROOT / "docs" / "evidence"
PAGES = {"choosing": ROOT / "docs" / "choosing-a-method.md", "performance": ROOT / "docs" / "performance.md"}


def figure(stem: str, alt: str) -> str:
    """A chart as the page shows it: the PNG drawn for the text column, linking to the full-size SVG."""
    return f"[![{alt}](evidence/{stem}.png)](evidence/{stem}.svg)"


SCENE_KEYS = {"synthetic-relief": "relief", "synthrti-Single-Object1": "S1", "synthrti-Single-Object2": "S2",
              "synthrti-Single-Object3": "S3", "synthrti-Multi-Object1": "M1", "synthrti-Multi-Object2": "M2"}


def scene_key(scene: str) -> str:
    """A column heading short enough for a table of every scene: S1-S3 and M1-M2 are SynthRTI's Single and Multi objects."""
    return SCENE_KEYS.get(scene, scene.split("-leave")[0].replace("realrti-", ""))


def method_by_scene(rows: list, value, digits: int = 2) -> list:
    """A markdown table: one row per method, one column per scene, ``value(row)`` in each cell."""
    scenes = sorted({r["scene"] for r in rows})
    methods = sorted({r["method"] for r in rows})
    lines = ["| method | " + " | ".join(scene_key(s) for s in scenes) + " |", "|---|" + "---|" * len(scenes)]
    for method in methods:
        cells = []
        for scene in scenes:
            row = next((r for r in rows if r["scene"] == scene and r["method"] == method), None)
            number = value(row) if row else None
            cells.append("-" if number is None else f"{number:.{digits}f}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def scene_legend(rows: list) -> str:
    return "Scenes: " + "; ".join(f"**{scene_key(s)}** {s}" for s in sorted({r["scene"] for r in rows})) + "."


def _pareto(rows, cost):
    front = []
    for r in rows:
        if not any(o[cost] <= r[cost] and o["psnr"] >= r["psnr"] and (o[cost], o["psnr"]) != (r[cost], r["psnr"]) for o in rows):
            front.append(r["method"])
    return front


def choosing(results: dict) -> str:
    rows = results["methods"]
    scenes = sorted({r["scene"] for r in rows})
    lines = ["# Choosing a method", "",
             f"Generated from `docs/evidence/results.json` ({'quick' if results['quick'] else 'full'} run of `scml bench`, "
             f"{results['date']}, {results['machine']['platform']}); do not edit by hand.", "",
             "Every method on the same axes: held-out PSNR (display values, lights not used for fitting) against encode time "
             "and against file size. Circles on the red line are the Pareto front: no other method is both better and cheaper.", "",
             "Each chart links to its full-size SVG.", "",
             figure("psnr-vs-time", "Held-out PSNR against encode time, one panel per scene"), "",
             figure("psnr-vs-size", "Held-out PSNR against bytes per pixel, one panel per scene"), "",
             figure("normal-error", "Mean normal error per method and scene"), ""]
    for scene in scenes:
        subset = [r for r in rows if r["scene"] == scene]
        lines += [f"## {scene}", "", "| method | held-out PSNR dB | SSIM | normal error ° | fit s | bytes/px (8-bit PNG) |",
                  "|---|---|---|---|---|---|"]
        for r in sorted(subset, key=lambda r: -r["psnr"]):
            normal = f"{r['normal_error_degrees']:.2f}" if "normal_error_degrees" in r else "-"
            lines.append(f"| {r['method']} | {r['psnr']:.2f} | {r['ssim']:.3f} | {normal} | {r['fit_seconds']:.2f} | "
                         f"{r.get('bytes_per_pixel_png8', float('nan')):.1f} |")
        lines += ["", f"Pareto front by size: {', '.join(_pareto([r for r in subset if 'bytes_per_pixel_png8' in r], 'bytes_per_pixel_png8'))}; "
                  f"by encode time: {', '.join(_pareto(subset, 'encode_seconds'))}.", ""]
    lines += ["## Where methods fail", "",
              "One synthetic relief, one perturbation at a time; every run's output was finite, and the rows below list the "
              "refusals and warnings the fitters raised. Layouts: dome (49 lights), quadrant (lights from one quarter of the "
              "hemisphere), high-elevation (lights at 50° and above); cast shadows off or on.", "",
              figure("failure-modes", "Held-out PSNR of each method as one perturbation grows, one panel per study"), "",
              figure("failure-modes-normals", "Normal error of each method as one perturbation grows"), "",
              "| study | value | method | held-out PSNR dB | normal error ° | note |", "|---|---|---|---|---|---|"]
    for r in results["failure_modes"]:
        if "refused" in r:
            lines.append(f"| {r['study']} | {r['value']} | {r['method']} | - | - | refused: {r['refused']} |")
        else:
            note = f"{r['warnings']} warning(s)" if r["warnings"] else ""
            lines.append(f"| {r['study']} | {r['value']} | {r['method']} | {r['psnr']:.2f} | {r['normal_error_degrees']:.2f} | {note} |")
    real = EVIDENCE / "realrti.json"
    if real.exists():
        lines += real_captures(json.loads(real.read_text()))
    lines += falloff_section()
    lines += ["", "## The parsimony rule behind `--models auto`", "",
              "`auto` scores photometric stereo, HSH orders 1-3, PTM, a 27-component bilinear PCA and PCA-RBF by exact "
              "leave-one-light-out prediction on a sample of 4 000 pixels, as a viewer shows it (8-bit sRGB): each "
              "light is predicted by the model fitted to all the others (in closed form for the least-squares models; "
              "for bilinear PCA and PCA-RBF, the score of their shared basis smoothing, so both score the same and "
              "bilinear, listed first, is the one kept: it decodes with four grid weights per frame instead of a kernel "
              "over every light, and scored higher held out on nine of the ten RealRTI items). Leaving out every light "
              "once spreads the validation "
              "lights exactly as the acquisition's. It keeps the smallest candidate whose score is within 0.2 dB of the "
              "best (size: the values each pixel stores, PS 6, HSH1 12, PTM 18, HSH2 27, bilinear 27, RBF 27, HSH3 48). "
              "`--budget BYTES_PER_PIXEL` leaves out the candidates larger than that, for example `--budget 18` for "
              "files no larger than a PTM's. The RealRTI table above shows what the rule chose and how close that is "
              "to the best held-out model of no larger size (tests in `reference/tests/test_auto.py`, "
              "`reference/tests/test_smoothing.py` and `reference/tests/test_bilinear_fit.py`).", ""]
    return "\n".join(lines)


def falloff_section() -> list[str]:
    """Photometric stereo on real captures: the tilt of the normals with and without ``--light-falloff plane``,
    from ``docs/evidence/ps_tilt.json`` when present."""
    path = EVIDENCE / "ps_tilt.json"
    if not path.exists():
        return []
    study = json.loads(path.read_text())
    lines = ["## Photometric stereo on real captures: light falloff", "",
             "On real captures the lights are near the object, so each photo is brighter on the side facing its light, "
             "and photometric stereo reads that gradient as a surface leaning toward the light's side.  "
             "`scml encode --light-falloff plane` estimates, per light, a plane in log brightness across the image "
             "(after removing each pixel's mean over the lights, the albedo) and divides it out before the "
             "photometric-stereo fit; the fit step records the slopes (`parameters.lightFalloff`).  The plane cannot "
             "tell falloff from shape, so it also flattens a curved object: the default is `none`.  A pyramid encode "
             "(`--pyramid`) estimates the planes from its pre-pass's reduced-size stack (the planes are in image "
             "coordinates from −1 to 1, so the reduced image gives the full one's) and divides them out of every band "
             "before robust photometric stereo (`ps`); `ps-ls` with the correction is refused there in one line, since "
             "its least-squares fold runs inside the shared pass over the band.", "",
             f"Generated from `docs/evidence/ps_tilt.json` (`bench/ps_tilt.py`).  Tilt: the angle from +Z of the mean "
             "robust-PS normal over the whole image (inside the mask) and its left, centre and right thirds; a flat "
             "panel facing the camera has the same tilt in every third.  r: correlation of each light's estimated "
             "slope with its x (y) direction component (near lights give r near +1).  HSH2 PSNR: fit PSNR against "
             "the photos of an order-2 HSH fitted to the photos as captured and to the corrected photos.", "",
             "| capture | tilt whole / left / centre / right ° (none) | same with `plane` | r x | r y "
             "| HSH2 PSNR dB none → plane |", "|---|---|---|---|---|---|"]
    for item in study["items"]:
        def tilts(when, item=item):
            part = item[when]["robust"]
            return " / ".join(f"{part[third]['tilt']:.1f}" if part[third] else "-"
                              for third in ("whole", "left", "centre", "right"))
        lines.append(f"| {item['item']} | {tilts('before')} | {tilts('after')} | {item['falloff']['correlationX']:+.2f} "
                     f"| {item['falloff']['correlationY']:+.2f} | {item['hshFitPsnr']['none']:.2f} → "
                     f"{item['hshFitPsnr']['plane']:.2f} |")
    synth = study.get("synthrti")
    if synth:
        lines += ["", "SynthRTI (distant lights, curved objects), mean normal error ° of robust PS on Dome/: "
                  + "; ".join(f"{scene} {row['none']:.3f} → {row['plane']:.3f} with `plane`" for scene, row in synth.items())
                  + ".  With distant lights there is no falloff to remove and the plane takes shape instead: keep "
                  "`none` for such captures."]
    lines += ["", "Reading the table: the RealRTI items and the lion are mostly flat panels and reliefs, where the "
              "correction evens the thirds out when the slopes follow the lights (r near +1); the psm sets are balls "
              "and statues, whose mean normal moves away from +Z with it (the plane has taken shape)."]
    lower = sum(item["hshFitPsnr"]["plane"] < item["hshFitPsnr"]["none"] for item in study["items"])
    lines += ["", "RTI fits (PTM, HSH, PCA-RBF) are not corrected: they reproduce the photos as captured, falloff "
              f"included, and fitting them to corrected photos lowered their PSNR against the photos on {lower} of "
              f"{len(study['items'])} captures (last column)."]
    return lines + [""]


def real_captures(real: dict) -> list:
    """The RealRTI section: held-out PSNR per item and setting beside Relight's figures, and the chart."""
    settings = list(dict.fromkeys(r["setting"] for entry in real["items"].values() for r in entry["rows"]))
    lines = ["## Real captures (RealRTI)", "",
             f"Generated from `docs/evidence/realrti.json` (`bench/realrti.py`, {real['date']}, "
             f"{real['machine']['platform']}). {real['split']}; the held-out photographs and the relit file are compared "
             "as 8-bit sRGB. Relight's columns are the figures measured for issue 21 (Relight CLI built from source, "
             "`-I srgb`, relit by Relight); size in the chart is coefficient bytes per pixel at 8-bit planes.", "",
             "`rbf18` and `rbf27` are PCA-RBF as `scml encode --models rbf` fits it: the basis stored at the kernel "
             "centres is resampled from ridge-fitted hemispherical harmonics of each principal component, whose "
             "order (8 or 10: a lower truncation order fits a dome's elevation rings but not the directions between "
             "them), ridge weight and fitting space (sRGB or linear values) leave-one-light-out cross-validation "
             "picks per scene, the measured components competing (every candidate is ranked in closed form from the "
             "lights' second moments over 50 000 sampled pixels, and the best three of each kind and fitting space "
             "are scored as a viewer shows them, on 4 000 pixels); `rbf27-raw` stores the components as "
             "measured at the lights, fitted on linear values (the earlier fit). The fit step of the file records "
             "the choice (`basisSmoothing`, `basisResampling`). `bln27` is the bilinear model as `scml encode --models "
             "bilinear` fits it: rbf27's principal components and basis smoothing, the smooth functions sampled at "
             "the 32 × 32 nodes of the octahedral grid (SCML-BLN-1) instead of resampled for a Gaussian blend of the "
             "capture lights, so relighting between the lights follows the smooth fit; its coefficients per pixel "
             "are rbf27's, its file is larger by the grid basis ((27 + 1) · 32² · 3 numbers in the JSON, about 1 MB, "
             "which is 3-5 bytes per pixel at these 0.1-0.3 megapixel items and 0.1 at 8 megapixels). "
             "The last column is rbf27's in-process fit time over the "
             "time to decode the item's photos once, both wall times on the shared 2-core machine, so noisy.", "",
             figure("realrti", "Held-out PSNR against bytes per pixel on each RealRTI item, Relight hollow"), "",
             "| item | Relight PTM | Relight HSH | Relight RBF27 | " + " | ".join(settings) + " | auto "
             "| fit ÷ floor |",
             "|---|---|---|---|" + "---|" * len(settings) + "---|---|"]
    for item, entry in real["items"].items():
        rows = {r["setting"]: r for r in entry["rows"]}
        relight = real["relight_reference"].get(item, {})
        lines.append(f"| {item} | " + " | ".join(f"{relight[k]:.2f}" if k in relight else "-" for k in ("ptm", "hsh", "rbf27"))
                     + " | " + " | ".join(f"{rows[s]['psnr']:.2f}" if s in rows else "-" for s in settings)
                     + f" | {rows['auto']['chosen'] if 'auto' in rows else '-'} | "
                     + (f"{rows['rbf27']['fit_over_decode_floor']:.1f}" if "rbf27" in rows else "-") + " |")
    lines += ["", "Our best setting no larger than Relight's best model (in coefficients per pixel, bytes at 8-bit planes) "
              "against that model (margin, dB), and `auto` against the best held-out setting no larger than its "
              "choice (gap, dB):", "",
              "| item | Relight | dB | ours, size | dB | margin | auto gap |",
              "|---|---|---|---|---|---|---|"]
    for item, entry in real["items"].items():
        summary = entry["summary"]
        relight, ours = summary.get("relight_best"), summary.get("ours_best_no_larger")
        if not relight or not ours:
            continue
        size = next(r["coefficients_per_pixel"] for r in entry["rows"] if r["setting"] == ours["setting"])
        gap = summary.get("auto_vs_best_no_larger", {}).get("gap_db")
        lines.append(f"| {item} | {relight['model']} | {relight['psnr']:.2f} | {ours['setting']}, {size} | "
                     f"{ours['psnr']:.2f} | {ours['margin_db']:+.2f} | " + ("-" if gap is None else f"{gap:+.2f}") + " |")
    return lines + [""]


def performance(results: dict) -> str:
    rows = results["methods"]

    def ratio(numerator, denominator):
        return lambda r: r[numerator] / r[denominator] if r.get(denominator) else None

    def option_median(key):
        def value(method):
            values = [key(r) for r in rows if r["method"] == method and key(r) is not None]
            return f"{sorted(values)[len(values) // 2]:.2f}" if values else "-"
        return value

    lines = ["# Performance", "", f"Generated from `docs/evidence/results.json` ({results['date']}); do not edit by hand.", "",
             "Ratios to the physical floors measured in the same run: fitting against the time to merely decode the input "
             "images, relighting against one pass over the model's coefficient bytes. Every number of every run is in "
             "[results.json](evidence/results.json).", "",
             figure("speed-vs-floor", "Fit time over the decode floor and relight time over the coefficient-pass floor, "
                                      "per method, one colour per scene"), "",
             scene_legend(rows), "",
             "## Fitting: time over the decode floor", ""]
    lines += method_by_scene(rows, ratio("fit_seconds", "decode_seconds"))
    lines += ["", "## Relighting: time over one pass of the coefficients", ""]
    lines += method_by_scene(rows, ratio("relight_seconds_per_mp", "relight_floor_seconds_per_mp"), 1)
    lines += ["", "## Fitting: peak memory (MiB)", ""]
    lines += method_by_scene(rows, lambda r: r.get("fit_peak_bytes", 0) / 2**20, 1)
    lines += ["", "## Plane options: size against accuracy", "",
              "The same fitted model written with 8-bit PNG, 16-bit PNG and JPEG (quality 90) planes, decoded again from "
              "the file and scored on the held-out lights: the loss against the fitted model in dB and the file size in bytes "
              "per pixel, each the median over the scenes.", "",
              "| method | 8-bit PNG loss dB | 8-bit PNG B/px | 16-bit PNG loss dB | 16-bit PNG B/px | JPEG 90 loss dB | JPEG 90 B/px |",
              "|---|---|---|---|---|---|---|"]
    for method in sorted({r["method"] for r in rows}):
        cells = []
        for label in ("png8", "png16", "jpeg90"):
            def loss(r, label=label):
                value = r.get(f"psnr_from_{label}_file")
                return None if value is None else r["psnr"] - value
            cells += [option_median(loss)(method), option_median(lambda r, label=label: r.get(f"bytes_per_pixel_{label}"))(method)]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += fit_speed_section(results)
    lines += encode_section()
    lines += relight_section()
    lines += viewer_section()
    lines += pyramid_section()
    lines += batch_section()
    lines += ["", "Legacy import speed "
              "(`bench/import_speed.py`) and validator speed against the Khronos glTF-Validator (`bench/validate_speed.py`) "
              "are produced by those scripts.", ""]
    return "\n".join(lines)


def fit_speed_section(results: dict) -> list[str]:
    """Fits of the 8-megapixel stack against the decode floor, from ``docs/evidence/fit_speed.json`` when present."""
    path = EVIDENCE / "fit_speed.json"
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    stack = bench["stack"]
    lines = ["", "## Large-stack fits", "",
             f"`bench/fit_speed.py` ({bench['date']}, {stack['width']}×{stack['height']} × {stack['lights']} JPEG, "
             f"{bench['machine']['cpus']} cores shared with other work"
             + (f", load average at the end {', '.join(f'{v:.1f}' for v in bench['machine']['load_average_at_end'])}"
                if bench["machine"].get("load_average_at_end") else "")
             + "): each fit called on the photos in a fresh "
             "process (robust photometric stereo includes importing numba and loading its compiled kernel), best of "
             f"{len(bench['results'][0]['all_seconds'])} runs, against the floor of a fresh process that only decodes "
             "the photos, measured in the same run.", "",
             "| job | seconds | × decode floor | every run s | CPU s | CPU × floor | peak MiB |",
             "|---|---|---|---|---|---|---|"]
    for row in bench["results"]:
        runs = ", ".join(f"{r:.2f}" for r in row["all_seconds"])
        cpu = (f"{row['cpu_seconds']:.1f} | {row['cpu_ratio_to_decode']:.2f}" if "cpu_seconds" in row else "- | -")
        lines.append(f"| {row['job']} | {row['seconds']:.2f} | {row['ratio_to_decode']:.2f} | {runs} | {cpu} | "
                     f"{row['peak_rss_bytes'] / 2**20:.0f} |")
    lines += ["", "Robust photometric stereo runs per pixel (least squares, L1 reweighting, then refinement on the "
              "samples consistent with the Lambertian prediction), compiled with numba, in float32 with a per-light "
              "table of the light components' products, so that each step over a pixel's samples is a few "
              "vectorised multiply-adds; a step whose samples repeat ends its stage without a solve.  Each pixel's "
              "luminance is summed while its texels are gathered, pixel by pixel, and the least-squares start "
              "solves with the usable flags as its weights.  Where the kernel's time went before that (one thread, "
              "60 rows of this stack, variants timed alternately in one process, `bench/ps_profile.py` for the "
              "stage counts): gathering the texels 31 %, the luminance 16 %, the albedo 7 %, the estimator 46 %; "
              "every pixel ended its L1 stage after one step and 99 % settled each consistency window after one "
              "solve, so the number of iterations was not the lever (on SynthRTI it is: 2.1 and 4.7 L1 steps on "
              "average on Single/Object2 and Multi/Object1).  The gather change took 14.6 % off the kernel's CPU "
              "time; tried and dropped: weighing and summing in one sweep (14 % slower: the fused loop did not "
              "vectorise as well), gathering light by light into light-major arrays (slower), skipping the L1 stage "
              "when the least-squares start already has every usable sample consistent (10 % slower here: shadowed "
              "samples keep almost every pixel from qualifying), no L1 stage at all (12 % faster, but "
              "Multi/Object1's normal error rose from 6.00° to 7.70°) and one solve in the first window (8 % "
              "faster, Single/Object2 6.39° → 7.12°).  The kernel's compiled code is loaded from numba's cache "
              "(0.4-1.5 s per process) on a thread while the photos are decoded, since the fit cannot start before "
              "the last one is: on the otherwise idle machine, best of three in the same run, 11.16 → 9.98 s "
              "(3.18 → 2.84× a 3.51 s floor).  Since then the kernel skips the gain look-ups when no light falloff is "
              "corrected (normals and albedo bit-identical to unit gains; kernel CPU −11 %), and the robust-PS stack "
              "lives in an in-memory file when it takes at most a quarter of the available memory (writing it into "
              "ext4's /tmp had cost 1.82 ms per MB against 0.39 in memory).  Rows marked "
              "(before) ran the package as it was before these changes (commit eedda0f), right before "
              "the current run of the same job.  The ps-robust "
              f"rows of the per-scene tables above are from the `scml bench` run of {results['date']} (small "
              "scenes, where robust PS takes 3-6 times the decode floor; the run of 2026-12-13, before the compiled "
              "kernel, had 36-236 times)."]
    return lines


def encode_section() -> list[str]:
    """Rows of the whole ``scml encode`` against the decode floor, from ``docs/evidence/encode_speed.json`` when present."""
    path = EVIDENCE / "encode_speed.json"
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    stack = bench["stack"]
    size = (f"{stack['width']}×{stack['height']} × {stack['lights']} JPEG" if "width" in stack
            else f"{stack['lights']} photos")
    load = ", ".join(f"{v:.1f}" for v in bench["machine"].get("load_average_at_end", []))
    lines = ["", "## Encode end to end", "",
             f"`bench/encode_speed.py` ({bench['date']}, {size}, {bench['machine']['cpus']} cores shared with other "
             f"work, load average at the end {load}): the whole `scml encode` command as a fresh process, best of "
             f"{len(bench['results'][0]['all_seconds'])} rounds, against the floor of a fresh process that only decodes "
             "the photos, measured in the same rounds.  Default maps (normal, albedo, ambient) unless the job says otherwise.  "
             "Rows marked (before) ran the package as it was before this session's changes, in the same rounds; "
             "\"decode on 2 cores\" splits the photos between two decoding processes, the floor for a command that "
             "could keep both cores busy from start to end.  Every encode job first runs once untimed (\"warm-up s\"): on "
             "a fresh machine numba compiles the kernels in that run, which a user's first encode pays once.", "",
             *([figure("encode-speed", "scml encode time over the decode floor per model, before and after"), ""]
               if (EVIDENCE / "encode-speed.png").exists() else []),
             "| job | seconds | × decode floor | × 2-core floor | ratio in each round | load in each round | CPU s | CPU × floor | peak MiB | file MiB | warm-up s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += _encode_rows(bench)
    lines += ["", "The floor is one core's work: the encoder decodes in a child process and fits, scores and writes in "
              "its own, so on two cores it can come close to the floor only if its own work overlaps the decoding and "
              "keeps both cores busy afterwards.  So a model's planes start compressing on every core as soon as its "
              "coefficients exist, while the fit PSNR is scored and the normals are derived (a band of rows at a time, "
              "on every core too); all its planes were quantised in one pass over the coefficients rather than two "
              "per plane (now, with term-major coefficients, each plane in one pass of its own, see below); and the "
              "ambient map's one-term fold was a matrix-vector product (BLAS sgemv, a quarter of a one-row sgemm's "
              "time; it now joins the compiled fold).  The files are the same bytes except the ambient map, whose float32 sums "
              "round differently in the last bit: 40 of 24 million texels of the benchmark stack's map move by one "
              "level.  For PTM and HSH encodes the decoder starts before the fitters are imported "
              "(`scml.cli.EARLY_DECODING`), so the second core decodes during the imports: in interleaved A/B runs "
              "on the idle machine (fresh processes, 8 MP x 60) ptm took 7.64 s with it against 7.97 s without "
              "(medians of 4 rounds, faster in every round) and hsh2 12.65 against 13.85 s (3 rounds, faster in every "
              "round; the machine drifted from round to round).  Photometric-stereo encodes did not start early "
              "at first, since hsh2,ps gained nothing from it (medians 21.9 against 17.3 s in one series of 3 rounds, "
              "15.5 against 15.5 s in another of 4); once the pass folded on the decoder's idle core (below) it did gain, "
              "and they start early too.  At load 7-8 an earlier A/B "
              "had shown no gain, since the second core was never free during the imports.", "",
              "The CPU seconds go, per phase (`bench/encode_profile.py`, timers around the pipeline's phases, CPU "
              "seconds of the encoder's process, the decoding child apart; on this stack at load 3, before this "
              "session's changes): `--models ptm` imports 2.4, shared pass 6.7 (folds 5.1) beside 4.7 of decoding, "
              "fit PSNR 3.8, normals 0.9, writing 8.7 (PNG compression 6.6, quantisation 1.4); `--models hsh2` at "
              "load 5.6: imports 1.4, pass 9.0 (folds 7.7) beside 5.5 of decoding, fit PSNR 5.1, normals 2.4, writing "
              "12.1 (PNG 9.6, quantisation 2.1).  Three of these are cut:", "",
              "- **The fit PSNR is scored on every k-th row** (from row 0) of its 16 lights, k the smallest number "
              "prime to 6 that keeps at most 2²² texel values per light (about 1.4 megapixels of RGB; smaller photos "
              "keep every row, so small stacks score as before), and the encode's spool keeps only those rows unless "
              "photometric stereo needs the whole photos.  k is prime to 6 so that the sample meets every phase of "
              "the rows' periodic structure (JPEG's 8-row blocks, 2-row Bayer patterns, integer upscaling): on RealRTI "
              "item1 upscaled 6× every 12th row scored 0.07-0.18 dB above the full PSNR, every 13th 0.01-0.03 dB.  "
              "Measured by `bench/psnr_sample.py` against the full definition on the same spool (table below), the "
              "sampled score is within 0.01 dB at an eighth to a tenth of the CPU time.",
              "- **Model planes were deflated at libdeflate level 2** instead of 6 (since replaced, see below), with the same Up row filter "
              "(`scml.gltf.encode.PNG_OPTIONS`): 7.0-7.3 % more plane bytes for 2.2-2.5× less deflate CPU "
              "(`bench/png_sweep.py`, table below).  Level 1 would save another fifth of level 6's time for another "
              "3 % of bytes; level 3 costs 20-36 % more deflate time than level 2 for 2.5 % fewer bytes.  Paeth "
              "compresses 1-3 % better than Up at the same level, but its filter, compiled, took 0.32-0.39 CPU s per "
              "8-megapixel plane against Up's 0.01 s, about level 2's whole deflate time per plane (0.42 s); a fixed "
              "Up filter stays.  Maps (normal, "
              "ambient, albedo, depth) keep level 6: legacy imports derive the same maps and stay byte-for-byte.",
              "- **scipy.special** (the RBF smoothing's Legendre functions) is imported only by RBF fits: PTM and HSH "
              "encodes no longer load it at start-up (`reference/tests/test_startup_imports.py`).", "",
              "Measured with `bench/encode_speed.py` on this stack on 2026-12-17 (02:31-02:54 UTC) while other jobs "
              "kept the load average at 6-15, so the wall seconds are stretched and the CPU seconds the steadier "
              "figure; \"before\" is the package before these changes, run in the same rounds.  ptm and hsh2 best of "
              "two rounds, floor 20.83 s wall and 4.50 CPU s: ptm 60.77 → 41.15 s (2.92 → 1.98× the floor), CPU "
              "22.73 → 14.69 s; hsh2 64.25 → 41.53 s (3.08 → 1.99×), CPU 23.55 → 17.92 s; files 28.2 → 30.0 MB and "
              "40.4 → 43.1 MB; peaks unchanged (1.27 and 1.63 GiB).  rbf and hsh2,ps one round, floor 19.10 s: rbf "
              "89.16 → 109.14 s, CPU 37.91 → 38.92 s (no change beyond the noise: its CPU goes to the sampling pass, "
              "the PCA and the normals); hsh2,ps 225.27 → 90.69 s, CPU 91.98 → 38.55 s (the earlier 41-48 CPU s of "
              "this job suggest the \"before\" run was inflated by the load).  The per-phase CPU of a ptm encode "
              "after the changes (`bench/encode_profile.py`, load 6): imports 1.5, pass 4.7 (folds 4.0) beside 3.9 "
              "of decoding, fit PSNR 0.7 (3.8 before), normals 0.8, writing 3.5 (8.7 before; PNG 2.1, quantisation "
              "0.9), 11.3 in all against 22.7; the recorded fit PSNR 26.073 → 26.071 dB.  Under that load the "
              "floor stretched more than the encode, which uses both cores, so those ratios flatter it: re-measured on "
              "the otherwise idle machine (load 1.4-1.7, floor 3.67 s) ptm took 2.36× the floor, hsh2 2.83×, rbf 5.27× "
              "and hsh2,ps 7.12×.  The next session's changes (planes compressed beside the fit PSNR and normals, one "
              "quantisation pass, the in-memory spool written on its own thread, the GIL-free threaded PCA-RBF fold, "
              "PCA-RBF's full-size decoder started beside its sampling pass, compiled normals, the early decoder for "
              "PTM and HSH) brought (idle machine, load 1.1-2.5, best of two, floor 3.77 s): "
              "ptm 2.09×, hsh2 2.43×, rbf 4.01× (3.67× in a best-of-three run at load 0.9-2.2 that timed the "
              "package before them at 4.52× in the same rounds) and hsh2,ps 3.69×.  The first five changes listed below "
              "gave (2026-12-17 08:55-09:06 UTC, load 1.3-2.8, best of two, the "
              "\"before\" rows the package before them in the same rounds): ptm 2.24 → 2.10×, hsh2 2.78 → 2.30×, "
              "rbf 4.62 → 4.53×, bilinear 5.43 → 4.45×, hsh2,ps 4.24 → 4.35× (CPU s 17.1 → 15.9, 20.8 → 16.8, "
              "34.8 → 34.5, 41.2 → 33.5, 33.0 → 32.3).  The machine was slower that day than the day before (the "
              "same decode floor took 4.2-6.6 s against 3.8 s, and varied by half between rounds), and the ratios "
              "of the same code were higher.  The table at the top of this section (2026-12-17 14:23-14:29 UTC, load 2.1-2.5, best of two after an "
              "untimed warm-up run of every job, floor 2.28 s; two decoding processes took 0.91-0.96 of one's time) "
              "times the package before the term-major fold, the Paeth and Huffman planes and the HSH normals along "
              "the planes (below) as \"before\", in the same rounds: ptm 1.81 → 1.72× (CPU 7.3 → 6.6 s), hsh2 "
              "2.25 → 1.99× (1.985 and 1.992 in its two rounds; CPU 9.4 → 7.8 s), rbf 3.78 → 3.91× (the rounds "
              "spread 3.8-4.2 either way), bilinear 4.41 → 4.07×, hsh2,ps 4.42 → 4.01× (3.82 in its other round; "
              "CPU 18.5 → 16.6 s); with JPEG planes and no maps ptm 1.95 → 1.92×, hsh2 2.30 → 2.21×, rbf 3.84 → "
              "3.70×.  Files: hsh2 41.6 → 40.5 MB, rbf 71.1 → 64.5 MB, bilinear 72.1 → 65.5 MB, ptm 28.9 → 28.5 MB; "
              "peaks hsh2 1678 → 1563 MiB, hsh2,ps 1774 → 1569 MiB.  A run of four jobs just before (14:18-14:22, "
              "floor 2.48 s, but two decoding processes as slow as one) gave ptm 2.04 → 1.86×, hsh2 2.46 → 1.96× "
              "(1.99 and 1.96), hsh2,ps 4.32 → 3.95×, rbf 4.18 → 4.14×; one at 13:55-14:05 (floor 3.16 s, before "
              "the HSH normals along the planes) hsh2 2.74 → 2.01× (2.012 and 2.013), hsh2,ps 5.02 → 4.28×, ptm "
              "1.92 → 2.00×.  The run before it (11:43-11:53 UTC, load 2.0-2.6, floor 3.36 s) timed "
              "the package before the idle-core folding, early decoding for photometric stereo and the vectorised "
              "fold as \"before\": ptm 2.26 → 1.68× (1.98× in its other round), hsh2 2.28 → 2.22×, rbf 3.87 → "
              "4.10×, bilinear 4.71 → 4.57×, hsh2,ps 5.01 → 4.88×, every file the same size.  An earlier run that day (10:55-11:06, load 1.9-2.9), before the vectorised "
              "fold, gave ptm 2.40 → 2.14×, hsh2 2.78 → 2.32×, rbf 4.42 → 4.47×, bilinear 5.04 → 4.85×, "
              "hsh2,ps 5.26 → 5.18×.  On that VM two decoding "
              "processes took 0.91-0.94 of one's wall time (5.5 against 3.5 CPU s), and a pure-Python loop took 1.9 s "
              "alone at 10:48 (2.3 and 3.7 s two at once) and 3.5 s alone at 11:07 (3.6 s two at once): the host's share of the cores, "
              "not the code, set much of the spread between runs.  In the last two runs the targets of ptm (2×) and hsh2 (2×) held "
              "in every round, hsh2's by 0.4-2 %; rbf (3×) and hsh2,ps (3.5×) are still far from theirs.  PCA-RBF and bilinear encodes decode the photos twice: once at a quarter of their "
              "size for the sample that chooses the basis, which must exist before the shared pass can project onto "
              "it, and once in full in that pass.", "",
              "Later changes, each measured on this stack (8 MP x 60) against the code before it:", "",
              "- **A compiled fold** (`scml.fit._fold_kernel`): a short tile of every photo of a block is converted "
              "once, multiplied by every fold's weights four photos at a time and added to each fold's pixel-major "
              "coefficients, with the common term counts unrolled; the arrays reach the compiled loop by address. "
              "On a block of ten photos folded into PTM and the ambient map it took 0.62-0.98 s against 0.92-1.13 s "
              "for the float conversion and OpenBLAS's sgemm and sgemv in the same runs.  OpenBLAS gains on it as "
              "the terms grow (HSH2's 9 terms with the ambient map: 1.19-1.35 s compiled, 0.70-1.12 s through BLAS), "
              "so folds of more than 8 terms, and one-term folds beside them, stay with BLAS "
              "(`scml.fit._streaming.COMPILED_FOLD_TERMS`); each fit's coefficients depend only on its own term "
              "count.  The compiled sums are float32 in photo order with fused multiply-adds, so PTM coefficients "
              "can differ from BLAS's in the last bit (the 8 MP stack's fit PSNR is the same to five decimals).  "
              "An earlier attempt with two other loop orders had been 2.9 and 4.5 times slower than the sgemm.",
              "- **Planes are deflated with zlib-ng's run-length strategy** instead of libdeflate level 2 "
              "(`scml.gltf.encode.PNG_OPTIONS`; `bench/png_sweep.py` now measures it, table below): 3.9-4.0 % fewer "
              "plane bytes than level 2 (2.8-3.2 % more than level 6), and on the hsh2 planes 22-43 % less deflate "
              "CPU than level 2 in three runs; on the ptm planes from 29 % more to 33 % less (the runs' spread).",
              "- **Normals of PTM and HSH models are compiled per-pixel loops** on images of 4 MP or more, or when "
              "numba is loaded anyway (every encode; small legacy imports stay in numpy, which would spend 1.3 s "
              "loading numba): PTM 0.70 against 2.93 CPU s, the same floats as numpy's (numpy's arithmetic in its "
              "order); HSH 0.9 against 2.0 CPU s, float32 sums in term order, so 68 of the stack's 8 million normals "
              "round to another 8-bit texel than through numpy's matrix products (the numpy path now sums in the same "
              "order, so both paths give the same floats).",
              "- **PCA normals relight a chunk direction by direction**, so the compiled projection runs along pixels: "
              "PCA-RBF normals 3.2-4.0 s wall, 6.2-7.7 CPU s, against 4.8-5.1 s, 9.5-10.0 CPU s; BLAS sums the "
              "relighting product in another order, and 1 of the 8 million normals moves by one texel.",
              "- **The decoding process decodes 8-bit JPEGs straight into its shared-memory slot**: Pillow's packer "
              "writes the texels there, where `np.asarray` had packed them into a new bytes object then copied into "
              "the slot; 80 against 133 ms of CPU per photo (65 ms of it the decode).  The floor decodes the same way, "
              "so it dropped too.",
              "- **Start-up**: PCA-RBF's sampling loads numba's compiler state and SciPy's Legendre functions on a "
              "thread while its sample decodes (the sampling 5.26 → 3.93 s).  Importing SciPy's BLAS only when a "
              "BLAS fold runs would save a PTM encode 0.4 s, but it then loads after the pass has limited BLAS to "
              "one thread, and threadpoolctl limits only the libraries loaded by then: HSH2's folds ran on two "
              "threads against the decoding process (26.8 against 20.7 CPU s for the job); a test now guards it.",
              "- **The pass folds on the decoder's idle core** (`scml.fit._idle_core`): the decoding process counts "
              "the photos it has decoded in shared memory, and while it has decoded every photo asked of it (its core "
              "idle until the pass asks for the next block) a second thread of the encoder folds part of the block.  "
              "A block's fold is split into 16 runs of whole tiles, so each value's sums are the same bytes whichever "
              "thread folds it; the BLAS folds call sgemm and sgemv through ctypes, since SciPy's wrappers hold the "
              "GIL.  A block of ten 8 MP photos folded in 0.60 s on one thread and 0.32 s on two (idle machine); the "
              "ptm encode took 7.45-7.60 s against 8.31-8.33 s in 3 interleaved rounds, the same file bytes; hsh2 the "
              "same bytes, its gain within the noise.",
              "- **Early decoding for photometric stereo too** (`scml.cli.EARLY_DECODE_MODELS`): with the idle-core "
              "folds, hsh2,ps took 12.30-12.61 s against 12.89-13.04 s (3 interleaved rounds, same bytes).",
              "- **The compiled fold's loops index slices from 0** (`scml.fit._fold_kernel`): indexed at `start + v`, "
              "numba allowed for negative indices and the conversion loop stayed scalar (24 million texels to floats "
              "took 29 ms in tiles, against 3.7 ms through a slice of the tile).  A block of ten 8 MP photos folded into "
              "PTM and the ambient map in 0.30 s against 0.58 s (a one-term fold 0.09 against 0.36 s), the same bytes; "
              "the ptm encode took 6.32-6.91 s against 7.20-7.67 s (3 interleaved rounds, CPU 10.8-11.9 against "
              "13.0-13.8 s, the same file), and its shared pass now waits on the decoder.  HSH2 folds through BLAS "
              "and gained nothing: compiled, its 9 terms unrolled, a block took 0.57-0.67 s against BLAS's 0.48-0.69 s; "
              "both are near the memory floor of pixel-major sums that are read and written once per block "
              "(0.96 GB each way for 10 terms of 8 MP RGB).  The robust PS gather indexed the same way gained nothing "
              "(0.770 against 0.783 s per megapixel band) and was left as it was; PNG maps deflated with the "
              "run-length strategy saved 0.37 CPU s per two maps for 7 % more map bytes, within the noise of whole "
              "encodes, so maps keep level 6.",
              "- **Tried and dropped**: quantising the planes on the thread pool so the fit PSNR starts at once (the "
              "PSNR slowed to 1.1 s, the cores stayed 1.4 busy: numba's loading holds the GIL); the robust PS kernel "
              "split into stage functions (the same floats, 10 % slower, 1.39-1.42 against 1.26-1.28 CPU s per "
              "megapixel band); its solves and weights run across the pixels of a chunk rather than per pixel (within "
              "4e-7, but 1.64 against 1.26 CPU s: the per-pixel sums no longer stay in registers); huge pages for "
              "the coefficient arrays (the first allocation took 0.98 s against 0.28 s with 4 KiB pages, later ones "
              "0.14 s; three sweeps over the array took the same 0.26-0.27 s).",
              "- **Linear folds accumulate term-major** (`scml.fit._fold_kernel`; one row of all values per term, "
              "where a pixel's terms had been side by side).  A tile's sums are then added along contiguous rows in "
              "vector instructions; added to pixel-major coefficients each sum had been a scalar load and store, "
              "0.31 s of the 0.53 s that a block of ten 8 MP photos took to fold into HSH2 and the ambient map "
              "compiled.  Term-major, that block takes 0.21-0.25 s compiled against 0.35-0.65 s through BLAS, so "
              "HSH2's nine terms now take the compiled loop (`COMPILED_FOLD_TERMS` 9; HSH3's 16 stay with BLAS, "
              "0.27-0.32 s against 0.33-0.52 s compiled); PTM with the ambient map 0.16 s against 0.22 s, with "
              "a tile of 384 values instead of 1536.  The coefficients are never rearranged: a model's H×W×C×M "
              "array is a view of the accumulator, and each PTM or HSH plane (term k of R, G and B) is already "
              "contiguous, so each is quantised and compressed by one task of the pool; `quantize_channels` "
              "quantises whole image rows of such a 3-channel plane at once (0.033 s against 0.165 s per 8 MP "
              "plane, the same texels), and HSH normals sum term by term along the pixels (0.26 against 0.56 CPU s "
              "for 8 MP, the same floats).  hsh2 8 MP encodes took 7.21-7.76 s against 7.76-8.80 s (3 interleaved "
              "rounds, CPU 12.3-13.4 against 14.3-16.0 s), the fit PSNR 33.16 dB both.  The compiled sums run in "
              "another order than OpenBLAS's: 23-1536 of each hsh2 plane's 24 million texels move by one level, "
              "offsets and scales in their 7th-8th digit.  ptm files are the same bytes.",
              "- **Planes take the Paeth filter and zlib-ng's Huffman-only strategy** (`scml.gltf.encode.PNG_OPTIONS`). "
              "`bench/png_sweep.py` now sweeps the run-length and Huffman-only strategies after each filter "
              "(`docs/evidence/png_sweep.json`, table below): on all nine files measured Paeth with Huffman codes "
              "wrote 1.6-14 % fewer plane bytes than Up with run lengths, the earlier choice, in 9-35 % less "
              "deflate CPU on the large files.  The compiled Paeth filter now indexes slices from 0 and vectorises: "
              "0.020 s against 0.09-0.12 s per 8 MP RGB plane, the same bytes.  PCA-RBF and bilinear files shrank "
              "most (71.1 → 64.5 MB and 72.1 → 65.5 MB on the benchmark stack).  Maps keep libdeflate level 6: "
              "Paeth with run lengths made the normal maps 7-9 % smaller and 2-3 times faster, but the real "
              "ambient maps 1-3 % larger, and legacy imports derive the same maps.",
              "- **Tried and dropped, this time**: importing SciPy's BLAS only for passes that fold through it "
              "(0.34 s of the imports while the decoder waits for the first fold): numba's first compiled call "
              "imports it anyway, so the time only moved.  Populating the coefficient pages 16 MB per `madvise` call on "
              "a thread, so that numba would load the fold meanwhile.  `MAP_POPULATE` holds the process's memory map "
              "for its whole 0.3-0.4 s and every other thread that maps memory waits, but the chunked population "
              "slowed numba's load just as much (0.78-0.96 s against 0.41 s alone and 0.58-0.60 s beside one "
              "`MAP_POPULATE`).  The decoding process still idles for about 0.55 s at the start of an hsh2 pass: "
              "it has filled its 21 slots before the encoder's imports (0.6-1.1 s), the pages of the coefficients "
              "(0.3-0.4 s) and numba's first load (0.4 s) are done.", "",
              "Deflate levels against zlib-ng's run-length strategy, on the planes of this stack's files (one run on "
              "the idle machine, `bench/png_sweep.py --levels 1,2,6`; one thread, CPU seconds of the deflate):", "",
              "| planes | Up 1 | Up 2 | Up 6 | **Up, run-length (default)** |",
              "|---|---|---|---|---|",
              "| ptm: bytes × Up 6, deflate CPU s | 1.103, 1.05 | 1.070, 1.53 | 1.000, 3.83 | **1.028, 1.98** |",
              "| hsh2: bytes × Up 6, deflate CPU s | 1.104, 2.20 | 1.073, 3.62 | 1.000, 7.02 | **1.032, 2.05** |",
              "", "Two more runs of Up 2 against run-length, CPU s: ptm 1.71 / 1.70 and 2.70 / 1.81; hsh2 3.83 / 2.84 "
              "and 3.64 / 2.63.", "",
              "Row filters against zlib-ng's strategies on the planes of nine files (`bench/png_sweep.py --levels 1,6 "
              "--filters up,paeth`, 2026-12-17; one thread; bytes × Up at libdeflate level 6, then deflate CPU s; "
              "`docs/evidence/png_sweep.json`):", "",
              "| planes | Up, run-length (before) | Up, Huffman | Paeth, run-length | **Paeth, Huffman (default)** |",
              "|---|---|---|---|---|",
              "| benchmark stack ptm, 6 planes, 47.9 MP | 1.028, 1.18 | 1.185, 1.02 | 0.924, 1.14 | **1.011, 1.01** |",
              "| benchmark stack hsh2, 9 planes, 71.9 MP | 1.032, 1.75 | 1.162, 1.68 | 0.932, 1.80 | **1.003, 1.59** |",
              "| RealRTI item1 upscaled 6× hsh2, 69.3 MP | 1.075, 2.46 | 1.124, 1.37 | 0.943, 2.65 | **0.923, 1.59** |",
              "| RealRTI item1 hsh2, ptm (1.9, 1.3 MP) | 1.056, 1.071 | 1.059, 1.074 | 0.995, 0.992 | **0.996, 0.995** |",
              "| RealRTI item4 hsh2, ptm (1.4, 0.9 MP) | 1.060, 1.073 | 1.069, 1.082 | 0.976, 0.981 | **0.980, 0.986** |",
              "| RealRTI item8 hsh2, ptm (1.0, 0.7 MP) | 1.035, 1.059 | 1.038, 1.064 | 0.989, 1.000 | **0.990, 1.002** |",
              "", "(the small files' deflate took 0.02-0.07 s each way; Paeth's filter 0.02 s per 8 MP plane, Up's "
              "0.006 s.)", "",
              "Fit PSNR over every row against the sampled one (`bench/psnr_sample.py`, PTM, HSH order 2 and "
              "least-squares photometric stereo fitted in one pass; CPU seconds of the scoring of the three models; "
              "at load 8-15):", "",
              "| stack | k | ptm full → sampled dB | hsh2 | ps-ls | CPU s full → sampled |",
              "|---|---|---|---|---|---|",
              "| benchmark stack 3264×2448 × 60 | 7 | 26.0733 → 26.0711 | 33.1663 → 33.1629 | 40.6032 → 40.5981 | 13.65 → 1.69 |",
              "| RealRTI item1 upscaled 6×, 2922×2634 × 60 | 7 | 34.2568 → 34.2660 | 37.5000 → 37.5003 | 30.9251 → 30.9339 | 13.41 → 1.27 |",
              "| the same, every 13th row | 13 | 34.2568 → 34.2671 | 37.5000 → 37.5201 | 30.9251 → 30.9524 | 14.77 → 1.28 |",
              "| the same, every 12th row (not prime to 6) | 12 | 34.2568 → 34.3586 | 37.5000 → 37.6755 | 30.9251 → 30.9978 | 15.41 → 0.89 |",
              "| RealRTI item1, item7 (487×439, 310×310) | 1 | equal | equal | equal | - |", "",
              "Deflate levels and row filters on the planes of this stack's encodes, an earlier run (`bench/png_sweep.py` "
              "on the files written with level 6; one thread, CPU seconds of the deflate alone; at load 8-15, so "
              "compare within a column; ptm: six planes, 47.9 megapixels, hsh2: nine, 71.9 megapixels):", "",
              "| filter, level | ptm bytes × Up 6 | ptm deflate CPU s | hsh2 bytes × Up 6 | hsh2 deflate CPU s |",
              "|---|---|---|---|---|",
              "| Up 1 | 1.103 | 1.36 | 1.104 | 2.16 |",
              "| Up 2 (the default before run-length) | 1.070 | 2.52 | 1.073 | 4.00 |",
              "| Up 3 | 1.042 | 3.43 | 1.046 | 4.81 |",
              "| Up 4 | 1.030 | 4.02 | 1.031 | 6.06 |",
              "| Up 6 (before) | 1.000 | 5.44 | 1.000 | 10.08 |",
              "| Up 5, 7, 8, 9 (an earlier run, Up 6 6.26 s) | 1.013, 0.984, 0.961, 0.953 | 4.77, 10.72, 22.04, 36.80 | - | - |",
              "| Paeth 1, 2, 3, 4, 6 | 1.094, 1.061, 1.019, 1.002, 0.981 | 1.37, 2.55, 3.51, 4.39, 7.16 | - | - |",
              "| None, Sub, Average 6 (earlier run) | 1.648, 1.145, 1.076 | 4.46, 6.76, 4.82 | - | - |", "",
              "Each photo is decoded once per encode: one shared pass feeds every fit, the ambient map and a spool "
              "of the photos the fit PSNR (and photometric stereo) read back; only PCA-RBF adds a sampling pass at a "
              "quarter of the photos' size.  PNG planes are deflated on every core (zlib-ng releases the GIL); maps by "
              "libdeflate at level 6, which wrote 0.8 % fewer bytes than zlib's level 6 in a third of the time.", "",
              "**Where the spool lives.** The spool (and the stack of a photometric-stereo fit on its own) is an "
              "anonymous in-memory file (`memfd_create`) when it takes at most a quarter of the memory the kernel "
              "reports as available (`MemAvailable`) at its first photo, else an unlinked file in the temporary "
              "folder (`scml.scratch`).  Writing 60 × 24 MB into a file in this machine's ext4 `/tmp` cost "
              "1.82 ms per MB against 0.39 ms into tmpfs, about 2 s of the pass of an 8-megapixel × 60 encode "
              "with photometric stereo (1.44 GB spooled).  In-memory pages cannot be written back to disk (there "
              "is no swap here), hence the share; a spool on disk stays in the page cache, which the kernel may "
              "drop.  The in-memory spool is shared memory, so it is not in the peak resident set the tables "
              "give: such an encode holds its size in RAM on top.  `--memory-budget` bounds pyramid encodes, "
              "which keep no spool.  The photos are written into the spool by a thread of its own (`os.pwrite` "
              "releases the GIL), so the copying overlaps the folds on the core the decoding process leaves "
              "idle; the pass waits for the writes before the decoder may reuse a block's memory."]
    return lines


def relight_section() -> list[str]:
    """Our encode against Relight's on the stack Relight was timed on, from ``docs/evidence/encode_vs_relight.json``."""
    path = EVIDENCE / "encode_vs_relight.json"
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    reference = bench["relight_reference"]
    floor = next(r for r in bench["results"] if r["job"] == "decode")["seconds"]
    lines = ["", "## Encode against Relight", "",
             f"The same job in both tools on {reference['stack']}, JPEG planes, no derived maps: Relight's CLI (C++, "
             f"`-I srgb`, writing its web folder) as measured side by side on this machine type for issue 15 "
             f"(decode floor of that run {reference['floor_seconds']} s; Relight cannot be rebuilt offline, so its "
             f"figures are kept as constants), ours re-measured by `bench/encode_speed.py --relight` "
             f"({bench['date']}, load average at the end "
             f"{', '.join(f'{v:.1f}' for v in bench['machine'].get('load_average_at_end', []))}, decode floor "
             f"{floor:.2f} s). Each tool is compared with the decode floor of its own run.", "",
             figure("encode-vs-relight", "Encode time over the decode floor: scml encode and Relight, PTM, HSH, RBF"), "",
             "| job | Relight model | Relight s | Relight × its floor | scml s | scml × its floor |",
             "|---|---|---|---|---|---|"]
    for row in bench["results"]:
        if row["job"] not in reference["jobs"]:
            continue
        theirs = reference["jobs"][row["job"]]
        lines.append(f"| `scml encode --models {row['job']}` | {reference['relight_models'][row['job']]} | {theirs:.1f} | "
                     f"{theirs / reference['floor_seconds']:.2f} | {row['seconds']:.2f} | {row['ratio_to_decode']:.2f} |")
    return lines


def viewer_section() -> list[str]:
    """The web viewer's first frames against the fetch-and-decode floor, from ``docs/evidence/viewer_load.json``."""
    path = EVIDENCE / "viewer_load.json"
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    load = ", ".join(f"{v:.1f}" for v in bench.get("load_average_at_end", []))
    lines = ["", "## Opening files in the web viewer", "",
             f"`bench/viewer_load.py` ({bench['date']}, {bench['browser']}, {bench['machine']}, load average at the "
             f"end {load}): navigation start to the first relit frame and to the first frame from the exact textures, "
             "medians of 5 cold loads, against the floor of the same run (the page fetching the file and decoding "
             "its images, nothing else); `first MB` is what the page had fetched by the first frame. pixel+'s "
             "published times for the same classes of legacy file are 42.4 s (48 MB LRGB PTM) and 56.9 s (64 MB HSH "
             "RTI). Details and where the time goes: [Viewing files](viewing.md#speed).", "",
             figure("viewer-load", "First relit frame, exact frame and fetch-and-decode floor per file"), "",
             "| file | MB | first MB | first frame ms | exact ms | floor ms | × floor | relight ms/MP | pixel+ s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in bench["records"]:
        lines.append(f"| `{r['file']}` | {r['bytes'] / 1e6:.1f} | {r.get('first_frame_bytes', 0) / 1e6:.1f} | "
                     f"{r['first_frame_ms']} | {r['exact_frame_ms']} | {r['floor_ms']} | {r['ratio_to_floor']:.2f} | "
                     f"{r['relight_ms_per_mp']:.0f} | {r.get('pixel_plus_published_s', '')} |")
    return lines


def batch_section() -> list[str]:
    """``scml batch`` against a loop of ``scml import``, from ``docs/evidence/batch_speed.json`` when present."""
    path = EVIDENCE / "batch_speed.json"
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    load = ", ".join(f"{v:.1f}" for v in bench.get("load_average_at_end", []))
    serial = bench["serialImportLoop"]
    lines = ["", "## Converting a collection", "",
             f"`bench/batch_speed.py` ({bench['date']}, {bench['cpus']} CPUs"
             + (f", load average at the end {load}" if load else "") + f"): {bench['items']} files of "
             f"{bench['item']}, converted by a loop of `scml import` (one fresh process per file) and by `scml batch` "
             "(start-up of its local Dask cluster and validation of every output included); the re-run finds every "
             "output up to date. See [Collections](collections.md#speed).", "",
             "| job | seconds | items per minute | speed-up over the loop | unchanged re-run s |", "|---|---|---|---|---|",
             f"| loop of `scml import` | {serial['seconds']:.1f} | {serial['itemsPerMinute']:.0f} | 1.00 | |"]
    for workers, run in sorted(bench["batch"].items()):
        lines.append(f"| `scml batch --workers {workers}` | {run['seconds']:.1f} | {run['itemsPerMinute']:.0f} | "
                     f"{serial['seconds'] / run['seconds']:.2f} | {run['unchangedRerunSeconds']:.1f} |")
    return lines


# The pyramid files' first frames, largest first: the 16 000² encode benchmark's output, then the generated 8192².
PYRAMID_VIEWER_RUNS = ("viewer_pyramid_16k.json", "viewer_pyramid.json")


def _pyramid_viewer_runs() -> list[dict]:
    return [json.loads((EVIDENCE / name).read_text()) for name in PYRAMID_VIEWER_RUNS if (EVIDENCE / name).exists()]


def _scene_name(scene: dict) -> str:
    return "whole view" if not scene["query"] else scene["query"].replace("&zoom=", "zoomed ").replace("&center=", "× at ")


def pyramid_section() -> list[str]:
    """The 16 000² pyramid encode against its decode floor (``docs/evidence/pyramid_speed.json``) and the viewer's
    first frames of pyramid files (``docs/evidence/viewer_pyramid*.json``), when present."""
    path = EVIDENCE / "pyramid_speed.json"
    runs = _pyramid_viewer_runs()
    if not path.exists() and not runs:
        return []
    lines = ["", "## A 16 000 × 16 000 pyramid: encode and first frame", ""]
    if path.exists():
        bench = json.loads(path.read_text())
        capture, floor, encode = bench["capture"], bench["decodeFloor"], bench["encode"]
        machine = bench["machine"]
        lines += [f"`bench/pyramid_speed.py` ({bench['date']}, {machine['cpus']} cores shared with other jobs, 1-minute "
                  f"load average {machine['loadAverage1minBefore']:.1f} before and {machine['loadAverage1minAfter']:.1f} "
                  f"after): a generated capture of {capture['width']} × {capture['height']} pixels × {capture['lights']} "
                  f"lights ({capture['photoBytes'] / 1e6:.0f} MB of {capture['format']}) through `scml encode --models "
                  f"{bench['models']} --pyramid always --memory-budget {bench['memoryBudgetMiB']}`, both timed as fresh "
                  "processes against the floor of the same run (libvips decoding every photo once, nothing else). "
                  "Details: [Large captures](large-captures.md#benchmark).", ""]
        if runs:  # the chart needs both halves (viewer_charts)
            lines += [figure("pyramid-bench", "Encode against the decode floor, peak memory against the budget, and "
                                              "the viewer's first frames of pyramid files against their floor"), ""]
        lines += ["| measure | decode floor | encode | encode ÷ floor |", "|---|---|---|---|",
                  f"| wall s | {floor['seconds']:.1f} | {encode['seconds']:.1f} | {bench['ratio']:.2f} |",
                  f"| CPU s | {floor['cpuSeconds']:.1f} | {encode['cpuSeconds']:.1f} | {bench['cpuRatio']:.2f} |",
                  f"| peak resident MiB | {floor['peakRssMiB']:.0f} | {encode['peakRssMiB']:.0f} (budget "
                  f"{bench['memoryBudgetMiB']}) | |", "",
                  f"Written: {bench['files']} files, {bench['totalBytes'] / 1e9:.2f} GB, of which "
                  f"{bench['baseLevelBytes'] / 1e6:.1f} MB are the base level (the material's own images; tiles of "
                  f"{bench['pyramid']['tileSize']} + {bench['pyramid']['overlap']} overlap, base level "
                  f"{bench['pyramid']['baseLevel']}).", ""]
    if runs:
        lines += ["The viewer's first frames of pyramid files (`bench/viewer_pyramid.py`, headless Chromium, an "
                  "800 × 600 canvas, medians of 5 cold loads): the first relit frame is drawn from the base level, then "
                  "the tiles of the level that fits the canvas; the floor, in the same run, fetches the same images "
                  "and tiles and decodes them, nothing else.", "",
                  "| file | view px | files | MB | scene | first frame ms | MB by then (% of file) | floor ms | × floor | "
                  "level | tiles (requests) | all drawn ms | MB by then | run, load at end |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for run in runs:
            record = run["record"]
            load = ", ".join(f"{v:.1f}" for v in run.get("load_average_at_end", [])) or "not recorded"
            for scene in record["scenes"]:
                level = "base" if scene["level"] is None else str(scene["level"])
                lines.append(f"| `{record['file']}` | {scene['width']} × {scene['height']} | {record['file_count']} | "
                             f"{record['file_bytes'] / 1e6:.0f} | {_scene_name(scene)} | {scene['first_frame_ms']} | "
                             f"{scene['first_frame_bytes'] / 1e6:.2f} "
                             f"({100 * scene['first_frame_bytes'] / record['file_bytes']:.1f} %) | {scene['floor_ms']} | "
                             f"{scene['first_frame_ms'] / max(1, scene['floor_ms']):.2f} | {level} | "
                             f"{scene['tiles_drawn']} ({scene['tile_requests']}) | {scene['tiles_ms']} | "
                             f"{scene['tiles_bytes'] / 1e6:.2f} | {run['date'][:16]}, {load} |")
    return lines


def viewer_charts(folder: Path) -> list:
    """The viewer's first frames against their floor (``viewer_load.json``) and the 16 000² pyramid benchmark
    (``pyramid_speed.json``, ``viewer_pyramid*.json``), from the files that exist in ``folder``."""
    from scml.benchmark import _grid, _save
    paths = []
    path = folder / "viewer_load.json"
    if path.exists():
        records = json.loads(path.read_text())["records"]
        figure, (axis,) = _grid(1, 1, 0.5 * len(records) + 1.2)
        positions = list(range(len(records)))
        for offset, key, colour, label in ((-0.27, "first_frame_ms", "C0", "first relit frame"),
                                           (0.0, "exact_frame_ms", "C2", "exact frame"),
                                           (0.27, "floor_ms", "grey", "fetch-and-decode floor")):
            axis.barh([p + offset for p in positions], [r[key] / 1000 for r in records], height=0.27, color=colour,
                      label=label)
        axis.set_yticks(positions, [r["file"].split("/")[-1] for r in records])
        axis.invert_yaxis()
        axis.set_xlabel("seconds from navigation start (median of 5 cold loads)")
        axis.legend(loc="lower right", frameon=False)
        axis.grid(axis="x", alpha=0.3)
        paths += _save(figure, folder, "viewer-load")
    path = folder / "pyramid_speed.json"
    runs = [json.loads((folder / name).read_text()) for name in PYRAMID_VIEWER_RUNS if (folder / name).exists()]
    if path.exists() and runs:
        bench = json.loads(path.read_text())
        import matplotlib.pyplot as plt
        from scml.benchmark import PAGE_WIDTH_INCHES
        scenes = [(run["record"], scene) for run in runs for scene in run["record"]["scenes"]]
        figure = plt.figure(figsize=(PAGE_WIDTH_INCHES, 3.2 + 0.45 * len(scenes)))
        grid = figure.add_gridspec(2, 2, height_ratios=(3.0, 0.45 * len(scenes) + 0.8))
        encode_axis, memory_axis, viewer_axis = (figure.add_subplot(grid[0, 0]), figure.add_subplot(grid[0, 1]),
                                                 figure.add_subplot(grid[1, :]))
        floor, encode = bench["decodeFloor"], bench["encode"]
        encode_axis.bar([-0.2, 0.8], [floor["seconds"], floor["cpuSeconds"]], width=0.4, color="grey",
                        label="decode floor")
        encode_axis.bar([0.2, 1.2], [encode["seconds"], encode["cpuSeconds"]], width=0.4, color="C0",
                        label="scml encode")
        encode_axis.set_xticks([0, 1], ["wall", "CPU"])
        encode_axis.set_ylabel("seconds")
        encode_axis.set_ylim(0, max(encode["seconds"], encode["cpuSeconds"]) * 1.35)
        encode_axis.set_title(f"encode, {bench['capture']['width']}² px × {bench['capture']['lights']} lights")
        encode_axis.legend(loc="upper right", frameon=False)
        memory_axis.bar([0], [encode["peakRssMiB"]], width=0.6, color="C0", label="encode, peak resident")
        memory_axis.axhline(bench["memoryBudgetMiB"], color="black", linestyle="--", linewidth=0.8,
                            label=f"--memory-budget {bench['memoryBudgetMiB']}")
        memory_axis.set_xlim(-1, 1)
        memory_axis.set_xticks([])
        memory_axis.set_ylabel("MiB")
        memory_axis.set_ylim(0, max(encode["peakRssMiB"], bench["memoryBudgetMiB"]) * 1.4)
        memory_axis.set_title("memory")
        memory_axis.legend(loc="upper right", frameon=False)
        positions = list(range(len(scenes)))
        viewer_axis.barh([p - 0.2 for p in positions], [scene["first_frame_ms"] / 1000 for _, scene in scenes],
                         height=0.4, color="C0", label="first relit frame")
        viewer_axis.barh([p + 0.2 for p in positions], [scene["floor_ms"] / 1000 for _, scene in scenes], height=0.4,
                         color="grey", label="fetch-and-decode floor")
        viewer_axis.set_yticks(positions, [f"{scene['width']} × {scene['height']}, {_scene_name(scene)}"
                                           for _, scene in scenes])
        viewer_axis.invert_yaxis()
        viewer_axis.set_xlim(0, max(scene["first_frame_ms"] for _, scene in scenes) / 1000 * 1.45)
        viewer_axis.set_xlabel("seconds from navigation start (median of 5 cold loads)")
        viewer_axis.set_title("viewer, first frame of the pyramid file")
        viewer_axis.legend(loc="lower right", frameon=False)
        for axis in (encode_axis, memory_axis):
            axis.grid(axis="y", alpha=0.3)
        viewer_axis.grid(axis="x", alpha=0.3)
        paths += _save(figure, folder, "pyramid-bench")
    return paths


def bench_charts(folder: Path) -> list:
    """Every chart drawn from the benchmarks' own JSON in ``folder`` (encode, viewer, pyramid)."""
    return encode_charts(folder) + viewer_charts(folder)


def encode_charts(folder: Path) -> list:
    """The encode charts of the Performance page, from the committed encode benchmarks (those that exist)."""
    from scml.benchmark import _grid, _save
    paths = []
    path = folder / "encode_speed.json"
    if path.exists():
        bench = json.loads(path.read_text())
        rows = {r["job"]: r for r in bench["results"]}
        jobs = [job for job in rows if job not in ("decode", "decode on 2 cores") and not job.endswith(" (before)")]
        if jobs:
            figure, (axis,) = _grid(1, 1, 0.45 * len(jobs) + 1.2)
            positions = list(range(len(jobs)))
            before = [rows.get(f"{job} (before)", {}).get("ratio_to_decode", 0.0) for job in jobs]
            if any(before):
                axis.barh([p + 0.2 for p in positions], before, height=0.4, color="C1", label="before (same rounds)")
            axis.barh([p - 0.2 if any(before) else p for p in positions], [rows[job]["ratio_to_decode"] for job in jobs],
                      height=0.4, color="C0", label="scml encode (this run)")
            if "decode on 2 cores" in rows:
                axis.axvline(rows["decode on 2 cores"]["ratio_to_decode"], color="grey", linestyle="--", linewidth=0.8,
                             label="decode on 2 cores")
            targets = [(position, bench.get("target_ratios_to_decode", {}).get(job)) for position, job in
                       zip(positions, jobs)]
            targets = [(position, target) for position, target in targets if target]
            if targets:
                axis.scatter([target for _, target in targets], [position for position, _ in targets], marker="|",
                             s=700, color="black", linewidths=2, zorder=3, label="target (issue 15)")
            axis.set_yticks(positions, [f"--models {job}" for job in jobs])
            axis.invert_yaxis()
            axis.axvline(1.0, color="black", linewidth=0.8)
            axis.set_xlabel("encode time / time to decode the photos on one core (×)")
            widest = max([rows[job]["ratio_to_decode"] for job in jobs] + before)
            axis.set_xlim(0, widest * 1.6)  # room on the right for the legend, beside the short bars at the top
            axis.legend(loc="upper right", frameon=False)
            axis.grid(axis="x", alpha=0.3)
            paths += _save(figure, folder, "encode-speed")
    path = folder / "encode_vs_relight.json"
    if path.exists():
        bench = json.loads(path.read_text())
        reference = bench["relight_reference"]
        rows = [r for r in bench["results"] if r["job"] in reference["jobs"]]
        figure, (axis,) = _grid(1, 1, 3.0)
        names = [reference["relight_models"][r["job"]] for r in rows]
        positions = list(range(len(rows)))
        axis.barh([p + 0.2 for p in positions], [reference["jobs"][r["job"]] / reference["floor_seconds"] for r in rows],
                  height=0.4, color="C1", label="Relight CLI (reference run)")
        axis.barh([p - 0.2 for p in positions], [r["ratio_to_decode"] for r in rows], height=0.4, color="C0",
                  label="scml encode (this run)")
        axis.set_yticks(positions, names)
        axis.axvline(1.0, color="black", linewidth=0.8)
        axis.set_xlabel("encode time / time to decode the photos (×)")
        axis.legend(loc="lower right", frameon=False)
        axis.grid(axis="x", alpha=0.3)
        paths += _save(figure, folder, "encode-vs-relight")
    return paths


def _encode_rows(bench: dict) -> list[str]:
    lines = []
    for row in bench["results"]:
        rounds = ", ".join(f"{r:.2f}" for r in row["all_ratios"])
        file_size = f"{row['file_bytes'] / 2**20:.1f}" if "file_bytes" in row else "-"
        cpu = (f"{row['cpu_seconds']:.1f} | {row['cpu_ratio_to_decode']:.2f}" if "cpu_seconds" in row else "- | -")
        two_core = f"{row['ratio_to_two_core_decode']:.2f}" if "ratio_to_two_core_decode" in row else "-"
        loads = ", ".join(f"{v:.1f}" for v in row.get("load_averages", [])) or "-"
        warm_up = f"{row['warm_up_seconds']:.2f}" if "warm_up_seconds" in row else "-"
        lines.append(f"| {row['job']} | {row['seconds']:.2f} | {row['ratio_to_decode']:.2f} | {two_core} | {rounds} | "
                     f"{loads} | {cpu} | {row['peak_rss_bytes'] / 2**20:.0f} | {file_size} | {warm_up} |")
    return lines


def render(results: dict) -> dict:
    return {PAGES["choosing"]: choosing(results), PAGES["performance"]: performance(results)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when a page is stale, writing nothing")
    parser.add_argument("--charts", action="store_true", help="also redraw the charts from results.json")
    parser.add_argument("--bench-charts", "--encode-charts", dest="bench_charts", action="store_true",
                        help="also redraw the charts of the benchmarks' own JSON only (encode, viewer, pyramid)")
    args = parser.parse_args(argv)
    results = json.loads((EVIDENCE / "results.json").read_text())
    if args.charts:
        from scml.benchmark import charts
        charts(results, EVIDENCE)
        bench_charts(EVIDENCE)
    elif args.bench_charts:
        bench_charts(EVIDENCE)
    stale = []
    for path, text in render(results).items():
        if not path.exists() or path.read_text() != text:
            stale.append(path.name)
            if not args.check:
                path.write_text(text)
    if args.check and stale:
        print("stale: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
