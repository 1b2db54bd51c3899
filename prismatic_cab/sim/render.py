"""Vectorised first-person renderer (numpy only): a DDA ray caster over the block grid, billboard
sprites for mobs and dropped items, the crosshair, HUD (hotbar with counts, health) and GUI screens.

Geometry matches a 640x360 view at 70 degrees horizontal FOV; other sizes render the same view
stretched (as the model's 224x224 input is a resize of 640x360). HUD and GUI layers are cached
and redrawn only when what they show changes (the GUI panel is one dense rectangle); the walls are
reused while nothing they show has moved (e.g. while a screen is open).
"""

from __future__ import annotations

import math

import numpy as np

from prismatic_cab.data.vpt.cursor import draw_cursor
from prismatic_cab.sim import gui as G
from prismatic_cab.sim.items import BLOCKS, ITEM_COLORS, MOBS
from prismatic_cab.sim.mobs import FUSE_STEPS
from prismatic_cab.sim.textures import DIGIT_MASKS, TEX, block_textures, crack_masks
from prismatic_cab.sim.world import EYE_HEIGHT

FOV = 70.0
MAX_DIST = 24.0
_LEVELS = 16              # quantised distance shading, baked into the texture table
SKY_TOP, SKY_BOTTOM = np.array([110, 160, 230.0]), np.array([180, 210, 245.0])
GRASS_NEAR, GRASS_FAR = np.array([80, 150, 60.0]), np.array([120, 170, 100.0])


