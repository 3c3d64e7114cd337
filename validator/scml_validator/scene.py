"""Scene checks: views and tiles, their quads, the camera, the cube-net placement and extra content (SCML-SCENE-*, -TILE-*)."""
from __future__ import annotations

import bisect
import json
import math

from .asset import Asset, as_dict, as_index, as_list, numbers

KNOWN_SIDES = {"front": (0, 0), "top": (0, 1), "bottom": (0, -1), "left": (-1, 0), "right": (1, 0), "back": (2, 0)}
MODEL_KEYS = ("type", "colorModel", "order", "band", "signal", "components", "sigma", "cutoff", "lights", "basis")


def quads_of(view: dict) -> list[tuple[dict, str | None, int | None]]:
    """(rectangle with x, y, width, height, node, material; its pointer suffix; tile index) for each quad of a view."""
    if "tiles" in view:
        return [(tile, f"/tiles/{index}", index) for index, tile in enumerate(view["tiles"])]
    return [({"x": 0, "y": 0, "width": view["width"], "height": view["height"], "node": view.get("node"),
              "material": view.get("material")}, "", None)]


def view_size(view: dict) -> tuple[float, float, float]:
    """The quad's width and height in scene units and the size of one pixel (SCML-SCENE-5)."""
    unit = view.get("pixelSize") or 1.0 / view["height"]
    return view["width"] * unit, view["height"] * unit, unit


def check_views(asset: Asset, root: dict) -> dict:
    """Views, tiles and their quads; returns {material index: [(view index, tile index or None)]}."""
    report = asset.report
    owners: dict[int, list] = {}
    sides: dict[str, int] = {}
    shown_by: dict[int, list[str]] = {}
    for view_index, view in enumerate(root["views"]):
        at = f"/extensions/EXT_scml/views/{view_index}"
        side = view.get("side", "front")
        if side in sides:
            report.add("VIEW_SIDE_DUPLICATE", f"{at}/side", side=side)
        sides[side] = view_index
        if "acquisition" in view:
            asset.check_index(view["acquisition"], "acquisitions", f"{at}/acquisition", root.get("acquisitions", []))
        if "tiles" in view:
            _tile_coverage(asset, view, at)
            _tile_models(asset, view, at)
        elif "pyramid" in view:
            pass  # a pyramid view may be of any size: its material holds the base level (SCML-VIEW-2, -PYR-3)
        elif max(view["width"], view["height"]) > 16384:
            report.add("VIEW_TOO_LARGE", at, width=view["width"], height=view["height"])
        elif max(view["width"], view["height"]) > 8192:
            report.add("VIEW_LARGE", at, width=view["width"], height=view["height"])
        for rectangle, suffix, tile_index in quads_of(view):
            quad_at = at + suffix
            if asset.check_index(rectangle.get("node"), "nodes", f"{quad_at}/node"):
                shown_by.setdefault(as_index(rectangle["node"]), []).append(quad_at)
            if asset.check_index(rectangle.get("material"), "materials", f"{quad_at}/material"):
                owners.setdefault(as_index(rectangle["material"]), []).append((view_index, tile_index))
                _quad(asset, rectangle, quad_at)
    for node_index, pointers in shown_by.items():
        if len(pointers) > 1:
            report.add("QUAD_INVALID", f"{pointers[1]}/node", reason=f"node {node_index} already shows {pointers[0]}")
    _mesh_reuse(asset, shown_by)
    return owners


def _mesh_reuse(asset: Asset, shown_by: dict) -> None:
    """SCML-SCENE-2: a quad's mesh is shown by its node only."""
    quad_meshes = {}
    for node_index in shown_by:
        mesh = as_index(as_dict(asset.item("nodes", node_index)).get("mesh"))
        if mesh is not None:
            quad_meshes.setdefault(mesh, node_index)
    for node_index, node in enumerate(asset.array("nodes")):
        mesh = as_index(as_dict(node).get("mesh"))
        if mesh in quad_meshes and quad_meshes[mesh] != node_index:
            asset.report.add("QUAD_INVALID", f"/nodes/{node_index}/mesh",
                             reason=f"a second node shows the quad mesh {mesh} of node {quad_meshes[mesh]}")


