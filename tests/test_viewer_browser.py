"""The browser viewer (/viewer) in real headless Chromium (Debian's, driven by Playwright; software
WebGL2 through SwiftShader) against a real running server: it streams and draws terrain, drops chunks
that leave its range when the camera moves, and its shader shows the packed AO: on real terrain, a top
face next to an occluded corner is darker than a fully lit top face of the same block, by the amount
the documented curve predicts, and the difference disappears with AO off; the block textures show
(pixel variance inside a lit top face) and the panel's switch turns them into flat colours and back.
Screenshots go to
artifacts/screenshots/ (CI keeps the folder).

Scenes are small (radius 1-2, 480x320): software WebGL is slow. Skipped only when /usr/bin/chromium
is missing (scripts/install-system-deps installs it).
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import httpx
import numpy as np
import pytest
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

from worldgen.blocks import BLOCKS, RenderClass
from worldgen.wire import decode_mesh, decode_voxels, unpack_compact

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--disable-quic", "--enable-unsafe-swiftshader",
]  # fmt: skip
WIDTH, HEIGHT = 480, 320
SHOTS = Path(__file__).resolve().parent.parent / "artifacts" / "screenshots"
SEED = "hello"
AO_CURVE = (0.35, 0.6, 0.8, 1.0)  # server/static/viewer/shader.js; the test checks the page uses it
SKY = (158, 203, 240)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} missing (scripts/install-system-deps)"),
]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, args=CHROMIUM_ARGS, viewport={"width": WIDTH, "height": HEIGHT}
        )
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def base_url(server: RunningServer) -> str:  # noqa: F811
    return server.url


def open_viewer(browser: Any, base_url: str, **params: Any) -> Any:
    """Open /viewer with ``params`` (panel hidden) and wait until the plan is drawn."""
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base_url}/viewer?{urlencode({'seed': SEED, 'panel': 0, **params})}")
    page.wait_for_function("window.viewerState && window.viewerState.ready", timeout=90_000)
    assert not errors, errors
    state = page.evaluate("window.viewerState.errors")
    assert state == [], state
    return page


def screenshot(page: Any, name: str) -> np.ndarray:
    from PIL import Image

    png = page.screenshot(path=str(SHOTS / f"{name}.png"))
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int32)


def test_viewer_streams_and_draws_terrain(browser: Any, base_url: str) -> None:
    page = open_viewer(browser, base_url, x=-20, y=45, z=40, yaw=20, pitch=-25, radius=2, vradius=1)
    try:
        state = page.evaluate("({...window.viewerState, project: null})")
        assert state["chunksDrawn"] >= 8, state
        assert state["faces"] > 10_000
        assert state["bytesReceived"] > 100_000
        assert state["lastPlan"]["pending"] == state["chunksLoaded"]  # every chunk of the plan arrived
        assert list(state["sky"]) == list(SKY) and list(state["aoCurve"]) == list(AO_CURVE)
        img = screenshot(page, "viewer-terrain")
        assert img.shape == (HEIGHT, WIDTH, 3)
        not_sky = np.abs(img - np.array(SKY)).sum(axis=2) > 24
        share = float(not_sky.mean())
        colours = {tuple(c) for c in (img[not_sky] // 16).reshape(-1, 3).tolist()}
        print(f"terrain: {share:.0%} of pixels not sky, {len(colours)} distinct colours (4-bit)")
        assert share > 0.3, share
        assert len(colours) >= 12, len(colours)
    finally:
        page.close()


def test_viewer_drops_chunks_that_leave_the_range_when_the_camera_moves(browser: Any, base_url: str) -> None:
    page = open_viewer(browser, base_url, x=16, y=30, z=16, yaw=0, pitch=-30, radius=1, vradius=1)
    try:
        before = page.evaluate("window.viewerState.chunkKeys()")
        assert "1,0,0" in before and "-1,0,0" in before
        page.evaluate("window.viewerState.moveTo(16 + 3 * 32, 30, 16)")  # three chunks east
        page.wait_for_function(
            "window.viewerState.ready && window.viewerState.lastPlan.centre[0] === 3", timeout=90_000
        )
        after = page.evaluate("window.viewerState.chunkKeys()")
        coords = [tuple(map(int, k.split(","))) for k in after]
        assert coords and all((x - 3) ** 2 + z**2 <= 1 and abs(y) <= 1 for x, y, z in coords), coords
        assert "-1,0,0" not in after and "4,0,0" in after
    finally:
        page.close()


# ------------------------------------------------------------------------------------ the AO scene


@dataclass(frozen=True)
class AoScene:
    """A dark corner of one top face and the centre of a fully lit top face of the same block, both
    visible from a camera straight above the dark point (checked voxel by voxel along each ray)."""

    dark: tuple[float, float, float]
    dark_bilinear: dict[str, float]  # AO brightness at the dark point, by mode ("4", "3", "off")
    centre: tuple[float, float, float]  # the dark quad's centre: bilinear there is the mean of the 4 corners,
    centre_bilinear: dict[str, float]  # which no per-triangle (vertex colour) interpolation gives
    centre_per_triangle: float  # what it would give with ao=4
    lit: tuple[float, float, float]
    camera: tuple[float, float, float]
    color: tuple[int, int, int]


def _bilinear(packed: int, s: float, t: float) -> float:
    b = [AO_CURVE[(packed >> (2 * i)) & 3] for i in range(4)]
    return (b[0] * (1 - s) + b[1] * s) * (1 - t) + (b[3] * (1 - s) + b[2] * s) * t


def _per_triangle_centre(packed: int) -> float:
    """What vertex-colour (per-triangle) interpolation gives at the quad centre: the mean of the two
    corners on the diagonal the index buffer splits along (docs/wire-format.md)."""
    a = [(packed >> (2 * i)) & 3 for i in range(4)]
    i, j = (0, 2) if a[0] + a[2] > a[1] + a[3] else (1, 3)
    return (AO_CURVE[a[i]] + AO_CURVE[a[j]]) / 2


def _corner_st(corner: int, inset: float) -> tuple[float, float]:
    s = inset if corner in (0, 3) else 1 - inset
    t = inset if corner in (0, 1) else 1 - inset
    return s, t


def find_ao_scene(url: str) -> AoScene:
    """Search real terrain (seed 'hello', around x = z = 0) over the API for an AoScene."""
    colors = {b.id: b.color for b in BLOCKS}
    opaque = {b.id for b in BLOCKS if b.render_class == RenderClass.OPAQUE}
    surface = httpx.get(f"{url}/v1/worlds/{SEED}/columns/16/16").json()["surface_height"]
    cy = math.floor(surface / 32)
    with httpx.Client(base_url=f"{url}/v1/worlds/{SEED}/chunks", timeout=30) as http:
        for cx, cz in ((0, 0), (1, 0), (0, 1), (-1, 0), (0, -1), (1, 1)):
            vox = {}
            for dy in (0, 1):
                r = http.get(f"/{cx}/{cy + dy}/{cz}/voxels", params={"padding": 0})
                vox[dy] = decode_voxels(r.content).blocks
            column = np.concatenate([vox[0], vox[1]], axis=1)  # [x, 0..63, z], local y from 32 cy
            origin = np.array([32 * cx, 32 * cy, 32 * cz], float)

            def clear(a: np.ndarray, b: np.ndarray, column: np.ndarray = column, origin: np.ndarray = origin) -> bool:
                for f in np.linspace(0.0, 1.0, 400)[1:]:  # skip the face point itself
                    p = np.floor(a + (b - a) * f - origin).astype(int)
                    if not (0 <= p[0] < 32 and 0 <= p[1] < 64 and 0 <= p[2] < 32) or column[p[0], p[1], p[2]]:
                        return False
                return True

            meshes = {ao: decode_mesh(http.get(f"/{cx}/{cy}/{cz}/mesh", params={"ao": ao}).content) for ao in (4, 3)}
            sub = meshes[4].opaque
            f = unpack_compact(sub.vertices)
            f3 = unpack_compact(meshes[3].opaque.vertices)
            n = len(sub)
            face = f["face"].reshape(n, 4)[:, 0]
            packed = f["ao_packed"].reshape(n, 4)[:, 0]
            block = f["block"].reshape(n, 4)[:, 0]
            xyz = np.stack([f["x"], f["y"], f["z"]], axis=1).reshape(n, 4, 3).astype(float)
            top = np.flatnonzero((face == 2) & np.isin(block, list(opaque)))
            lit = [q for q in top if packed[q] == 0xFF]

            # quads with an occluded corner where per-triangle interpolation would be visibly wrong at
            # the centre, the most discriminating first
            def diagonal_error(q: int, packed: np.ndarray = packed) -> float:
                return abs(_per_triangle_centre(int(packed[q])) - _bilinear(int(packed[q]), 0.5, 0.5))

            candidates = [q for q in top if min((int(packed[q]) >> (2 * i)) & 3 for i in range(4)) <= 1]
            candidates = sorted((q for q in candidates if diagonal_error(q) >= 0.03), key=diagonal_error, reverse=True)
            for q in candidates:
                levels = [(int(packed[q]) >> (2 * i)) & 3 for i in range(4)]
                corner = levels.index(min(levels))
                s, t = _corner_st(corner, 0.15)
                c0, c1, c3 = xyz[q, 0], xyz[q, 1], xyz[q, 3]
                dark = origin + c0 + (c1 - c0) * s + (c3 - c0) * t
                camera = dark + np.array([0.0, 7.0, 0.0])
                if not clear(dark, camera):
                    continue
                for q2 in lit:
                    centre = origin + xyz[q2].mean(axis=0)
                    d = np.abs(centre - dark)
                    if block[q2] != block[q] or d[1] != 0 or not 1.2 < d[0] + d[2] < 4 or not clear(centre, camera):
                        continue
                    # the same quad in the ao=3 mesh: same order of faces for the same voxels
                    assert f3["face"][4 * q] == 2 and (f3["x"][4 * q], f3["z"][4 * q]) == (f["x"][4 * q], f["z"][4 * q])
                    p3, p4 = int(f3["ao_packed"][4 * q]), int(packed[q])
                    mid = origin + xyz[q].mean(axis=0)
                    if not clear(mid, camera):
                        continue
                    return AoScene(
                        dark=tuple(dark), lit=tuple(centre), camera=tuple(camera),
                        dark_bilinear={"4": _bilinear(p4, s, t), "3": _bilinear(p3, s, t), "off": 1.0},
                        centre=tuple(mid),
                        centre_bilinear={"4": _bilinear(p4, 0.5, 0.5), "3": _bilinear(p3, 0.5, 0.5), "off": 1.0},
                        centre_per_triangle=_per_triangle_centre(p4),
                        color=colors[int(block[q])],
                    )  # fmt: skip
    raise AssertionError("no AO scene found near the origin of seed 'hello'")


def sample(img: np.ndarray, page: Any, point: tuple[float, float, float]) -> np.ndarray:
    """Mean sRGB bytes of the 3x3 pixels around the projection of a world point."""
    px, py, _ = page.evaluate("([x, y, z]) => window.viewerState.project(x, y, z)", list(point))
    i, j = round(py - 0.5), round(px - 0.5)
    assert 1 <= i < HEIGHT - 1 and 1 <= j < WIDTH - 1, (px, py)
    return np.asarray(img[i - 1 : i + 2, j - 1 : j + 2].reshape(-1, 3).mean(axis=0))


def test_ao_darkens_an_occluded_corner_and_off_removes_it(browser: Any, base_url: str) -> None:
    scene = find_ao_scene(base_url)
    cam = scene.camera
    # flat colours: the pixel bytes are predictable from the block colour alone
    view = {"x": cam[0], "y": cam[1], "z": cam[2], "yaw": 0, "pitch": -89.9, "radius": 1, "vradius": 1, "textures": 0}
    color = np.array(scene.color, float)
    results: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    runs = [("4", "compact", "culled"), ("off", "compact", "culled"), ("3", "compact", "culled"),
            ("4", "standard", "culled"), ("4", "compact", "greedy")]  # fmt: skip
    for ao, layout, mesher in runs:
        page = open_viewer(browser, base_url, **view, ao=ao, layout=layout, mesher=mesher)
        try:
            img = screenshot(page, f"viewer-ao-{ao}-{layout}-{mesher}")
            dark, lit = sample(img, page, scene.dark), sample(img, page, scene.lit)
            mid = sample(img, page, scene.centre)
        finally:
            page.close()
        results[ao, layout, mesher] = dark, lit, mid
        expected = color * scene.dark_bilinear[ao]
        print(f"ao={ao} {layout} {mesher}: dark {dark.round(1)} (expected {expected.round(1)}), lit {lit} ({color})")
        # the lit face shows the block colour exactly: top light 1.0, AO 1.0, no fog this close
        assert np.abs(lit - color).max() <= 3, (ao, layout, mesher, lit, color)
        # the dark point shows the documented curve, interpolated bilinearly over the quad (per cell)
        assert np.abs(dark - expected).max() <= 8, (ao, layout, mesher, dark, expected)
        expected_mid = color * scene.centre_bilinear[ao]
        print(
            f"    quad centre {mid.round(1)} (bilinear {expected_mid.round(1)}, per triangle would be "
            f"{(color * scene.centre_per_triangle).round(1)} with ao=4)"
        )
        assert np.abs(mid - expected_mid).max() <= 3, (ao, layout, mesher, mid, expected_mid)
    dark4, lit4, _ = results["4", "compact", "culled"]
    dark_off, lit_off, _ = results["off", "compact", "culled"]
    assert dark4.sum() < 0.85 * lit4.sum()  # AO visibly darkens the corner
    assert np.abs(dark_off - lit_off).max() <= 3  # and turning it off removes the difference
    # no diagonal artefact: the centre is the bilinear mean, not what the two triangles would give
    mid4 = results["4", "compact", "culled"][2]
    assert np.abs(mid4 - color * scene.centre_per_triangle).max() > 4, (mid4, scene.centre_per_triangle)
    if scene.dark_bilinear["3"] != scene.dark_bilinear["4"]:
        assert np.abs(results["3", "compact", "culled"][0] - dark4).max() > 3
    # the standard layout (float16 UV.w cast back to int) and greedy quads draw the same pixels
    for key in (("4", "standard", "culled"), ("4", "compact", "greedy")):
        assert np.abs(results[key][0] - dark4).max() <= 2, key


# ------------------------------------------------------------------------------------------ textures


def patch(img: np.ndarray, page: Any, point: tuple[float, float, float], half: int = 6) -> np.ndarray:
    """The (2 half + 1)^2 pixels around the projection of a world point, as rows of sRGB bytes."""
    px, py, _ = page.evaluate("([x, y, z]) => window.viewerState.project(x, y, z)", list(point))
    i, j = round(py - 0.5), round(px - 0.5)
    assert half <= i < HEIGHT - half and half <= j < WIDTH - half, (px, py)
    return img[i - half : i + half + 1, j - half : j + half + 1].reshape(-1, 3).astype(float)


def render_and_shoot(page: Any, name: str) -> np.ndarray:
    """Wait for a frame rendered after the last option change, then screenshot the canvas (panel hidden)."""
    n = page.evaluate("window.viewerState.renders")
    page.wait_for_function(f"window.viewerState.renders > {n}", timeout=30_000)
    page.evaluate("document.getElementById('panel').hidden = true")
    try:
        return screenshot(page, name)
    finally:
        page.evaluate("document.getElementById('panel').hidden = false")


def test_textures_show_and_the_panel_switches_to_flat_colours(browser: Any, base_url: str) -> None:
    scene = find_ao_scene(base_url)  # a fully lit top face, seen from straight above
    cam = scene.camera
    view = {"x": cam[0], "y": cam[1], "z": cam[2], "yaw": 0, "pitch": -89.9, "radius": 1, "vradius": 1}
    page = open_viewer(browser, base_url, **view, panel=1)
    try:
        assert page.evaluate("window.viewerState.tiles") >= 40
        box = page.locator("#textures")
        assert box.is_checked() and page.evaluate("window.viewerState.options.textures") is True  # the default
        shots = {}
        for name, click in (("textured", False), ("flat", True), ("textured-again", True)):
            if click:
                box.click()
            want = name != "flat"
            assert page.evaluate("window.viewerState.options.textures") is want
            shots[name] = patch(render_and_shoot(page, f"viewer-textures-{name}"), page, scene.lit)
        color = np.array(scene.color, float)
        spread = {k: float(v.std(axis=0).sum()) for k, v in shots.items()}
        print(f"textures: per-channel std summed inside a lit top face {spread}, block colour {color}")
        # textured: the tile's pixels vary inside one face; flat: one colour (AO 1.0, no fog this close)
        assert spread["textured"] > 6, spread
        assert spread["flat"] < 1.0, spread
        assert np.abs(shots["flat"].mean(axis=0) - color).max() <= 3, (shots["flat"].mean(axis=0), color)
        assert len({tuple(p) for p in shots["textured"].astype(int).tolist()}) >= 4
        # switching back draws the same textured pixels
        assert np.abs(shots["textured-again"] - shots["textured"]).max() <= 1
    finally:
        page.close()
    # the standard layout (face from the derivative normal) picks the same tile, the same texels
    page = open_viewer(browser, base_url, **view, layout="standard")
    try:
        standard = patch(screenshot(page, "viewer-textures-standard"), page, scene.lit)
    finally:
        page.close()
    assert np.abs(standard - shots["textured"]).max() <= 2
