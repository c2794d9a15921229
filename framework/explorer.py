"""``hearshape explore``: a spectrum-driven shape explorer in the browser (viser).

The page shows the shape recovered from the current spectrum and one slider per eigenvalue (a
factor on the seed spectrum's value), seeded from a training or held-out shape or from a file.
Moving a slider re-runs pi and D (the registered task ``EditSpectrum``, :mod:`hearshape.tasks`) and
updates the mesh, coloured by that eigenvalue's **sensitivity map** (how far each vertex moves when
the eigenvalue grows by 1%: the derivative of D(pi(lam)) along it, :meth:`Explorer.sensitivity`), and
a plot of the current spectrum beside the seed's; buttons reset the sliders, pick another shape,
interpolate toward a second shape, and save the current shape as PLY with its spectrum. The camera
frames the template: an open surface (a face) from its front, filling the view. The state lives in
:class:`Explorer`, so tests and scripts can drive it without a browser.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hearshape.errors import InvalidOptionError
from hearshape.figures import _xyz

__all__ = ["Explorer"]

H = 1e-4  # the relative step of the sensitivity map's central difference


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
        self.selected: int | None = None  # the eigenvalue whose sensitivity colours the shape (the slider moved last)
        self.drawn = 0  # updates sent to the page (the browser benchmark waits for this to change)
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
        self._check_index(i)
        # a factor that would reorder the eigenvalues stops at its neighbour's value
        lam, base = self.spectrum(), self._base()
        below = lam[i - 1] if i > 0 else 0.0
        above = lam[i + 1] if i + 1 < self.k else np.inf
        self.factors[i] = float(np.clip(np.clip(value, lo, hi) * base[i], below, above) / base[i])
        self.selected = i
        self.verts = self._recover()
        return self.verts

    def sensitivity(self, i: int, exact: bool = False) -> np.ndarray:
        """(V,) how far each vertex moves when eigenvalue ``i`` of the current spectrum grows by 1%:
        ``0.01 * lam_i * |d D(pi(lam)) / d lam_i|`` per vertex, in the shape's units; large where that
        eigenvalue controls the shape. A central difference of 0.01% (one batch of two through pi and
        D, about 5 ms; within 0.1% of the derivative on the demo model, where a 0.1% step errs 1% and a
        1% step 5 to 10%: pi reads standardized eigenvalues), or with ``exact`` forward-mode autodiff
        (about ten times slower)."""
        import torch

        self._check_index(i)
        lam = torch.as_tensor(self.model.check_spectrum(self.spectrum()), dtype=torch.float32).to(self.model._tensor_device())  # (1, k)

        def derivative():
            if exact:  # forward mode works under no_grad
                tangent = torch.zeros_like(lam)
                tangent[0, i] = 0.01 * lam[0, i]
                return torch.func.jvp(lambda x: self.model(x)[0], (lam,), (tangent,))[1]  # (V, 3)
            step = lam.repeat(2, 1)
            step[0, i] *= 1 + H
            step[1, i] *= 1 - H  # the order may break by a hair at a double eigenvalue; pi reads it all the same
            out = self.model(step)  # (2, V, 3)
            return (out[0] - out[1]) * (0.01 / (2 * H))

        return self.model._eval(derivative).norm(dim=-1).cpu().numpy().astype(np.float64)

    def _check_index(self, i: int) -> None:
        if not 0 <= i < self.k:
            raise InvalidOptionError(f"eigenvalue index should be in 0..{self.k - 1}, got {i}")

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
        """The current shape as ``explored_NNN.ply`` (a contour model's as ``.txt``) in ``out_dir`` (a new number, nothing replaced), its
        spectrum beside it as ``explored_NNN.spectrum.txt`` (one eigenvalue per line, a spectrum file
        that ``recover --spectrum`` reads)."""
        from hearshape.io import atomic_path, save
        from hearshape.task import shape_suffix, template_shape

        shape = template_shape(self.model, self.verts)
        ext = shape_suffix(shape)  # a contour model's curve as two columns
        self.out_dir.mkdir(parents=True, exist_ok=True)
        i = 0
        while any((self.out_dir / f"explored_{i:03d}{end}").exists() for end in (ext, ".spectrum.txt")):
            i += 1
        path = save(self.out_dir / f"explored_{i:03d}{ext}", shape)
        with atomic_path(self.out_dir / f"explored_{i:03d}.spectrum.txt") as tmp:
            np.savetxt(tmp, self.spectrum(), fmt="%.17g")
        self.saved.append(path)
        return path

    def framing(self) -> dict:
        """Where the page's camera looks from: the template's centre and radius (the shape is drawn
        centred, in units of that radius), the view direction and the up direction. An open surface
        (a face) is seen from its front, the side it bulges toward from its boundary, with
        the file's own +y up (the convention of FLAME and most scans) when the view allows, else +z;
        a closed one from an oblique corner, +z up (hearshape's generated families); a contour from above."""
        verts = np.asarray(self.model.mean_shape.detach().cpu().numpy(), dtype=np.float64)
        centre = verts.mean(0)
        radius = float(np.linalg.norm(verts - centre, axis=1).max()) or 1.0
        faces = self.model.faces
        view, up = np.array([1.0, -1.0, 0.6]) / np.linalg.norm([1.0, -1.0, 0.6]), np.array([0.0, 0.0, 1.0])
        if getattr(self.model, "template_kind", "mesh") == "contour":  # a planar curve, seen from above
            return {"centre": centre, "radius": radius, "view": np.array([0.0, 0.0, 1.0]), "up": np.array([0.0, 1.0, 0.0])}
        if len(faces):
            from hearshape.shapes import Mesh

            mesh = Mesh(verts, faces)
            rim = np.unique(mesh.boundary_edges())
            if len(rim):
                normal = np.linalg.svd(verts - centre, full_matrices=False)[2][2]  # the direction of least spread
                view = normal * np.sign((centre - verts[rim].mean(0)) @ normal or 1.0)  # toward the bulge
                for axis in (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])):  # the file's own +y up (FLAME, scans), else +z
                    across = axis - (axis @ view) * view
                    if np.linalg.norm(across) > 0.5:
                        up = across / np.linalg.norm(across)
                        break
        return {"centre": centre, "radius": radius, "view": view, "up": up}

    # -- the web page ---------------------------------------------------------------------------------

    def serve(self, host: str = "127.0.0.1", port: int = 8080):
        """Start the viser server with the page's controls; returns it (``server.stop()`` ends it)."""
        if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 1 <= port <= 65535:
            raise InvalidOptionError(f"port should be a TCP port from 1 to 65535, got {port!r}")  # viser's thread would hang on it
        import viser
        import viser.uplot

        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # viser's own banner; the caller prints the address
            server = viser.ViserServer(host=host, port=port, verbose=False)
        frame = self.framing()
        centre, radius = frame["centre"], frame["radius"]
        server.scene.set_up_direction(tuple(frame["up"]))
        server.initial_camera.fov = np.radians(45.0)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        server.initial_camera.up = tuple(frame["up"])
        server.initial_camera.position = tuple(frame["view"] * 1.05 / np.sin(np.radians(22.5)))  # the unit ball fills the view
        faces = self.model.faces

        def colours() -> np.ndarray | None:
            if self.selected is None or colour_by.value == "nothing":
                return None
            import matplotlib

            s = self.sensitivity(self.selected)
            return (255 * matplotlib.colormaps["Reds"](0.1 + 0.9 * s / max(float(s.max()), 1e-300))[:, :3]).astype(np.uint8)

        def draw():
            v = (_xyz(self.verts) - centre) / radius
            c = colours()
            if len(faces) and c is None:
                server.scene.add_mesh_simple("/shape", v, faces, color=(200, 200, 215), flat_shading=False)
            elif len(faces):
                from hearshape.interrupts import import_held

                trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

                mesh = trimesh.Trimesh(v, faces, vertex_colors=c, process=False)
                _ = mesh.vertex_normals  # cached, so the GLB carries them: smooth shading, as the plain mesh has
                server.scene.add_mesh_trimesh("/shape", mesh)
            else:  # a point-cloud model's points, or a contour model's curve (z = 0)
                server.scene.add_point_cloud("/shape", v, colors=c if c is not None else (80, 80, 90), point_size=0.02)
            plot.data = (np.arange(1, self.k + 1, dtype=np.float64), self.seeds[self.seed_name], self.spectrum())
            what = "" if self.selected is None or c is None else f"; colour: how far each vertex moves when lambda {self.selected + 1} grows 1%"
            status.content = f"last update {self.latency_ms:.1f} ms{what}"
            self.drawn += 1

        names = list(self.seeds)
        with server.gui.add_folder("shape"):
            pick = server.gui.add_dropdown("start from", options=names, initial_value=self.seed_name)
            toward = server.gui.add_dropdown("toward", options=names, initial_value=self.target_name)
            amount = server.gui.add_slider("interpolate", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            colour_by = server.gui.add_dropdown("colour by", options=["sensitivity", "nothing"], initial_value="sensitivity")
            reset = server.gui.add_button("reset")
            save = server.gui.add_button("save as PLY (and its spectrum)")
            status = server.gui.add_markdown("")
        plot = server.gui.add_uplot(
            data=(np.arange(1, self.k + 1, dtype=np.float64), self.seeds[self.seed_name], self.spectrum()),
            series=(viser.uplot.Series(label="k"), viser.uplot.Series(label="seed", stroke="gray", width=1.5),
                    viser.uplot.Series(label="current", stroke="#c0392b", width=1.5)),
            scales={"x": viser.uplot.Scale(time=False)}, title="spectrum: seed (grey) and current (red)", aspect=1.6)
        lo, hi = self.factor_range
        sliders = []
        with server.gui.add_folder("eigenvalues (factor)"):
            for i in range(self.k):
                s = server.gui.add_slider(f"lambda {i + 1}", min=lo, max=hi, step=0.005, initial_value=1.0)
                s.on_update((lambda j, handle: (lambda _: syncing or (self.set_factor(j, handle.value), draw())))(i, s))
                sliders.append(s)
        syncing = False  # while the page's sliders are set to the state, their callbacks (viser runs them at once) do nothing

        def reset_sliders():
            nonlocal syncing
            syncing = True
            try:
                for s in sliders:
                    s.value = 1.0
                amount.value = 0.0
            finally:
                syncing = False

        pick.on_update(lambda _: (self.pick(pick.value), reset_sliders(), draw()))
        amount.on_update(lambda _: syncing or (self.interpolate(toward.value, amount.value), draw()))
        toward.on_update(lambda _: (self.interpolate(toward.value, amount.value), draw()))
        colour_by.on_update(lambda _: draw())
        reset.on_click(lambda _: (self.reset(), reset_sliders(), draw()))

        def do_save(_):
            status.content = f"saved {self.save()} and its spectrum"

        save.on_click(do_save)
        draw()
        self.server = server
        return server