def _tile_coverage(asset: Asset, view: dict, at: str) -> None:
    """SCML-TILE-1 in O(n log n): inside the view, no two tiles overlap (sweep over rows), areas add up."""
    width, height = view["width"], view["height"]
    events = []
    area = 0
    for index, tile in enumerate(view["tiles"]):
        if tile["x"] + tile["width"] > width or tile["y"] + tile["height"] > height:
            asset.report.add("TILES_COVERAGE", f"{at}/tiles/{index}", reason="the tile extends beyond the view")
            return
        area += tile["width"] * tile["height"]
        events.append((tile["y"], 1, tile["x"], tile["x"] + tile["width"], index))
        events.append((tile["y"] + tile["height"], 0, tile["x"], tile["x"] + tile["width"], index))
    events.sort()  # at one row, tiles ending (0) leave before tiles starting (1) enter
    active: list[tuple[int, int, int]] = []
    for _, starting, x0, x1, index in events:
        if not starting:
            position = bisect.bisect_left(active, (x0, x1, index))
            if position < len(active) and active[position] == (x0, x1, index):
                del active[position]
            continue
        position = bisect.bisect_left(active, (x0, x1, index))
        for neighbour in active[max(0, position - 1):position + 1]:
            if neighbour[0] < x1 and x0 < neighbour[1]:
                first, second = sorted((index, neighbour[2]))
                asset.report.add("TILES_COVERAGE", f"{at}/tiles/{second}", reason=f"tile {second} overlaps tile {first}")
                return
        active.insert(position, (x0, x1, index))
    if area != width * height:
        asset.report.add("TILES_COVERAGE", f"{at}/tiles", reason=f"the tiles cover {area} of {width * height} pixels")


def _tile_models(asset: Asset, view: dict, at: str) -> None:
    """SCML-TILE-3: every tile's material holds the same models (ids and model properties)."""
    reference, signatures = None, {}
    for index, tile in enumerate(view["tiles"]):
        material = as_index(tile["material"])
        if material not in signatures:
            extension = as_dict(as_dict(as_dict(asset.item("materials", material)).get("extensions")).get("EXT_scml"))
            signatures[material] = [tuple((key, json.dumps(model.get(key), sort_keys=True)) for key in ("id",) + MODEL_KEYS)
                                    for model in as_list(extension.get("models")) if isinstance(model, dict)]
        signature = signatures[material]
        if reference is None:
            reference = signature
        elif signature != reference:
            asset.report.add("TILE_MODELS_DIFFER", f"{at}/tiles/{index}/material",
                             reason=f"tile {index} differs from tile 0 in model ids or model properties")


