"""Folding the terms of thesis §4.3 into per-element coefficients of the Euler update.

The update of each population is a handful of in-place ufuncs on coefficients folded
from Table 4.1's terms (``a = 1 − dt·decay − cnt·Dd``, ``dt·G/L``, ``dt·D``, the
transfers and suppressions ``dt·P``, ``dt·S``), in the deviation form of
:mod:`core.model.simulation` (M and N stored as deviations from M0, N0). The
coefficients of F and B are computed only on the boxes that are stepped
(:meth:`CoefficientFolder.ensure`), block by block, so a spatially correlated term
(thesis §4.4) is drawn where lesions are, not over the whole grid.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..fields import CorrelatedTerm
from ..params import ModelParams
from .layout import F32, FIELDS, as_f32, is_nonzero, padded
from .state import ROUTES, Coefficients

__all__ = ["CoefficientFolder", "LAZY_TERMS"]

# Correlated terms drawn lazily, window by window (the own terms of F and B, which no
# whole-grid check reads; see CoefficientFolder._lazy_own_terms), and the edge of a fill block.
LAZY_TERMS = ("G_f", "L_f", "D_f", "G_b", "L_b", "D_b")
_FILL = 32
_AHEAD = 1    # blocks computed ahead around a box (see ensure)
_WHOLE = 4.0  # a fill whose noise costs 1/_WHOLE of the rest of the grid's takes the rest (ensure)


class CoefficientFolder:
    """Folds a job's sampled terms into :class:`.state.Coefficients` (thesis §4.3).

    ``on``: the populations that are stepped; ``events_fixed``: the sparse mutation
    events drawn once, ``{term: (flat indices, amounts)}`` (Table 4.1: "1 in K cells
    receives U(a, b)"). :meth:`build` folds the term values (scalars, arrays or
    :class:`core.model.fields.CorrelatedTerm`) for one sub-step ``dt``; coefficients of
    correlated F and B terms are left to :meth:`ensure`, box by box.
    """

    def __init__(self, params: ModelParams, shape: tuple[int, int], mask: np.ndarray | None, dt: float,
                 on: Mapping[str, bool], events_fixed: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
        self.params, self.shape, self.mask, self.dt_sub = params, shape, mask, dt
        self.on, self._events_fixed = dict(on), dict(events_fixed)
        self._lazy: dict = {}
        self._filled = None

    @property
    def filled_fraction(self) -> float:
        """Fraction of the grid whose lazily folded coefficients are computed (1 when none
        are lazy: everything was folded on the whole grid)."""
        return 1.0 if self._filled is None else float(self._filled.mean())

    def build(self, vals: Mapping[str, object]) -> Coefficients:
        """Fold the term values ``vals`` (one per name of Table 4.1) into coefficients."""
        p, v, mask, dt = self.params, vals, self.mask, self.dt_sub
        H, W = self.shape
        shp = self.shape
        on = self.on
        self_a, diff = self._diffusion(v)
        cap = lambda x: np.minimum(x * dt, 1.0) if isinstance(x, np.ndarray) else min(x * dt, 1.0)
        cnb, cnf, cnw, cfb, cwb = (cap(v[n]) for n in ("P_nb", "P_nf", "P_nw", "P_fb", "P_wb"))
        s = {n: v[n] * dt for n in ("S_bn", "S_fn", "S_wn", "S_bw", "S_fw", "S_nw", "S_bf", "S_nf",
                                    "S_wf", "S_fb", "S_nb", "S_wb")}
        P = lambda x, out: padded(as_f32(x), mask, out, shp)
        co = {}
        # M (deviation m = M − M0): m' = a m + D-term + dt·E (n + F) + dt (E N0 − P_md M0)
        kM = self._snap((v["E"] * p.N0 - v["P_md"] * p.M0) * dt, v["E"] * p.N0 * dt)
        co["M"] = {"a": P(self_a["M"] - v["P_md"] * dt, 1.0), "e": P(v["E"] * dt, 0.0),
                   "k": P(kM, 0.0) if is_nonzero(kM) else None, "gl": None, "cpl": [], "diff": diff["M"]}
        # N (deviation n = N − N0): n' = a n + D-term − Σ dt S_yn Y − dt ΣP N0
        outN = cnb + cnf + cnw
        kN = self._snap(-outN * p.N0, p.N0)
        co["N"] = {"a": P(self_a["N"] - outN, 1.0), "k": P(kN, 0.0) if is_nonzero(kN) else None,
                   "gl": None, "diff": diff["N"],
                   "cpl": [(y, P(-s[f"S_{y.lower()}n"], 0.0)) for y in ("B", "F", "W")
                           if on[y] and is_nonzero(s[f"S_{y.lower()}n"])]}
        # W, F, B: X' = X·(a + dt G − dt (G/L) X) + D-term + Σ coupling·Y  ("Nl" = N itself)
        self._own = {"W": (v["D_w"], cwb, 0.0, 1.0), "F": (v["D_f"], cfb, v["G_f"], v["L_f"]),
                     "B": (v["D_b"], 0.0, v["G_b"], v["L_b"])}
        self._grows = {k: is_nonzero(o[2]) for k, o in self._own.items()}   # (decided on the whole grid)
        self._self_a = self_a
        self._lazy, self._filled = {}, None

        def pop(k, cpl):
            if on[k] and k != "W" and any(isinstance(x, (CorrelatedTerm, np.ndarray)) for x in self._own[k]):
                a, gl, Dd = self._lazy_own_terms(k)    # filled where boxes are (ensure)
            else:
                a, gl, Dd = self._own_terms(k, (0, H, 0, W))
                a = P(a, 1.0)
                gl = None if gl is None else P(gl, 0.0)
                if Dd is not None:
                    Dd = padded(Dd if mask is None else np.where(mask, Dd, 0), mask, 0.0, shp)
            return {"a": a, "gl": gl, "k": None, "diff": ("lit", Dd) if diff[k] == "own" else diff[k],
                    "cpl": [(y, P(q, 0.0)) for y, q in cpl if is_nonzero(q) and (y == "Nl" or on[y])]}
        co["W"] = pop("W", [("Nl", cnw - s["S_nw"]), ("B", -s["S_bw"]), ("F", -s["S_fw"])])
        co["F"] = pop("F", [("Nl", cnf - s["S_nf"]), ("B", -s["S_bf"]), ("W", -s["S_wf"])])
        co["B"] = pop("B", [("Nl", cnb - s["S_nb"]), ("F", cfb - s["S_fb"]), ("W", cwb - s["S_wb"])])
        fields = {k: c for k, c in co.items() if on[k]}
        clamp, lower, need_nl = self._clamps(co, fields)
        forced, events_step = self._forced_and_events(fields)
        return Coefficients(fields=fields, clamp=clamp, lower=lower, need_nl=need_nl, forced=forced,
                            events_step=events_step)

    def _diffusion(self, v) -> tuple[dict, dict]:
        """Per field, the own factor left by diffusion (1 − cnt·dt·D, or 1 − Σ faces) and the
        diffusion term: None, ("lit", dt·D), ("cons", face weights), or "own" (W, F, B with
        literal diffusion: folded window by window in :meth:`_own_terms`). ``cnt`` is the
        stencil weight of each element (fewer neighbours at a mask's edge)."""
        p, mask, dt = self.params, self.mask, self.dt_sub
        H, W = self.shape
        shp = self.shape
        lap9 = p.laplacian == "9-point"
        if mask is None:
            cnt = 20.0 if lap9 else 4.0
        else:
            mp = np.zeros((H + 2, W + 2), F32)
            mp[1:-1, 1:-1] = mask
            e = mp[:-2, 1:-1] + mp[2:, 1:-1] + mp[1:-1, :-2] + mp[1:-1, 2:]
            if lap9:
                e = 4 * e + mp[:-2, :-2] + mp[:-2, 2:] + mp[2:, :-2] + mp[2:, 2:]
            cnt = (e * mask).astype(F32)
        scale = dt / 6.0 if lap9 else dt
        conservative = p.diffusion_form == "conservative"
        self_a, diff = {}, {}
        self._cnt, self._scale = cnt, scale
        for k, dname in zip(FIELDS, ("D_m", "D_n", "D_w", "D_f", "D_b")):
            D = v[dname]
            if not is_nonzero(D):
                diff[k], self_a[k] = None, 1.0
            elif conservative and isinstance(D, np.ndarray):
                faces = self._faces(D, scale, lap9)
                diff[k] = ("cons", [(dr, dc, padded(f, mask, 0.0, shp)) for dr, dc, f in faces])
                self_a[k] = 1.0 - sum(f for _, _, f in faces)
            elif k in ("W", "F", "B"):
                diff[k], self_a[k] = "own", None      # folded in _own_terms (window by window)
            else:
                Dd = as_f32(D * scale)
                diff[k] = ("lit", padded(Dd if mask is None else np.where(mask, Dd, 0), mask, 0.0, shp))
                self_a[k] = 1.0 - Dd * cnt
        return self_a, diff

    def _clamps(self, co: dict, fields: dict) -> tuple[dict, dict, bool]:
        """Which fields need the non-negativity clamp, at which deviation (the value 0), and
        whether any coupling reads N itself ("Nl")."""
        p = self.params
        # M and W need no clamp when every coefficient is non-negative.
        nonneg = lambda x: bool(np.all(np.asarray(x) >= 0))
        mco = co["M"]
        m_pos = mco["k"] is None and nonneg(mco["a"]) and nonneg(mco["e"]) and \
            (mco["diff"] is None or mco["diff"][0] == "lit" or all(nonneg(f) for _, _, f in mco["diff"][1]))
        clamp = {"M": not m_pos, "N": True, "F": True, "B": True,
                 "W": "W" in fields and (bool(np.any(np.asarray(co["W"]["a"]) < 0)) or
                                         any(bool(np.any(np.asarray(q) < 0)) for _, q in co["W"]["cpl"]))}
        lower = {"M": F32(-p.M0), "N": F32(-p.N0), "W": F32(0), "F": F32(0), "B": F32(0)}
        need_nl = any(y == "Nl" for k, c in fields.items() for y, _ in c["cpl"])
        return clamp, lower, need_nl

    def _forced_and_events(self, fields: dict) -> tuple[np.ndarray, list]:
        """The elements where healthy skin is not a fixed point (always stepped: constant
        terms, sources from N, fixed mutation events) and the fixed events of every sub-step."""
        p, mask, dt, on = self.params, self.mask, self.dt_sub, self.on
        forced = np.zeros(self.shape, bool)
        inner = lambda x: np.asarray(x)[1:-1, 1:-1] if isinstance(x, np.ndarray) else np.asarray(x)
        for k in ("M", "N"):
            if k in fields and fields[k]["k"] is not None:
                forced |= inner(fields[k]["k"]) != 0
        for k in ("W", "F", "B"):
            for y, q in fields.get(k, {"cpl": []})["cpl"]:
                if y == "Nl":
                    forced |= inner(q) * p.N0 > 0
        events_step: list[tuple[str, np.ndarray, np.ndarray]] = []
        for name, (idx, val) in self._events_fixed.items():
            src, dst = ROUTES[name]
            keep = val > 0
            if mask is not None:
                keep &= mask.reshape(-1)[idx]
            if on[src] and on[dst] and keep.any():
                forced.reshape(-1)[idx[keep]] = True
                events_step.append((name, idx[keep], np.minimum(val[keep] * dt, 1.0).astype(F32)))
        if mask is not None:
            forced &= mask
        return forced, events_step

    def _own_terms(self, k: str, win: tuple[int, int, int, int], probe: bool = False) -> tuple:
        """Own-population coefficients of W, F or B on the elements ``win`` = (r0, r1, c0, c1).

        (a, gl, Dd), unpadded: a = 1 − dt·decay + dt·G − cnt·Dd, gl = dt·G/L and the
        literal diffusion weight Dd = dt·D (thesis §4.3, the logistic growth
        X·G·(1 − X/L), the loss X·P and D∇²X folded, see docs/model.md). Every
        operation is elementwise, so a window gives the same bits as the whole grid.
        ``probe``: a correlated term counts as an array of ones (only which results are
        arrays is wanted, not their values: no correlated field is drawn).
        """
        r0, r1, c0, c1 = win
        D, decay, G, L = (np.ones((r1 - r0, c1 - c0), F32) if probe and isinstance(x, CorrelatedTerm)
                          else x.window(r0, r1, c0, c1) if isinstance(x, CorrelatedTerm)
                          else x[r0:r1, c0:c1] if isinstance(x, np.ndarray) else x for x in self._own[k])
        dt, cnt = self.dt_sub, self._cnt
        if isinstance(cnt, np.ndarray):
            cnt = cnt[r0:r1, c0:c1]
        Dd = None
        if self._self_a[k] is not None:            # conservative (faces) or no diffusion
            sa = self._self_a[k]
            sa = sa[r0:r1, c0:c1] if isinstance(sa, np.ndarray) else sa
        else:
            Dd = as_f32(D * self._scale)
            sa = 1.0 - Dd * cnt
        g = self._grows[k]
        a = as_f32(sa - decay + (G * dt if g else 0.0))
        gl = as_f32(G * dt / L) if g else None
        return a, gl, Dd

    def _lazy_own_terms(self, k: str) -> tuple:
        """Padded coefficient arrays of ``k`` whose interiors are computed only where a box
        is stepped (:meth:`ensure`): a correlated term (thesis §4.4) is
        drawn where lesions are, not over the whole grid (issue #3, cost follows lesions)."""
        H, W = self.shape
        probe = self._own_terms(k, (0, 1, 0, 1), probe=True)   # which are arrays, not values
        out = []
        for x, outside in zip(probe, (1.0, 0.0, 0.0)):
            # an array wherever _padded makes one: per-element values, or a mask (whose
            # outside elements take ``outside``, so that they keep their state)
            if x is not None and (isinstance(x, np.ndarray) or self.mask is not None):
                a = np.empty((H + 2, W + 2), F32)   # pages are touched only where filled
                self._lazy.setdefault(k, []).append((len(out), a, outside))
                x = a
            out.append(x)
        if self._filled is None:
            self._filled = np.zeros((-(-H // _FILL), -(-W // _FILL)), bool)
        return tuple(out)

    def ensure(self, box: tuple[int, int, int, int]) -> None:
        """Compute the lazy coefficients on ``box`` and the element around it (see
        :meth:`_lazy_own_terms`), before a patch of ``box`` reads them; blocks of
        _FILL² elements, each computed once."""
        if not self._lazy:
            return
        H, W = self.shape
        r0, r1, c0, c1 = box
        t0, t1 = max(r0 - 1, 0) // _FILL, -(-min(r1 + 1, H) // _FILL)
        u0, u1 = max(c0 - 1, 0) // _FILL, -(-min(c1 + 1, W) // _FILL)
        todo = ~self._filled[t0:t1, u0:u1]
        if not todo.any():
            return
        # a growing lesion's box comes back for the blocks next to it: compute them now,
        # in the same few hundred ufunc calls (their cost), instead of one fill per growth;
        # half the box's extent ahead on each side, so that a box growing to n blocks
        # across is filled in about log2(n) windows, not n
        ar, ac = max(_AHEAD, (t1 - t0) // 2), max(_AHEAD, (u1 - u0) // 2)
        t0, u0 = max(t0 - ar, 0), max(u0 - ac, 0)
        t1, u1 = min(t1 + ar, self._filled.shape[0]), min(u1 + ac, self._filled.shape[1])
        todo = ~self._filled[t0:t1, u0:u1]
        rows, cols = np.flatnonzero(todo.any(axis=1)), np.flatnonzero(todo.any(axis=0))
        t0, t1, u0, u1 = t0 + rows[0], t0 + rows[-1] + 1, u0 + cols[0], u0 + cols[-1] + 1
        # A window of a correlated field costs its area plus the noise margin 2R of the
        # smoothing on each axis, and a later window recomputes the blocks it spans: a
        # growing lesion on a grid sized for it (the surface pipeline's patches) drew its
        # field 3-4 times over in growing windows. When this fill costs at least 1/_WHOLE
        # of filling every block left, fill those at once (same values: windows give the
        # bits of the whole field).
        m = 2 * self._noise_margin()
        left = ~self._filled
        lr, lc = np.flatnonzero(left.any(axis=1)), np.flatnonzero(left.any(axis=0))
        rest = (min((lr[-1] + 1) * _FILL, H) - lr[0] * _FILL + m) * (min((lc[-1] + 1) * _FILL, W) - lc[0] * _FILL + m)
        here = (min(t1 * _FILL, H) - t0 * _FILL + m) * (min(u1 * _FILL, W) - u0 * _FILL + m)
        if _WHOLE * here >= rest:
            t0, t1, u0, u1 = lr[0], lr[-1] + 1, lc[0], lc[-1] + 1
        win = (t0 * _FILL, min(t1 * _FILL, H), u0 * _FILL, min(u1 * _FILL, W))
        wr0, wr1, wc0, wc1 = win
        outside = None if self.mask is None else ~self.mask[wr0:wr1, wc0:wc1]
        for k, arrays in self._lazy.items():
            vals = self._own_terms(k, win)
            for i, a, out in arrays:
                dst = a[wr0 + 1:wr1 + 1, wc0 + 1:wc1 + 1]
                dst[...] = vals[i]
                if outside is not None:
                    dst[outside] = out
                # the pad ring next to the window holds ``out`` (as _padded makes it)
                if wr0 == 0:
                    a[0, wc0:wc1 + 2] = out
                if wr1 == H:
                    a[H + 1, wc0:wc1 + 2] = out
                if wc0 == 0:
                    a[wr0:wr1 + 2, 0] = out
                if wc1 == W:
                    a[wr0:wr1 + 2, W + 1] = out
        self._filled[t0:t1, u0:u1] = True

    def _noise_margin(self) -> int:
        """The largest smoothing half-width R (lattice cells) of the lazily drawn fields."""
        return max([n.R for term in self._own.values() for x in term if isinstance(x, CorrelatedTerm)
                    for n in x.noise] or [0])

    @staticmethod
    def _snap(x, scale):
        """Rounding-level residues of an equilibrium (|x| ≤ 1e-6·scale) are exactly 0."""
        tol = 1e-6 * np.abs(scale)
        if isinstance(x, np.ndarray):
            return np.where(np.abs(x) <= tol, 0.0, x).astype(F32)
        return 0.0 if abs(x) <= tol else float(x)

    def _faces(self, D, scale, lap9):
        """Face weights dt·(D_i + D_j)/2 of the conservative form ∇·(D∇X)."""
        dirs = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)]
        if lap9:
            dirs = [(dr, dc, 4.0) for dr, dc, _ in dirs] + \
                   [(-1, -1, 1.0), (-1, 1, 1.0), (1, -1, 1.0), (1, 1, 1.0)]
        out = []
        for dr, dc, w in dirs:
            face = 0.5 * (D + np.roll(D, (-dr, -dc), axis=(0, 1))) * (w * scale)
            if self.mask is not None:
                mp = np.zeros((self.shape[0] + 2, self.shape[1] + 2), bool)
                mp[1:-1, 1:-1] = self.mask
                nb = mp[1 + dr:mp.shape[0] - 1 + dr, 1 + dc:mp.shape[1] - 1 + dc]
                face = np.where(self.mask & nb, face, 0.0)
            out.append((dr, dc, face.astype(F32)))
        return out