def pack(rgb) -> np.ndarray:
    """RGB (..., 3) uint8 -> one uint32 per pixel (bytes r, g, b, 255), so gathers move 4-byte scalars."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    return rgb[..., 0] | (rgb[..., 1] << 8) | (rgb[..., 2] << 16) | np.uint32(255 << 24)


class Renderer:
    def __init__(self, width: int, height: int) -> None:
        self.w, self.h = width, height
        self.fx = (width / 2) / math.tan(math.radians(FOV / 2))
        self.fy = self.fx * (height / width) / (360 / 640)   # same view as 640x360, stretched
        self.cols = np.arange(width)
        self.camera_x = (2 * (self.cols + 0.5) / width - 1) * math.tan(math.radians(FOV / 2))
        tex = block_textures()
        cracks = crack_masks()
        base = tex.shape[0]
        self._crack_base = base
        # extra "block ids": each block's texture at each of the 10 crack stages (id = base + stage*base + block)
        cracked = [np.where(cracks[k][..., None], (tex[b] * 0.35).astype(np.uint8), tex[b])
                   for k in range(10) for b in range(base)]
        self._nblocks = base * 11
        tex = np.concatenate([tex, np.stack(cracked)])
        levels = np.linspace(0, 1, _LEVELS)[:, None, None, None, None]
        self.tex_shaded = pack((tex[None].astype(np.float32) * levels).astype(np.uint8).reshape(-1, 3))
        self._k3 = np.arange(int(MAX_DIST) + 2)[None, None, :]
        self._k3_plus1 = self._k3 + 1
        # a ray's direction vector is up to |(1, camera_x)| long, so crossings within MAX_DIST + 1 reach this far
        self._pad = int(math.ceil((MAX_DIST + 1) * math.hypot(1.0, float(np.abs(self.camera_x).max())))) + 2
        self._grid_src, self._grid_pad = None, None
        self.rows = np.arange(height)[:, None]
        self.rows_f32 = self.rows.astype(np.float32)
        span = 3 * height
        t = np.linspace(0, 1, span)[:, None]
        sky = SKY_TOP * (1 - t) + SKY_BOTTOM * t
        ground = GRASS_FAR * (1 - t) + GRASS_NEAR * t
        self._bg = pack(np.concatenate([sky, ground]).astype(np.uint8))  # horizon at index span
        self._span = span
        self._hud_key, self._hud = None, None
        self._gui_key, self._gui = None, None
        self._walls_key, self._walls_canvas, self._walls_depth = None, None, None
        self._grid_version = 0

    # --- scene -----------------------------------------------------------------------------------
    def render(self, env, cursor: bool = True) -> np.ndarray:
        p = self.player = env.player
        horizon = self.h / 2 - math.tan(math.radians(p.pitch)) * self.fy + (2 if p.jump else 0) * self.h / 90
        self._padded(env.grid)
        key = (p.x, p.z, p.yaw, horizon, env.mining, self._grid_version)
        if key == self._walls_key:  # nothing that the walls show moved (e.g. a GUI is open): reuse them
            canvas, depth = self._walls_canvas.copy(), self._walls_depth
        else:
            start = int(np.clip(self._span - round(horizon), 0, 2 * self._span - self.h))
            canvas = np.empty((self.h, self.w), dtype=np.uint32)
            canvas[:] = self._bg[start:start + self.h][:, None]
            depth = self._walls(canvas, env, horizon)
            if env.gui is not None:  # the player stands still while a screen is open: worth keeping
                self._walls_key, self._walls_canvas, self._walls_depth = key, canvas.copy(), depth
        self._sprites(canvas, env, horizon, depth)
        self._crosshair(canvas)
        idx, values = self._hud_layer(env)
        canvas.reshape(-1)[idx] = values
        if env.gui is not None:
            rows, cols, block = self._gui_layer(env)
            canvas[rows, cols] = block
        rgba = canvas.view(np.uint8).reshape(self.h, self.w, 4)
        img = np.empty((self.h, self.w, 3), np.uint8)
        for c in range(3):  # per-channel copies are ~5x faster than one strided (h, w, 3) copy
            img[..., c] = rgba[..., c]
        if env.gui is not None and cursor:
            draw_cursor(img, env.gui.cursor[0], env.gui.cursor[1], source_size=(640, 360))
        return img

    def _padded(self, grid: np.ndarray) -> np.ndarray:
        """The grid with a bedrock margin wide enough for every crossing of a MAX_DIST ray (flat), cached."""
        if self._grid_src is None or not np.array_equal(self._grid_src, grid):
            self._grid_src = grid.copy()
            self._grid_version += 1
            self._grid_pad = np.pad(grid, self._pad, constant_values=grid[0, 0]).reshape(-1)
            side = grid.shape[1] + 2 * self._pad   # flat = i * side + j; "along" is i for x-crossings
            self._mult_along = np.array([side, 1])[None, :, None]
            self._mult_cross = np.array([1, side])[None, :, None]
        return self._grid_pad

    def _walls(self, img: np.ndarray, env, horizon: float) -> np.ndarray:
        """Cast all columns at once: every grid-line crossing of every ray is tested in one gather.

        Arrays are (W, 2, K): column, which lines are crossed (x = const, z = const), k-th crossing.
        """
        p = self.player
        gpad, P = self._padded(env.grid), self._pad
        side = env.grid.shape[1] + 2 * P
        yaw = math.radians(p.yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        dirs = np.empty((self.w, 2))
        dirs[:, 0] = c - s * self.camera_x
        dirs[:, 1] = s + c * self.camera_x
        pos = np.array([p.x, p.z])
        base = np.floor(pos)
        k = self._k3
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.abs(1.0 / dirs)
            forward = dirs > 0
            first = np.where(forward, base + 1 - pos, pos - base) * inv
        first[np.isnan(first)] = np.inf  # on a grid line and parallel to it (0 * inf): never crosses one
        dist = first[:, :, None] + k * inv[:, :, None]
        along = np.where(forward, 1, -1)[:, :, None] * self._k3_plus1 + (base.astype(np.intp) + P)[None, :, None]
        # the crossed line's other coordinate, shifted by P so that truncation is floor (all positive)
        cross = (pos[::-1] + P)[None, :, None] + dirs[:, ::-1, None] * np.minimum(dist, MAX_DIST + 1)
        flat = along * self._mult_along + cross.astype(np.intp) * self._mult_cross
        cells = gpad[flat]
        dist = np.where(cells > 0, dist, np.inf).reshape(self.w, -1)
        first = dist.argmin(1)  # the nearest solid crossing; a hit only if nearer than MAX_DIST
        cols = self.cols
        d = dist[cols, first]
        hit = d < MAX_DIST
        d = np.where(hit, d, MAX_DIST)
        block = np.where(hit, cells.reshape(self.w, -1)[cols, first], 0).astype(np.int64)
        z_side = first >= k.shape[2]
        hit_flat = flat.reshape(self.w, -1)[cols, first]
        self.hit_cell = (hit_flat // side - P, hit_flat % side - P)
        dx, dz = dirs[:, 0], dirs[:, 1]
        hx, hz = p.x + dx * d, p.z + dz * d
        u = ((np.where(z_side, hx, hz) % 1.0) * TEX).astype(np.int64).clip(0, TEX - 1)
        scale = self.fy / np.maximum(d, 1e-3)
        top = horizon - (1 - EYE_HEIGHT) * scale
        bottom = horizon + EYE_HEIGHT * scale
        if not hit.any():
            return d
        lo = int(max(0, math.floor(top[hit].min())))
        hi = int(min(self.h, math.ceil(bottom[hit].max())))
        if lo >= hi:
            return np.where(hit, d, MAX_DIST)
        level = (np.clip(1.15 - d / MAX_DIST, 0.35, 1.0) * np.where(z_side, 0.8, 1.0) * (_LEVELS - 1)).astype(np.int64)
        mining_cell, progress = env.mining
        if mining_cell is not None:  # cracks on the block being mined: anticipatory evidence
            hardness = BLOCKS[int(env.grid[mining_cell])].hardness
            stage = min(9, int(progress / max(hardness, 1) * 10))
            on_target = (self.hit_cell[0] == mining_cell[0]) & (self.hit_cell[1] == mining_cell[1]) & hit
            block = np.where(on_target, self._crack_base * (stage + 1) + block, block)
        # per pixel: texel row v = trunc((row - top) * TEX / height) in float32/int32, in place; columns
        # without a hit get a far-away top so that v < 0 there (outside); the unsigned view tests 0 <= v < TEX
        col_top = np.where(hit, top, 1e6).astype(np.float32)
        v = self.rows_f32[lo:hi] - col_top
        v *= (TEX / np.maximum(bottom - top, 1e-6)).astype(np.float32)
        v = v.astype(np.int32)
        inside = v.view(np.uint32) < TEX
        v &= TEX - 1
        v *= TEX
        v += (((level * self._nblocks + block) * TEX) * TEX + u).astype(np.int32)
        np.copyto(img[lo:hi], self.tex_shaded[v], where=inside)
        return np.where(hit, d, MAX_DIST)

    def _sprites(self, img: np.ndarray, env, horizon: float, depth: np.ndarray) -> None:
        p = self.player
        yaw = math.radians(p.yaw)
        fwd, right = (math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))
        things = [(m.x, m.z, MOBS[m.kind].width * (1 + 0.25 * m.fuse / FUSE_STEPS), MOBS[m.kind].height,
                   _mob_color(m), 0.0, m) for m in env.mobs]
        things += [(a.x, a.z, 0.12, 0.06, ITEM_COLORS["arrow"], 0.42, None) for a in env.arrows]
        things += [(it.x, it.z, 0.3, 0.3, ITEM_COLORS.get(it.item, (200, 200, 200)),
                    0.25 + 0.35 * math.exp(-it.age / 4) * abs(math.sin(it.age / 2)), None) for it in env.items]
        order = sorted(things, key=lambda s: -((s[0] - p.x) ** 2 + (s[1] - p.z) ** 2))
        for sx, sz, width, height, color, lift, mob in order:
            rx, rz = sx - p.x, sz - p.z
            forward = rx * fwd[0] + rz * fwd[1]
            if forward < 0.2:
                continue
            lateral = rx * right[0] + rz * right[1]
            cx = self.w / 2 + lateral / forward * self.fx
            half = width / 2 / forward * self.fx
            x0, x1 = int(max(0, cx - half)), int(min(self.w, cx + half))
            if x0 >= x1:
                continue
            scale = self.fy / forward
            y1 = int(min(self.h, horizon + (EYE_HEIGHT - lift) * scale))
            y0 = int(max(0, horizon + (EYE_HEIGHT - lift - height) * scale))
            if y0 >= y1:
                continue
            visible = depth[x0:x1] > forward
            if not visible.any():
                continue
            block = img[y0:y1, x0:x1]
            block[:, visible] = pack(color)
            if mob is not None:  # a darker head on top, facing the viewer
                head = max(1, (y1 - y0) // 4)
                block[:head, visible] = pack((np.array(color) * 0.6).astype(np.uint8))

    def _crosshair(self, img: np.ndarray) -> None:
        cx, cy = self.w // 2, self.h // 2
        s = max(2, self.w // 80)
        img[cy, cx - s:cx + s + 1] = 0xFFFFFFFF
        img[cy - s:cy + s + 1, cx] = 0xFFFFFFFF

    # --- cached 2-D layers (RGBA in frame pixels) ------------------------------------------------
    def _sparse(self, rgb: np.ndarray, mask: np.ndarray, y0: int) -> tuple[np.ndarray, np.ndarray]:
        """A drawn layer as (flat pixel indices, packed colours) for a cheap per-frame blit."""
        ys, xs = np.nonzero(mask)
        return (ys + y0) * self.w + xs, pack(rgb[ys, xs])

    def _px(self, x: float, y: float) -> tuple[int, int]:
        """Recorder screen pixels (1280x720) -> frame pixels."""
        return int(x * self.w / G.SCREEN[0]), int(y * self.h / G.SCREEN[1])

    def _box(self, rgb, mask, rect, color, y_offset=0) -> None:
        (x0, y0), (x1, y1) = self._px(rect[0], rect[1]), self._px(rect[2], rect[3])
        rgb[y0 - y_offset:y1 - y_offset, x0:x1] = color
        mask[y0 - y_offset:y1 - y_offset, x0:x1] = True

    def _number(self, rgb, mask, n: int, x: float, y: float, y_offset=0, color=(255, 255, 255)) -> None:
        size = max(1, self.h // 180)
        px, py = self._px(x, y)
        for k, ch in enumerate(str(n)):
            glyph = np.kron(DIGIT_MASKS[int(ch)], np.ones((size, size), dtype=bool))
            gx = px + k * 4 * size
            sub = (slice(py - y_offset, py - y_offset + glyph.shape[0]), slice(gx, gx + glyph.shape[1]))
            target = rgb[sub]
            glyph = glyph[: target.shape[0], : target.shape[1]]  # clipped at the frame edge
            target[: glyph.shape[0], : glyph.shape[1]][glyph] = color
            mask[sub][: glyph.shape[0], : glyph.shape[1]][glyph] = True

    def _hud_layer(self, env):
        inv, p = env.player.inventory, env.player
        key = (tuple(sorted(inv.items())), p.health, p.hotbar)
        if key == self._hud_key:
            return self._hud
        y_top = self._px(0, 600)[1]
        rgb = np.zeros((self.h - y_top, self.w, 3), np.uint8)
        mask = np.zeros(rgb.shape[:2], bool)
        items = sorted(inv.items())[:9]
        for k in range(9):
            x0 = 370 + k * 60
            self._box(rgb, mask, (x0, 650, x0 + 56, 706), (200, 200, 200) if k == p.hotbar else (90, 90, 90), y_top)
            self._box(rgb, mask, (x0 + 4, 654, x0 + 52, 702), (40, 40, 40), y_top)
            if k < len(items):
                item, n = items[k]
                self._box(rgb, mask, (x0 + 12, 660, x0 + 44, 692), ITEM_COLORS.get(item, (200, 200, 200)), y_top)
                self._number(rgb, mask, n, x0 + 30, 684, y_top)
        for k in range(10):
            color = (220, 30, 30) if p.health >= 2 * (k + 1) else (120, 60, 60) if p.health > 2 * k else (40, 20, 20)
            self._box(rgb, mask, (370 + k * 26, 614, 370 + k * 26 + 20, 634), color, y_top)
        self._hud_key, self._hud = key, self._sparse(rgb, mask, y_top)
        return self._hud

    def _gui_layer(self, env):
        g = env.gui
        furnace = env.furnaces.get(g.furnace_cell) if g.furnace_cell else None
        fkey = (furnace.input, furnace.fuel, furnace.output, furnace.progress // 4) if furnace else None
        key = (g.screen, tuple(sorted(env.player.inventory.items())), fkey)
        if key == self._gui_key:
            return self._gui
        rgb = np.zeros((self.h, self.w, 3), np.uint8)
        mask = np.zeros((self.h, self.w), bool)
        self._box(rgb, mask, G.PANEL, (198, 198, 198))
        inv = env.player.inventory
        if g.screen in ("inventory", "table"):
            for i, recipe in enumerate(G.recipes_for(g.screen)):
                ok = all(inv.get(it, 0) >= n for it, n in recipe.inputs)
                rect = G.button_rect(i)
                self._box(rgb, mask, rect, (150, 170, 150) if ok else (150, 150, 150))
                self._box(rgb, mask, (rect[0] + 8, rect[1] + 8, rect[0] + 44, rect[3] - 8),
                          ITEM_COLORS.get(recipe.output, (200, 200, 200)))
                self._number(rgb, mask, recipe.count, rect[0] + 60, rect[1] + 20)
        else:
            for name, rect in G.SLOTS.items():
                self._box(rgb, mask, rect, (139, 139, 139))
                content = getattr(furnace, name)
                if content:
                    self._box(rgb, mask, (rect[0] + 12, rect[1] + 12, rect[2] - 12, rect[3] - 12),
                              ITEM_COLORS.get(content[0], (200, 200, 200)))
                    self._number(rgb, mask, content[1], rect[2] - 30, rect[3] - 24)
            done = furnace.progress / 24
            self._box(rgb, mask, (500, 280, 500 + int(120 * done) + 1, 300), (255, 255, 255))
            if furnace.burn_left > 0 or furnace.fuel:
                self._box(rgb, mask, (420, 270, 460, 310), (255, 140, 0))
        x0, y0, s = G.INVENTORY_GRID
        for k, (item, n) in enumerate(sorted(inv.items())[:27]):
            r, c = divmod(k, 9)
            rect = (x0 + c * s, y0 + r * s, x0 + c * s + s - 6, y0 + r * s + s - 6)
            self._box(rgb, mask, rect, (139, 139, 139))
            icon = (rect[0] + 8, rect[1] + 8, rect[2] - 8, rect[3] - 8)
            self._box(rgb, mask, icon, ITEM_COLORS.get(item, (200, 200, 200)))
            self._number(rgb, mask, n, rect[2] - 22, rect[3] - 16)
        (x0, y0), (x1, y1) = self._px(G.PANEL[0], G.PANEL[1]), self._px(G.PANEL[2], G.PANEL[3])
        assert mask[y0:y1, x0:x1].all() and mask.sum() == (y1 - y0) * (x1 - x0), "GUI drawn outside its panel"
        self._gui_key, self._gui = key, (slice(y0, y1), slice(x0, x1), pack(rgb[y0:y1, x0:x1]))
        return self._gui


def _mob_color(mob) -> tuple[int, int, int]:
    """Red while hurt; a creeper with a burning fuse flashes white, faster as the fuse runs out."""
    if mob.hurt:
        return (255, 80, 80)
    if mob.fuse and (mob.fuse * (1 + mob.fuse // 10)) // 4 % 2 == 0:
        return (250, 250, 250)
    return MOBS[mob.kind].rgb