def _quad(asset: Asset, rectangle: dict, at: str) -> None:
    """SCML-SCENE-2, -3, -4, -9: one node, one primitive, a triangle quad facing +Z with the view's material."""
    report = asset.report
    node_index = as_index(rectangle.get("node"))
    node = asset.item("nodes", node_index)
    if node is None:
        return
    if any(key in node for key in ("rotation", "scale", "matrix")):
        report.add("QUAD_INVALID", f"{at}/node", reason="the node has a rotation, scale or matrix")
    mesh_index = node.get("mesh")
    if not asset.check_index(mesh_index, "meshes", f"/nodes/{node_index}/mesh"):
        report.add("QUAD_INVALID", f"{at}/node", reason="the node has no mesh")
        return
    mesh_index = as_index(mesh_index)
    primitives = as_list(as_dict(asset.item("meshes", mesh_index)).get("primitives"))
    if len(primitives) != 1 or not isinstance(primitives[0], dict):
        report.add("QUAD_INVALID", f"/meshes/{mesh_index}", reason=f"{len(primitives)} primitives, not 1")
        return
    primitive, primitive_at = primitives[0], f"/meshes/{mesh_index}/primitives/0"
    attributes = as_dict(primitive.get("attributes"))
    missing = [a for a in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0") if a not in attributes]
    if missing:
        report.add("QUAD_INVALID", f"{primitive_at}/attributes", reason=f"missing {', '.join(missing)}")
    if as_index(primitive.get("material")) != as_index(rectangle.get("material")):
        report.add("QUAD_INVALID", f"{primitive_at}/material", reason="the primitive does not use the view's material")
    if primitive.get("mode", 4) != 4:
        report.add("QUAD_INVALID", f"{primitive_at}/mode", reason=f"mode {primitive.get('mode')!r}, not 4 (triangles)")
        return
    positions = asset.read_rows(attributes.get("POSITION"), 3)
    if positions is None or len(positions) != 4:
        if asset.item("accessors", attributes.get("POSITION")) is not None:
            count = as_dict(asset.item("accessors", attributes.get("POSITION"))).get("count")
            if as_index(count) != 4:
                report.add("QUAD_INVALID", f"{primitive_at}/attributes/POSITION", reason=f"{count!r} vertices, not 4")
        return
    _quad_indices(asset, primitive, primitive_at)
    if any(abs(p[2]) > 1e-6 for p in positions):
        report.add("QUAD_INVALID", f"{primitive_at}/attributes/POSITION", reason="a vertex is not at Z = 0")
    for name, components, expected in (("NORMAL", 3, (0.0, 0.0, 1.0)), ("TANGENT", 4, (1.0, 0.0, 0.0, 1.0))):
        rows = asset.read_rows(attributes.get(name), components) if name in attributes else None
        if rows is not None and (len(rows) != 4 or any(max(abs(a - b) for a, b in zip(row, expected)) > 1e-4 for row in rows)):
            report.add("QUAD_INVALID", f"{primitive_at}/attributes/{name}",
                       reason=f"every {name} must be {expected} (the quad faces +Z)")


def _quad_indices(asset: Asset, primitive: dict, at: str) -> None:
    """SCML-SCENE-3: six indices forming two triangles that use all four vertices."""
    if primitive.get("indices") is None:
        asset.report.add("QUAD_INVALID", f"{at}/indices", reason="the quad has no indices (6 are required)")
        return
    rows = asset.read_rows(primitive.get("indices"), 1)
    if rows is None:
        accessor = asset.item("accessors", primitive.get("indices"))
        if accessor is not None and as_index(accessor.get("count")) != 6:
            asset.report.add("QUAD_INVALID", f"{at}/indices", reason=f"{accessor.get('count')!r} indices, not 6")
        return
    values = [int(r[0]) for r in rows]
    triangles = [values[0:3], values[3:6]]
    if (len(values) != 6 or any(v > 3 for v in values) or set(values) != {0, 1, 2, 3}
            or any(len(set(t)) != 3 for t in triangles)):
        asset.report.add("QUAD_INVALID", f"{at}/indices", reason=f"the indices {values[:12]} do not form two triangles over 4 vertices")


def check_quad_geometry(asset: Asset, root: dict) -> None:
    """SCML-SCENE-5, -6, -10, -TILE-2: quad extents, texture coordinates and cube-net placement."""
    sizes = [view_size(view) for view in root["views"]]
    big_w, big_h = max(s[0] for s in sizes), max(s[1] for s in sizes)
    gap = 0.05 * max(big_w, big_h)
    scale = max(big_w, big_h)
    for view, (w, h, unit) in zip(root["views"], sizes):
        cell = KNOWN_SIDES.get(view.get("side", "front"))
        if cell is None:
            continue
        centre = (cell[0] * (big_w + gap), cell[1] * (big_h + gap))
        for rectangle, _, _ in quads_of(view):
            expected = (centre[0] + (rectangle["x"] + rectangle["width"] / 2) * unit - w / 2,
                        centre[1] + h / 2 - (rectangle["y"] + rectangle["height"] / 2) * unit)
            node_index = as_index(rectangle.get("node"))
            node = asset.item("nodes", node_index)
            if node is None:
                continue
            found = numbers(node.get("translation", [0, 0, 0]), 3)
            if found is not None and (abs(found[0] - expected[0]) > 1e-4 * scale or abs(found[1] - expected[1]) > 1e-4 * scale
                                      or abs(found[2]) > 1e-6):
                asset.report.add("VIEW_PLACEMENT", f"/nodes/{node_index}/translation",
                                 found=f"({found[0]:.6g}, {found[1]:.6g}, {found[2]:.6g})",
                                 expected=f"({expected[0]:.6g}, {expected[1]:.6g}, 0)")
            primitives = as_list(as_dict(asset.item("meshes", node.get("mesh"))).get("primitives"))
            if len(primitives) == 1 and isinstance(primitives[0], dict):
                _extent(asset, primitives[0], as_index(node.get("mesh")), rectangle["width"] * unit, rectangle["height"] * unit)


def _extent(asset: Asset, primitive: dict, mesh_index: int, width: float, height: float) -> None:
    attributes = as_dict(primitive.get("attributes"))
    positions = asset.read_rows(attributes.get("POSITION"), 3)
    uvs = asset.read_rows(attributes.get("TEXCOORD_0"), 2)
    if positions is None or uvs is None or len(positions) != len(uvs) or not positions:
        return
    at = f"/meshes/{mesh_index}/primitives/0/attributes"
    xs, ys = [p[0] for p in positions], [p[1] for p in positions]
    tolerance = 1e-4 * max(width, height)
    if (abs((max(xs) - min(xs)) - width) > tolerance or abs((max(ys) - min(ys)) - height) > tolerance
            or abs(max(xs) + min(xs)) > tolerance or abs(max(ys) + min(ys)) > tolerance):
        asset.report.add("QUAD_GEOMETRY", f"{at}/POSITION", what="extent",
                         reason=f"it spans {max(xs) - min(xs):.6g} x {max(ys) - min(ys):.6g}, expected {width:.6g} x {height:.6g} "
                                "centred on the node")
        return
    for (x, y, _), (u, v) in zip(positions, uvs):
        if abs(u - (x - min(xs)) / width) > 1e-4 or abs(v - (max(ys) - y) / height) > 1e-4:
            asset.report.add("QUAD_GEOMETRY", f"{at}/TEXCOORD_0", what="texture coordinates",
                             reason="(0, 0) must be at the top-left vertex and (1, 1) at the bottom-right")
            return


def _scene_nodes(asset: Asset) -> set[int]:
    """The nodes of the default scene (scene, else scene 0), children included; cycles are cut."""
    scene = asset.item("scenes", asset.gltf.get("scene", 0))
    pending = [as_index(n) for n in as_list(as_dict(scene).get("nodes"))]
    seen: set[int] = set()
    while pending:
        node_index = pending.pop()
        if node_index is None or node_index in seen or asset.item("nodes", node_index) is None:
            continue
        seen.add(node_index)
        pending.extend(as_index(child) for child in as_list(asset.item("nodes", node_index).get("children")))
    return seen


def check_camera(asset: Asset, root: dict) -> None:
    """SCML-SCENE-7: one orthographic camera node in the scene, at +Z looking along −Z, framing every view."""
    report = asset.report
    in_scene = _scene_nodes(asset)
    cameras = []
    for index, node in enumerate(asset.array("nodes")):
        camera = asset.item("cameras", as_dict(node).get("camera"))
        if camera is not None and camera.get("type") == "orthographic":
            cameras.append((index, node, camera))
    if len(cameras) != 1:
        report.add("SCENE_CAMERA", "/cameras", count=len(cameras))
        return
    index, node, camera = cameras[0]
    at = f"/nodes/{index}"
    if index not in in_scene:
        report.add("CAMERA_FRAMING", at, reason="the camera node is not in the scene")
        return
    if "matrix" in node or "scale" in node or any(index in as_list(as_dict(n).get("children")) for n in asset.array("nodes")):
        report.add("CAMERA_FRAMING", at, reason="the camera node must be a root node placed by translation (and rotation) only")
        return
    rotation = numbers(node.get("rotation", [0, 0, 0, 1]), 4)
    if rotation is not None:
        x, y, z, w = rotation
        forward = (-2 * (x * z + w * y), -2 * (y * z - w * x), -(1 - 2 * (x * x + y * y)))  # the rotated −Z axis
        if abs(forward[2] + 1) > 1e-6:
            report.add("CAMERA_FRAMING", f"{at}/rotation", reason="the camera does not look along −Z")
    position = numbers(node.get("translation", [0, 0, 0]), 3) or [0.0, 0.0, 0.0]
    if position[2] <= 0:
        report.add("CAMERA_FRAMING", f"{at}/translation", reason=f"the camera is at Z = {position[2]:.6g}, not in front of the views (Z > 0)")
        return
    settings = as_dict(camera.get("orthographic"))
    xmag, ymag = settings.get("xmag"), settings.get("ymag")
    znear, zfar = settings.get("znear"), settings.get("zfar")
    camera_at = f"/cameras/{as_index(node['camera'])}/orthographic"
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (xmag, ymag, znear, zfar)):
        return
    if not znear <= position[2] <= zfar:
        report.add("CAMERA_FRAMING", camera_at, reason=f"the views (at distance {position[2]:.6g}) lie outside znear..zfar")
    left, right, bottom, top = _views_extent(root)
    margin = 1e-6 * max(right - left, top - bottom)
    if (position[0] - abs(xmag) > left + margin or position[0] + abs(xmag) < right - margin
            or position[1] - abs(ymag) > bottom + margin or position[1] + abs(ymag) < top - margin):
        report.add("CAMERA_FRAMING", camera_at,
                   reason=f"xmag {xmag:.6g} and ymag {ymag:.6g} around ({position[0]:.6g}, {position[1]:.6g}) do not frame the views "
                          f"(X {left:.6g}..{right:.6g}, Y {bottom:.6g}..{top:.6g})")


