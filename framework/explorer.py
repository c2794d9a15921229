"""``hearshape explore``: a spectrum-driven shape explorer in the browser (viser).

The page shows the shape recovered from the current spectrum and one slider per eigenvalue (a
factor on the seed spectrum's value), seeded from a training or held-out shape or from a file.
Moving a slider re-runs pi and D (the registered task ``EditSpectrum``, :mod:`hearshape.tasks`) and
updates the mesh; buttons reset the sliders, pick another shape, interpolate toward a second
shape, and save the current shape as PLY. The state lives in :class:`Explorer`, so tests and
scripts can drive it without a browser.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hearshape.errors import InvalidOptionError

__all__ = ["Explorer"]


class Explorer:
    """The explorer's state and its actions, independent of the web page.

    Parameters
    ----------
    model : a trained SpectralAutoencoder
    seeds : name -> spectrum (k,): the shapes one can start from (the model's own examples, a file's)
    out_dir : where "save" writes PLY files (never over an existing file)
    factor_range : each slider's range, as a factor on the seed's eigenvalue
    """

    def __init__(self, model, seeds: dict[str, np.ndarray], out_dir: str | Path = ".", factor_range=(0.7, 1.3)):
        from hearshape.tasks import EditSpectrum

        if not seeds:
            raise InvalidOptionError("the explorer needs a shape to start from: pass --shape FILE (this model carries no examples)")
        self.model = model
        self.edit = EditSpectrum()
        self.seeds = {name: model.check_spectrum(ev)[0].astype(np.float64) for name, ev in seeds.items()}
        self.out_dir = Path(out_dir)
        self.factor_range = tuple(float(x) for x in factor_range)
        self.k = int(model.k)
        self.seed_name = next(iter(self.seeds))
        self.target_name = self.seed_name
        self.factors = np.ones(self.k)
        self.toward = 0.0
        self.latency_ms = float("nan")
        self.saved: list[Path] = []
        self.verts = self._recover()

    # -- state ----------------------------------------------------------------------------------------

    def _base(self) -> np.ndarray:
        return (1 - self.toward) * self.seeds[self.seed_name] + self.toward * self.seeds[self.target_name]

    def spectrum(self) -> np.ndarray:
        """The current spectrum: the seed interpolated toward the target, times the sliders' factors,
        kept ascending."""
        return np.maximum.accumulate(self._base() * self.factors)

    def _recover(self) -> np.ndarray:
        t = time.perf_counter()
        shape = self.edit(self.model, self.spectrum()).shape
        self.latency_ms = 1e3 * (time.perf_counter() - t)
        return shape.points

    # -- actions --------------------------------------------------------------------------------------

    def set_factor(self, i: int, value: float) -> np.ndarray:
        lo, hi = self.factor_range
        if not 0 <= i < self.k:
            raise InvalidOptionError(f"eigenvalue index should be in 0..{self.k - 1}, got {i}")
        # a factor that would reorder the eigenvalues stops at its neighbour's value
        lam, base = self.spectrum(), self._base()
        below = lam[i - 1] if i > 0 else 0.0
        above = lam[i + 1] if i + 1 < self.k else np.inf
        self.factors[i] = float(np.clip(np.clip(value, lo, hi) * base[i], below, above) / base[i])
        self.verts = self._recover()
        return self.verts

    def reset(self) -> np.ndarray:
        self.factors[:] = 1.0
        self.toward = 0.0
        self.verts = self._recover()
        return self.verts

    def pick(self, name: str) -> np.ndarray:
        if name not in self.seeds:
            raise InvalidOptionError(f"no shape named {name!r}; shapes: {', '.join(self.seeds)}")
        self.seed_name = name
        return self.reset()

    def interpolate(self, name: str, t: float) -> np.ndarray:
        if name not in self.seeds:
            raise InvalidOptionError(f"no shape named {name!r}; shapes: {', '.join(self.seeds)}")
        self.target_name, self.toward = name, float(np.clip(t, 0, 1))
        self.verts = self._recover()
        return self.verts

    def save(self) -> Path:
        from hearshape.io import save
        from hearshape.task import template_shape

        self.out_dir.mkdir(parents=True, exist_ok=True)
        i = 0
        while (self.out_dir / f"explored_{i:03d}.ply").exists():
            i += 1
        path = save(self.out_dir / f"explored_{i:03d}.ply", template_shape(self.model, self.verts))
        self.saved.append(path)
        return path

    # -- the web page ---------------------------------------------------------------------------------

    def serve(self, host: str = "127.0.0.1", port: int = 8080):
        """Start the viser server with the page's controls; returns it (``server.stop()`` ends it)."""
        import viser

        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # viser's own banner; the caller prints the address
            server = viser.ViserServer(host=host, port=port, verbose=False)
        server.initial_camera.position = (2.2, -2.2, 1.4)  # the shape is drawn inside the unit cube
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        faces = self.model.faces
        scale = float(np.abs(self.verts).max()) or 1.0

        def draw():
            if len(faces):
                server.scene.add_mesh_simple("/shape", self.verts / scale, faces, color=(200, 200, 215), flat_shading=False)
            else:
                server.scene.add_point_cloud("/shape", self.verts / scale, colors=(80, 80, 90), point_size=0.01)
            latency.value = f"{self.latency_ms:.1f} ms"

        names = list(self.seeds)
        with server.gui.add_folder("shape"):
            pick = server.gui.add_dropdown("start from", options=names, initial_value=self.seed_name)
            toward = server.gui.add_dropdown("toward", options=names, initial_value=self.target_name)
            amount = server.gui.add_slider("interpolate", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            reset = server.gui.add_button("reset")
            save = server.gui.add_button("save as PLY")
            saved = server.gui.add_text("saved", initial_value="", disabled=True)
            latency = server.gui.add_text("last update", initial_value="", disabled=True)
        lo, hi = self.factor_range
        sliders = []
        with server.gui.add_folder("eigenvalues (factor)"):
            for i in range(self.k):
                s = server.gui.add_slider(f"lambda {i + 1}", min=lo, max=hi, step=0.005, initial_value=1.0)
                s.on_update((lambda j, handle: (lambda _: (self.set_factor(j, handle.value), draw())))(i, s))
                sliders.append(s)

        def reset_sliders():
            for s in sliders:
                s.value = 1.0
            amount.value = 0.0

        pick.on_update(lambda _: (self.pick(pick.value), reset_sliders(), draw()))
        amount.on_update(lambda _: (self.interpolate(toward.value, amount.value), draw()))
        toward.on_update(lambda _: (self.interpolate(toward.value, amount.value), draw()))
        reset.on_click(lambda _: (self.reset(), reset_sliders(), draw()))

        def do_save(_):
            saved.value = str(self.save())

        save.on_click(do_save)
        draw()
        self.server = server
        return server