def _views_extent(root: dict) -> tuple[float, float, float, float]:
    sizes = [view_size(view) for view in root["views"]]
    big_w, big_h = max(s[0] for s in sizes), max(s[1] for s in sizes)
    gap = 0.05 * max(big_w, big_h)
    boxes = []
    for view, (w, h, _) in zip(root["views"], sizes):
        cell = KNOWN_SIDES.get(view.get("side", "front"), (0, 0))
        cx, cy = cell[0] * (big_w + gap), cell[1] * (big_h + gap)
        boxes.append((cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2))
    return min(b[0] for b in boxes), max(b[1] for b in boxes), min(b[2] for b in boxes), max(b[3] for b in boxes)


def check_extra_content(asset: Asset, root: dict, quad_meshes: int) -> None:
    """SCML-SCENE-8: no animations, skins, morph targets, punctual lights or meshes beyond the quads."""
    report = asset.report
    for name in ("animations", "skins"):
        if asset.array(name):
            report.add("SCENE_EXTRA_CONTENT", f"/{name}", what=name)
    used = as_list(asset.gltf.get("extensionsUsed"))
    lights_at = None
    if "KHR_lights_punctual" in used:
        lights_at = f"/extensionsUsed/{used.index('KHR_lights_punctual')}"
    elif "KHR_lights_punctual" in as_dict(asset.gltf.get("extensions")):
        lights_at = "/extensions/KHR_lights_punctual"
    else:
        for index, node in enumerate(asset.array("nodes")):
            if "KHR_lights_punctual" in as_dict(as_dict(node).get("extensions")):
                lights_at = f"/nodes/{index}/extensions/KHR_lights_punctual"
                break
    if lights_at:
        report.add("SCENE_EXTRA_CONTENT", lights_at, what="KHR_lights_punctual lights")
    meshes = asset.array("meshes")
    if len(meshes) > quad_meshes:
        report.add("SCENE_EXTRA_CONTENT", "/meshes", what=f"{len(meshes)} meshes for {quad_meshes} view quads")
    for index, mesh in enumerate(meshes):
        for p_index, primitive in enumerate(as_list(as_dict(mesh).get("primitives"))):
            if isinstance(primitive, dict) and primitive.get("targets"):
                report.add("SCENE_EXTRA_CONTENT", f"/meshes/{index}/primitives/{p_index}/targets", what="morph targets")
