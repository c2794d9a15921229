"""The trained shape model for inference: encoder E, decoder D, pi and rho, in plain PyTorch.

:class:`SpectralModel` holds the networks and everything a trained model needs to answer without its
data: the template's faces, the centring and scale of the training shapes, the spectrum statistics
and the typed :class:`SpectrumSpec` of the spectra it reads. :func:`read_checkpoint` builds one from
a checkpoint with plain ``torch.load``, so recovering a shape never imports Lightning. Training is
:class:`hearshape.autoencoder.SpectralAutoencoder`, the LightningModule built on this class.

The one rule for inputs, the same in every task (:meth:`SpectralModel.code_of`):

- a spectrum (k,) goes through pi: ``z = pi(lam)``;
- a mesh of any connectivity goes through its spectrum, computed as the model's spec says:
  ``z = pi(lam(mesh))``;
- a point cloud goes through the point encoder: ``z = E(P)`` (a model with a point encoder only).

Shapes then come out as ``D(z)`` in the template's connectivity, spectra as ``rho(z)``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.nn import Decoder, Encoder, Mapper

__all__ = ["SpectralModel", "SpectrumSpec", "read_checkpoint", "chamfer", "SPECTRUM_TRANSFORMS", "DEFAULT_COMPONENTS"]

SPECTRUM_TRANSFORMS = ("raw", "log", "standardize")
MIN_POINTS = 16
UNLEARNED_RHO = 0.5  # held-out cycle residuals with this median or more: rho has not learned the spectra (confidence)

# the built-in components a model is made of unless told otherwise: names resolved by the registry
DEFAULT_COMPONENTS = {"encoder": "MLPEncoder", "decoder": "MLPDecoder", "pi": "MLPMapper", "rho": "MLPMapper"}
_KIND = {"encoder": "encoder", "decoder": "decoder", "pi": "mapper", "rho": "mapper"}


def _nearest(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """For each point of ``a`` (B, N, D), the index of its nearest point in ``b`` (B, M, D), (B, N)."""
    if a.device.type == "cpu":  # a k-d tree per shape: O(N log M)
        from scipy.spatial import cKDTree

        a_np, b_np = a.detach().numpy(), b.detach().numpy()
        idx = [cKDTree(b_np[i]).query(a_np[i], k=1)[1] for i in range(len(a_np))]
        return torch.as_tensor(np.stack(idx), dtype=torch.int64)
    return _nearest_by_products(a, b)


def _nearest_by_products(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """:func:`_nearest` on an accelerator: ``|b|^2 - 2 a.b`` shape by shape (``|a|^2`` does not change the argmin)."""
    return torch.stack([torch.addmm((b[i] * b[i]).sum(1)[None], a[i], b[i].T, alpha=-2).argmin(dim=1) for i in range(len(a))])


def chamfer(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance of point sets (B, N, 3) and (B, M, 3): mean squared nearest distances, (B,).

    The nearest points are searched without autograd (a k-d tree on the CPU), and the loss is the
    squared distances to them: its value, and its gradient almost everywhere, are those of the min
    over all pairs, without a (B, N, M) matrix kept for the backward pass (a 3931-point template at
    batch 16 took 11 s a step that way on 2 CPU cores).
    """
    with torch.no_grad():
        na, nb = _nearest(a, b).to(a.device), _nearest(b, a).to(a.device)
    to_b = a - torch.gather(b, 1, na[..., None].expand(-1, -1, b.shape[2]))
    to_a = b - torch.gather(a, 1, nb[..., None].expand(-1, -1, a.shape[2]))
    return (to_b**2).sum(dim=2).mean(dim=1) + (to_a**2).sum(dim=2).mean(dim=1)


@dataclass(frozen=True)
class SpectrumSpec:
    """What spectra a model reads: the discretization with its options, k and the normalization.

    ``spec.compute(shape)`` is the spectrum of any mesh as the model wants it; ``spec.check(info)``
    refuses a spectrum file made otherwise.
    """

    discretization: str = "CubicFEM"
    options: Mapping[str, Any] = field(default_factory=dict)
    k: int = 30
    normalize: Literal["none", "area"] = "none"
    #: whose spectra these are, for messages: the model's own, or a task's other discretization
    #: (:func:`hearshape.task.model_discretization`); not part of what the spec is
    trained: SpectrumSpec | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SpectrumSpec:
        disc = d.get("discretization", "CubicFEM")
        if isinstance(disc, Mapping):  # {"class_path": ..., "init_args": ...}
            return cls(str(disc["class_path"]).rsplit(".", 1)[-1], dict(disc.get("init_args") or {}),
                       int(d.get("k", 30)), d.get("normalize", "none"))
        return cls(str(disc), dict(d.get("options") or {}), int(d.get("k", 30)), d.get("normalize", "none"))

    def to_dict(self) -> dict[str, Any]:
        return {"discretization": self.discretization, "options": dict(self.options), "k": self.k, "normalize": self.normalize}

    def config(self) -> dict[str, Any]:
        """The discretization as a ``class_path``/``init_args`` dict, as configs and the registry write it."""
        return {"class_path": self.discretization, "init_args": dict(self.options)}

    def build(self):
        """The Discretization instance."""
        from hearshape.spectrum import resolve_discretization

        return resolve_discretization(self.config())

    def compute(self, shape, **kwargs) -> np.ndarray:
        """The (k,) spectrum of a shape, as this spec says (``kwargs`` go to :func:`hearshape.spectrum`)."""
        from hearshape.spectrum import spectrum

        return spectrum(shape, self.build(), k=self.k, normalize=self.normalize, **kwargs).eigenvalues

    def check(self, info: Mapping[str, Any], source: str) -> None:
        """A spectrum made with another discretization, options, k or normalization than this is an error."""
        theirs = {"discretization": info.get("discretization"), "k": info.get("k"), "normalize": info.get("normalize")}
        if "options" in info:
            theirs["options"] = dict(info["options"] or {})
        ours = {"discretization": self.discretization, "k": self.k, "normalize": self.normalize, "options": dict(self.options)}
        for key, value in theirs.items():
            if value is not None and value != ours[key]:
                if self.trained is None:
                    raise InvalidOptionError(f"{source}: the spectrum's {key} is {value!r}, the model was trained on {ours[key]!r}")
                own = self.trained.to_dict()[key]
                raise InvalidOptionError(f"{source}: the spectrum's {key} is {value!r}, the task reads {ours[key]!r} "
                                         f"(its discretization option; the model was trained on {own!r})")

    def label(self) -> str:
        """The discretization with its options, ``LinearFEM(mass=consistent, nonmanifold=error)``."""
        opts = ", ".join(f"{k}={v}" for k, v in self.options.items())
        return f"{self.discretization}({opts})"

    def describe(self) -> str:
        return f"{self.label()} k={self.k} normalize={self.normalize}"


def _component(role: str, value) -> Callable[[int, int], torch.nn.Module]:
    """A constructor ``(size, size) -> module`` from a class, a partial, a registered name or a class_path dict."""
    if value is None:
        value = DEFAULT_COMPONENTS[role]
    if isinstance(value, Mapping) and "class_path" in value:
        cls = _component(role, value["class_path"])
        init = dict(value.get("init_args") or {})
        return lambda a, b: cls(a, b, **init)
    if isinstance(value, str):
        from hearshape.registry import default_registry

        return default_registry().get(_KIND[role], value.rsplit(".", 1)[-1])
    if callable(value):
        return value
    raise InvalidOptionError(f"{role} should be a class, a registered name or a class_path dict, got {type(value).__name__}")


class SpectralModel(torch.nn.Module):
    """Autoencoder over a shape collection with pi (spectrum -> latent) and rho (latent -> spectrum).

    Parameters
    ----------
    n_vertices
        V of the template (the command line links it from the data)
    k
        eigenvalues per spectrum; the input size of pi and the output size of rho
    latent_dim
        d
    encoder
        ``(n_vertices, latent_dim) -> Encoder``: a class, a partial of one, or a registered name;
        None: the built-in MLPEncoder
    decoder
        ``(n_vertices, latent_dim) -> Decoder``, as ``encoder``; None: the built-in MLPDecoder
    pi
        ``(k, latent_dim) -> Mapper``, spectrum to code; None: the built-in MLPMapper
    rho
        ``(latent_dim, k) -> Mapper``, code to spectrum; None: the built-in MLPMapper
    spectrum_transform
        what pi sees and rho predicts: ``"raw"`` eigenvalues (the paper: batch norm at
        pi's input is the only normalization), ``"log"`` eigenvalues (compresses the growth with the
        index), or ``"standardize"`` (z-scores with the training set's mean and deviation)
    scale_shapes
        the networks see shapes centred on the training mean and divided by the training
        set's RMS deviation from it (a scalar), so that the same learning rate suits shapes in metres
        and in unit sizes; losses stay in the data's own units. False: centred only
    resolution_input
        pi also reads how much coarser than the template the input mesh is,
        ``log(max(1, V_template / V_input))`` (0 for a spectrum given without a vertex count), so that
        it can trust a full-resolution spectrum fully and a coarse mesh's spectrum as far as coarse
        meshes deserve (hearshape's recipe; the paper's pi reads the eigenvalues only)
    exact_pi
        a second mapper, ``pi_exact``, learns from the shapes' own exact spectra only (the paper's
        recipe) beside ``pi``, which the data module may also feed coarse copies and noise. At
        inference each spectrum takes ``pi_exact``'s answer where the two answers lie within the
        held-out spectra's 99th percentile of their distance (``calibration["exact_gate"]``, set at
        the end of training) and the spectrum does not come from a mesh coarser than the template
        (a vertex count given, below the template's), else ``pi``'s: the exact spectrum of a family
        shape gets the sharper answer, a coarse or foreign one the robust answer
    """

    def __init__(
        self,
        n_vertices: int,
        k: int = 30,
        latent_dim: int = 30,
        encoder: Callable[[int, int], Encoder] | None = None,
        decoder: Callable[[int, int], Decoder] | None = None,
        pi: Callable[[int, int], Mapper] | None = None,
        rho: Callable[[int, int], Mapper] | None = None,
        spectrum_transform: Literal["raw", "log", "standardize"] = "raw",
        scale_shapes: bool = True,
        resolution_input: bool = False,
        exact_pi: bool = False,
    ):
        super().__init__()
        if spectrum_transform not in SPECTRUM_TRANSFORMS:
            raise InvalidOptionError(f"spectrum_transform should be one of {SPECTRUM_TRANSFORMS}, got {spectrum_transform!r}")
        for name, value in dict(n_vertices=n_vertices, k=k, latent_dim=latent_dim).items():
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise InvalidOptionError(f"{name} should be a positive integer, got {value!r}")
        self.n_vertices, self.k, self.latent_dim = int(n_vertices), int(k), int(latent_dim)
        self.spectrum_transform, self.scale_shapes = spectrum_transform, bool(scale_shapes)
        self.encoder = _component("encoder", encoder)(self.n_vertices, self.latent_dim)
        self.decoder = _component("decoder", decoder)(self.n_vertices, self.latent_dim)
        self.resolution_input = bool(resolution_input)
        self.pi = _component("pi", pi)(self.k + self.resolution_input, self.latent_dim)
        self.rho = _component("rho", rho)(self.latent_dim, self.k)
        self.exact_pi = bool(exact_pi)
        self.pi_exact = _component("pi", pi)(self.k, self.latent_dim) if self.exact_pi else None
        self.register_buffer("mean_shape", torch.zeros(self.n_vertices, 3))
        self.register_buffer("shape_scale", torch.ones(()))
        self.register_buffer("spectrum_mean", torch.zeros(self.k))
        self.register_buffer("spectrum_std", torch.ones(self.k))
        # what the data says, saved in the checkpoint (attach fills it from the training data)
        self.spec: SpectrumSpec | None = None
        self.template_faces: np.ndarray = np.zeros((0, 3), dtype=np.int64)
        self.template_kind = "mesh"  # "mesh", "contour" (a closed curve in the template's point order) or "points"
        self.dataset: str | None = None
        self.examples: dict[str, list[float]] = {}
        self.seen_remeshers: list[str] | None = None  # the evaluation copies' remeshers that training read
        self.align = "none"  # how the training collection was aligned: "similarity" removed size, so a mesh is read at its size
        self._training_area: float | None = None  # of the mean shape, as at_training_size reads it (once)
        # what confidence() compares an input with: the training codes and the held-out spectra's values
        self.calibration: dict[str, np.ndarray] = {}

    @property
    def point_input(self) -> bool:
        """Whether the encoder reads unordered points (a point-cloud model)."""
        return getattr(self.encoder, "input", "dense") == "points"

    # -- what the model carries -----------------------------------------------------------------------

    def attach(self, *, mean_shape, spectra, faces, spectrum: SpectrumSpec, dataset: str,
               train_shapes=None, examples: dict | None = None, template_kind: str | None = None,
               seen_remeshers: list[str] | None = None, align: str | None = None) -> None:
        """Record what the model needs to run without its data: template, centring and scale, spectrum statistics."""
        mean_shape = torch.as_tensor(np.asarray(mean_shape), dtype=torch.float32)
        if mean_shape.shape != (self.n_vertices, 3):
            raise InvalidOptionError(f"the data's template has {mean_shape.shape[0]} vertices, the model was built for {self.n_vertices}")
        spectra = torch.as_tensor(np.asarray(spectra), dtype=torch.float32)
        if spectra.ndim != 2 or spectra.shape[1] != self.k:
            raise InvalidOptionError(f"the data's spectra have shape {tuple(spectra.shape)}, the model expects (n, {self.k})")
        if spectrum.k != self.k:
            raise InvalidOptionError(f"the data's spectra have k={spectrum.k}, the model was built for k={self.k}")
        self.mean_shape.copy_(mean_shape)
        if self.scale_shapes and train_shapes is not None:
            x = torch.as_tensor(np.asarray(train_shapes), dtype=torch.float32)
            self.shape_scale.copy_(((x - mean_shape) ** 2).sum(-1).mean().sqrt().clamp_min(1e-12))
        t = self._raw_transform(spectra)
        self.spectrum_mean.copy_(t.mean(0))
        self.spectrum_std.copy_(t.std(0).clamp_min(1e-8))
        self.spec = spectrum
        self.template_faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.template_kind = self._kind(template_kind)
        self.dataset = dataset
        self.examples = {name: list(map(float, ev)) for name, ev in (examples or {}).items()}
        self.seen_remeshers = None if seen_remeshers is None else sorted(map(str, seen_remeshers))
        self.align = str(align or "none")
        self._training_area = None

    def _kind(self, given: str | None) -> str:
        """The template's kind as the data named it, else what its faces say (checkpoints before the field)."""
        return given or ("mesh" if len(self.template_faces) else "points")

    def metadata(self) -> dict[str, Any]:
        """What the checkpoint stores beside the weights (plain Python, readable without hearshape's classes)."""
        return {
            "spectrum": self.spec.to_dict() if self.spec else None,
            "faces": self.template_faces.tolist(),
            "template_kind": self.template_kind,
            "dataset": self.dataset,
            "examples": dict(self.examples),
            "seen_remeshers": self.seen_remeshers,
            "align": self.align,
            # tensors, not NumPy arrays: Lightning resumes with torch.load(weights_only=True), which refuses NumPy
            "calibration": {k: torch.as_tensor(np.asarray(v)) for k, v in self.calibration.items()},
        }

    def load_metadata(self, meta: Mapping[str, Any]) -> None:
        meta = dict(meta or {})
        if meta.get("spectrum"):
            self.spec = SpectrumSpec.from_dict(meta["spectrum"])
        elif "discretization" in meta:  # the layout of checkpoints before the typed spec
            self.spec = SpectrumSpec.from_dict({"discretization": meta["discretization"], "k": self.k,
                                                "normalize": meta.get("normalize", "none")})
        self.template_faces = np.asarray(meta.get("faces") or np.zeros((0, 3)), dtype=np.int64).reshape(-1, 3)
        self.template_kind = self._kind(meta.get("template_kind"))
        self.dataset = meta.get("dataset")
        self.examples = dict(meta.get("examples") or {})
        seen = meta.get("seen_remeshers")  # None in checkpoints before the field: the test data's options decide
        self.seen_remeshers = None if seen is None else list(seen)
        self.align = str(meta.get("align") or "none")  # checkpoints before the field: as trained, sizes as they come
        self._training_area = None
        self.calibration = {k: (v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v))
                            for k, v in (meta.get("calibration") or {}).items()}

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) the template's faces, in which every recovered shape comes; (0, 3) for a model without a template."""
        if self.spec is None:
            raise InvalidOptionError("this model carries no template: it was not trained on a hearshape dataset")
        return self.template_faces

    def at_training_size(self, eigenvalues, shape):
        """A mesh's eigenvalues as the model reads them: for a model trained on a collection aligned by
        similarity (every shape scaled to one size), those of the mesh scaled to the size of the
        training shapes (its area to the mean shape's: eigenvalues scale as 1 / area), since the
        model never saw another size; for any other model, or spectra normalized by area, as they
        are. The answer is then at that size, in the aligned frame, as every answer of such a model is."""
        from hearshape.shapes import Mesh

        if (self.align != "similarity" or not isinstance(shape, Mesh) or not len(self.template_faces)
                or self.spectrum_spec.normalize == "area"):  # area-normalized eigenvalues already hear no size
            return eigenvalues
        if self._training_area is None:
            self._training_area = float(Mesh(self.mean_shape.detach().cpu().numpy().astype(np.float64), self.template_faces).area)
        return np.asarray(eigenvalues, dtype=np.float64) * (float(shape.area) / self._training_area)

    def _mesh_spectrum(self, shape) -> np.ndarray:
        """A mesh's (or contour's) spectrum as the model reads it: the spec's, at the training size."""
        return self.at_training_size(self.spectrum_spec.compute(shape), shape)

    @property
    def spectrum_spec(self) -> SpectrumSpec:
        if self.spec is None:
            raise InvalidOptionError("this model carries no spectrum specification: it was not trained on a hearshape dataset")
        return self.spec

    @property
    def discretization(self):
        """The Discretization the model's spectra come from (recovery must use the same)."""
        return self.spectrum_spec.build()

    # -- spectrum transform ---------------------------------------------------------------------------

    def _raw_transform(self, evals: torch.Tensor) -> torch.Tensor:
        return torch.log(evals.clamp_min(1e-12)) if self.spectrum_transform == "log" else evals

    def transform(self, evals: torch.Tensor) -> torch.Tensor:
        """Eigenvalues (B, k) to what pi takes and rho gives."""
        t = self._raw_transform(evals)
        if self.spectrum_transform == "standardize":
            t = (t - self.spectrum_mean) / self.spectrum_std
        return t

    def untransform(self, t: torch.Tensor) -> torch.Tensor:
        if self.spectrum_transform == "standardize":
            t = t * self.spectrum_std + self.spectrum_mean
        return torch.exp(t) if self.spectrum_transform == "log" else t

    # -- the networks ---------------------------------------------------------------------------------

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Shapes (B, V, 3) or points (B, N, 3), in input coordinates, to latent codes (B, d)."""
        if self.point_input:
            return self.encoder((x - self.mean_shape.mean(0)) / self.shape_scale)
        return self.encoder((x - self.mean_shape) / self.shape_scale)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Latent codes (B, d) to vertices (B, V, 3) in input coordinates."""
        return self.decoder(z) * self.shape_scale + self.mean_shape

    def resolution(self, vertices, batch: int) -> torch.Tensor:
        """(B,) what pi reads of the input's resolution: ``log(max(1, V_template / vertices))``; zeros
        (the template's resolution) where ``vertices`` is None."""
        if vertices is None:
            return torch.zeros(batch, device=self._tensor_device())
        v = torch.as_tensor(vertices, dtype=torch.float32, device=self._tensor_device()).reshape(-1).expand(batch)
        return torch.log((self.n_vertices / v.clamp_min(1.0)).clamp_min(1.0))

    def pi_of(self, evals: torch.Tensor, vertices=None) -> torch.Tensor:
        """Latent codes (B, d) from eigenvalues (B, k): pi of the transformed spectrum, with the
        resolution of the mesh it came from (``vertices``: a count, or one per spectrum) when the
        model reads it; with ``exact_pi``, out of training and once calibrated, pi_exact's code where
        the two answers lie within the gate and ``vertices`` (where given) is the template's count or more."""
        gate = self.calibration.get("exact_gate")
        # training (pi and pi_exact learn apart), or no gate calibrated yet: the robust answer alone
        gated = self.exact_pi and not self.training and gate is not None
        z, exact = self._codes(evals, vertices, exact=gated)
        if not gated:
            return z
        take = self.answer_gap(exact, z) <= float(np.asarray(gate).reshape(-1)[0])
        take = take & self._template_resolution(vertices, len(take))  # pi_exact learned that resolution only
        return torch.where(take[:, None], exact, z)

    def _template_resolution(self, vertices, batch: int) -> torch.Tensor:
        """(B,) whether each spectrum is of the template's resolution: no vertex count given, or at
        least the template's (what pi_exact is calibrated on and may answer)."""
        return self.resolution(vertices, batch) == 0

    def _codes(self, evals: torch.Tensor, vertices=None, exact: bool = False):
        """``(pi's codes, pi_exact's codes or None)`` of eigenvalues (B, k), ungated."""
        t = self.transform(evals)
        z_exact = self.pi_exact(t) if exact else None
        if self.resolution_input:
            t = torch.cat([t, self.resolution(vertices, len(t)).to(t)[:, None]], dim=1)
        return self.pi(t), z_exact

    def answer_gap(self, z1: torch.Tensor, z2: torch.Tensor) -> torch.Tensor:
        """(B,) mean distance between the vertices of ``D(z1)`` and ``D(z2)``, in the data's units."""
        return (self.decode(z1) - self.decode(z2)).norm(dim=2).mean(dim=1)

    def forward(self, evals: torch.Tensor, vertices=None) -> torch.Tensor:
        """Shapes from spectra: ``D(pi(lam))``, (B, k) -> (B, V, 3)."""
        return self.decode(self.pi_of(evals, vertices))

    # -- use ------------------------------------------------------------------------------------------

    def check_spectrum(self, evals) -> np.ndarray:
        """(k,) or (B, k) eigenvalues as float32 (B, k); anything else is a clear error. A
        :class:`hearshape.Spectrum` gives its eigenvalues once its discretization, options and
        normalization are checked against the model's."""
        evals = self._unwrap(evals)
        try:
            a = np.asarray(evals, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidOptionError(f"expected a spectrum of k={self.k} eigenvalues (numbers), got {_what(evals)}") from None
        if a.ndim == 1:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != self.k:
            raise InvalidOptionError(f"this model takes spectra of k={self.k} eigenvalues, got shape {np.shape(evals)}")
        if not np.all(np.isfinite(a)):
            raise InvalidOptionError("the spectrum should be finite, got NaN or inf")
        if np.any(a <= 0):
            raise InvalidOptionError("eigenvalues should be positive (the zero eigenvalue dropped), got a value <= 0")
        if np.any(np.diff(a, axis=1) < 0):
            raise InvalidOptionError("eigenvalues should ascend, got an unsorted spectrum")
        return a.astype(np.float32)

    def _unwrap(self, x):
        """A Spectrum's eigenvalues where it is the kind of spectrum the model reads; else a clear error."""
        from hearshape.spectrum import Spectrum

        if not isinstance(x, Spectrum):
            return x
        spec = self.spectrum_spec
        own = dict(spec.build().options)  # the options with their defaults, as a Spectrum records them
        if x.discretization != spec.discretization or dict(x.options) != own or x.normalize != spec.normalize:
            got = SpectrumSpec(x.discretization, dict(x.options), x.k, x.normalize)
            raise InvalidOptionError(f"this model reads {spec.describe()} spectra; this Spectrum is {got.describe()}: compute it "
                                     "as the model does (model.spectrum_of(mesh)), or give the eigenvalues of your own choice as an array")
        return x.eigenvalues

    def _eval(self, fn):
        was = self.training
        self.eval()
        try:
            with torch.no_grad():
                return fn()
        finally:
            self.train(was)

    def _tensor_device(self) -> torch.device:
        return self.mean_shape.device

    def recover(self, evals, vertices=None) -> np.ndarray:
        """Shapes from spectra in one forward pass: (k,) or (B, k) eigenvalues to (B, V, 3) vertices.

        A mesh or point cloud (or a list of them) is read as every task reads it
        (:meth:`code_of`: a mesh through its own spectrum and vertex count, points through the encoder).

        ``vertices``: the vertex count of the mesh each spectrum came from (one, or one per spectrum),
        for a model that reads the resolution; None: the template's.
        """
        from hearshape.shapes import Shape
        from hearshape.spectrum import Spectrum

        if isinstance(evals, Spectrum):  # hearshape's own spectrum: its eigenvalues, its mesh's vertex count
            vertices = evals.n_vertices if vertices is None else vertices
            evals = self._unwrap(evals)
        shapes = [evals] if isinstance(evals, Shape) else list(evals) if isinstance(evals, (list, tuple)) else []
        if shapes and all(isinstance(x, Shape) for x in shapes):  # each through the one rule of every task (code_of)
            return np.stack([self.vertices_of(self.code_of(x)) for x in shapes])
        a = torch.from_numpy(self.check_spectrum(evals)).to(self._tensor_device())
        if vertices is not None:  # one count, or one per spectrum: each a mesh's, at least a triangle's 3
            try:
                counts = np.asarray(vertices, dtype=np.float64)
            except (TypeError, ValueError):
                counts = None
            if (counts is None or counts.ndim > 1 or (counts.ndim == 1 and len(counts) != len(a)) or not np.all(np.isfinite(counts))
                    or np.any(counts < 3)):
                raise InvalidOptionError(f"vertices should be the vertex count of each spectrum's mesh (one number of at least 3, "
                                         f"or {len(a)} of them), got {vertices!r}")
        return self._eval(lambda: self(a, vertices).cpu().numpy().astype(np.float64))

    def _points(self, shape) -> torch.Tensor:
        """(1, N, 3) points of a point cloud (or a mesh's vertices) for the point encoder."""
        if not self.point_input:
            raise InvalidShapeError(
                f"the input is a point cloud and this model reads {self.spectrum_spec.discretization} spectra of meshes "
                f"(a dense model, given {shape.n_points} points); use a point-cloud model (trained with PointNetEncoder), or a mesh"
            )
        if shape.n_points < MIN_POINTS:
            raise InvalidShapeError(f"too few points for this point-cloud model: {shape.n_points} (at least {MIN_POINTS})")
        return torch.tensor(np.array(shape.points), dtype=torch.float32, device=self._tensor_device())[None]

    def code_of(self, x, vertices=None) -> torch.Tensor:
        """The latent code (1, d) of an input, by the one rule of every task (see the module docstring):
        a spectrum (k,) or a mesh of any connectivity through pi, a point cloud through the point encoder.
        A mesh gives pi its own vertex count; a spectrum the ``vertices`` given (None: the template's)."""
        from hearshape.shapes import Contour, Mesh, PointCloud
        from hearshape.task import as_input

        x = as_input(x)
        if isinstance(x, PointCloud):
            return self._eval(lambda: self.encode(self._points(x)))
        if isinstance(x, (Mesh, Contour)):
            x, vertices = self._mesh_spectrum(x), x.n_points
        if not isinstance(x, np.ndarray):
            raise InvalidShapeError(f"expected a spectrum, a mesh or a point cloud, got a {getattr(x, 'noun', type(x).__name__)}")
        lam = torch.from_numpy(self.check_spectrum(x)).to(self._tensor_device())
        return self._eval(lambda: self.pi_of(lam, vertices))

    def shape_of(self, x, vertices=None) -> np.ndarray:
        """``D(code_of(x))``: the (V, 3) vertices the model answers for an input, in the template's connectivity."""
        return self.vertices_of(self.code_of(x, vertices))

    def vertices_of(self, z: torch.Tensor) -> np.ndarray:
        """``D(z)`` for one code ``z`` (1, d): its (V, 3) vertices, float64, in the template's connectivity."""
        return self._eval(lambda: self.decode(z)[0].cpu().numpy().astype(np.float64))

    def spectrum_of(self, x) -> np.ndarray:
        """The (k,) spectrum the model reads for an input: a mesh's own spectrum as the spec says
        (any connectivity), a point cloud's estimate ``rho(E(P))``, or a spectrum checked as it is."""
        from hearshape.shapes import Contour, Mesh, PointCloud
        from hearshape.task import as_input

        x = as_input(x)
        if isinstance(x, (Mesh, Contour)):
            return self._mesh_spectrum(x)
        if isinstance(x, PointCloud):
            return self.estimate_spectrum(x)
        if isinstance(x, np.ndarray):  # checked, and kept as given (float64), not the networks' float32
            self.check_spectrum(x)
            a = np.asarray(x, dtype=np.float64)
            return a[0] if a.ndim == 2 else a
        raise InvalidShapeError(f"expected a spectrum, a mesh or a point cloud, got a {getattr(x, 'noun', type(x).__name__)}")

    # -- how far an input lies from what the model knows ----------------------------------------------

    def cycle_residual(self, evals, vertices=None) -> np.ndarray:
        """``|rho(pi(lam)) - lam| / |lam|`` per spectrum, (B,): small where pi and rho agree, as on the
        training family; large for spectra the model never learned."""
        lam = torch.from_numpy(self.check_spectrum(evals)).to(self._tensor_device())  # (B, k)
        back = self._eval(lambda: self.untransform(self.rho(self.pi_of(lam, vertices))))
        return ((back - lam).norm(dim=1) / lam.norm(dim=1)).cpu().numpy().astype(np.float64)

    def latent_distance(self, z: torch.Tensor) -> np.ndarray | None:
        """Distance of each code (B, d) to the nearest training code, (B,); None without a calibration."""
        codes = self.calibration.get("train_codes")
        if codes is None or len(codes) == 0:
            return None
        ref = torch.as_tensor(np.asarray(codes), dtype=z.dtype, device=z.device)
        return torch.cdist(z.detach(), ref).min(dim=1).values.cpu().numpy().astype(np.float64)

    def calibrate(self, train_inputs, heldout_spectra, batch_size: int = 256, heldout_vertices=None,
                  heldout_points=None) -> None:
        """Record the training codes E(X) and the held-out spectra's cycle residuals and latent
        distances (sorted), against which :meth:`confidence` ranks every later input
        (``heldout_vertices``: the vertex count of each held-out spectrum's mesh). A point-cloud model
        given ``heldout_points`` (B, N, 3), point inputs of held-out shapes, records theirs too
        (``heldout_points_*``: of ``rho(E(P))`` and ``E(P)``), against which it ranks point clouds."""
        codes = self._encode_all(train_inputs, batch_size)
        self.calibration = {"train_codes": codes.cpu().numpy()}
        held = np.asarray(heldout_spectra, dtype=np.float64)
        if len(held):
            if self.exact_pi:
                self._calibrate_gate(held, heldout_vertices)  # first: the residuals below are of the gated answers
            lam = torch.from_numpy(self.check_spectrum(held)).to(self._tensor_device())
            z = self._eval(lambda: self.pi_of(lam, heldout_vertices))
            self.calibration["heldout_cycle_residual"] = np.sort(self.cycle_residual(held, heldout_vertices))
            self.calibration["heldout_latent_distance"] = np.sort(self.latent_distance(z))
        if heldout_points is not None and len(heldout_points) and self.point_input:
            z = self._encode_all(heldout_points, batch_size)
            lam = self._spectra_of_codes(z)
            valid = np.all(lam > 0, axis=1)  # rho's estimate is a spectrum (an under-trained model's may not be)
            self.calibration["heldout_points_cycle_residual"] = np.sort(self.cycle_residual(lam[valid])) if valid.any() else np.zeros(0)
            self.calibration["heldout_points_latent_distance"] = np.sort(self.latent_distance(z))

    def _encode_all(self, inputs, batch_size: int) -> torch.Tensor:
        """E of many inputs (B, V or N, 3), ``batch_size`` at a time: their codes (B, d)."""
        x = torch.as_tensor(np.asarray(inputs), dtype=torch.float32, device=self._tensor_device())
        return self._eval(lambda: torch.cat([self.encode(x[i:i + batch_size]) for i in range(0, len(x), batch_size)]))

    def _calibrate_gate(self, held: np.ndarray, vertices) -> None:
        """``exact_gate``: the 99th percentile of the distance between pi_exact's and pi's answers over
        the held-out spectra of full-resolution meshes (those given without a vertex count, or with the
        template's), the exact spectra that pi_exact should answer."""
        exact = self._template_resolution(vertices, len(held)).cpu().numpy()
        if not exact.any():
            return
        lam = torch.from_numpy(self.check_spectrum(held[exact])).to(self._tensor_device())
        gaps = self._eval(lambda: self.answer_gap(*self._codes(lam, exact=True)))  # at the template's resolution
        self.calibration["exact_gate"] = np.array([np.quantile(gaps.cpu().numpy(), 0.99)])

    def confidence(self, x, vertices=None) -> dict[str, Any]:
        """How far an input (spectrum, mesh or point cloud, by the one rule) lies from what the model knows.

        ``x`` may also be a batch (a (B, k) array of spectra, or a list of inputs; ``vertices`` then
        one count per input or None): a list of the answers, one per input.

        Returns ``cycle_residual`` and ``latent_distance`` (see :meth:`cycle_residual`,
        :meth:`latent_distance`), each with its percentile among the held-out inputs of training
        (``*_percentile``, 0-100, None without a calibration), ``reference`` (which held-out inputs:
        ``"spectra"``, or ``"point clouds"``) and ``beyond_99th``: whether the input lies beyond
        their 99th percentile (None where nothing ranks it: a checkpoint without held-out values).

        A spectrum or mesh is ranked among the held-out spectra, and the cycle residual alone
        decides: on the demo family the latent distance flagged a fifth of a held-out subject's
        spectra and told other shapes apart with an AUROC of 0.60 to 0.78, where the cycle residual
        flagged none of them and reached 0.98 to 1.00 (docs/benchmarks.md). A point cloud, given a
        model calibrated on held-out point clouds (every point-cloud checkpoint since 2026-12-24), is
        ranked among those, and either number beyond their 99th percentile decides: ``rho(E(P))`` is
        rho's own output, which pi reads back well whatever the points were, so the cycle residual
        alone let most point clouds of other shapes by, and the code's distance catches them.
        Where rho has not learned the spectra (the held-out cycle residuals' median at least
        ``UNLEARNED_RHO``), a spectrum is ranked by the code's distance instead, and ``note`` says so.
        """
        from hearshape.shapes import Contour, Mesh, PointCloud
        from hearshape.task import as_input

        rows = isinstance(x, (np.ndarray, torch.Tensor)) and x.ndim == 2 and len(x) > 1  # spectra (B, k)
        inputs = isinstance(x, (list, tuple)) and not all(np.isscalar(v) for v in x)  # a list of numbers is one spectrum
        if rows or inputs:  # a batch: one answer per input
            counts = [None] * len(x) if vertices is None or np.ndim(vertices) == 0 else list(vertices)
            if len(counts) != len(x):
                raise InvalidOptionError(f"vertices should give one count per input, got {len(counts)} for {len(x)} inputs")
            return [self.confidence(xi, vi) for xi, vi in zip(x, counts)]
        x = as_input(x)
        points = isinstance(x, PointCloud) and "heldout_points_latent_distance" in self.calibration
        if isinstance(x, (Mesh, Contour)):  # one eigensolve, shared by the code and the residual
            x, vertices = self._mesh_spectrum(x), x.n_points
        z = self.code_of(x, vertices)
        if isinstance(x, np.ndarray):
            lam = x
        else:  # a point cloud: its spectrum is rho of the code just computed, as estimate_spectrum gives it
            lam = self.spectrum_of_code(z)
        out: dict[str, Any] = {}
        if np.all(lam > 0):
            out["cycle_residual"] = float(self.cycle_residual(lam, vertices)[0])
        else:  # rho's estimate is no spectrum (an under-trained point model): no residual to rank, and flagged
            out["cycle_residual"] = None
            out["note"] = "rho(E(P)) has eigenvalues <= 0, so it is no spectrum: the input lies outside what the model knows"
        dist = self.latent_distance(z)
        out["latent_distance"] = None if dist is None else float(dist[0])
        beyond = out["cycle_residual"] is None
        out["reference"] = "point clouds" if points else "spectra"
        # how many held-out inputs rank it: the larger reference (an under-trained point model's held-out
        # clouds may have no cycle residual, rho's estimate being no spectrum, and still their codes' distances)
        refs = [self.calibration.get(f"heldout_points_{n}" if points else f"heldout_{n}") for n in ("cycle_residual", "latent_distance")]
        out["reference_size"] = max((int(len(r)) for r in refs if r is not None), default=0)
        deciding = ("cycle_residual", "latent_distance") if points else ("cycle_residual",)
        held = self.calibration.get("heldout_cycle_residual")
        if not points and held is not None and len(held) and float(np.median(held)) >= UNLEARNED_RHO:
            # rho has not learned the spectra (raw eigenvalues in m^-2 after a short run: it answers about 0 for
            # every input, residuals 0.999 to 1.001), so their ranks are noise: the code's distance decides
            deciding = ("latent_distance",)
            out["note"] = (f"rho has not learned the spectra (the held-out cycle residuals' median is {float(np.median(held)):.3g}), "
                           "so the code's distance to the training codes ranks the input instead; train longer, or with "
                           "spectrum_transform: standardize")
        for name in ("cycle_residual", "latent_distance"):
            ref = self.calibration.get(f"heldout_points_{name}" if points else f"heldout_{name}")
            if ref is None or len(ref) == 0 or out[name] is None:
                out[f"{name}_percentile"] = None
                continue
            out[f"{name}_percentile"] = float(100.0 * np.searchsorted(ref, out[name], side="right") / len(ref))
            if name in deciding:
                beyond = beyond or out[name] > float(np.quantile(ref, 0.99))
        ranked = any(out.get(f"{name}_percentile") is not None for name in deciding)
        # None where nothing ranks the input (no held-out values in the checkpoint): not a "false" that reads as trusted
        out["beyond_99th"] = bool(beyond) if ranked or beyond else None
        return out

    def estimate_spectrum(self, shape) -> np.ndarray:
        """``rho(E(X))``, sorted ascending: the network's spectrum of a shape, (k,).

        A dense model takes a Mesh in the template's connectivity; a point model takes a PointCloud
        (or a mesh's vertices).
        """
        from hearshape.shapes import Mesh, PointCloud

        if self.point_input:
            if not isinstance(shape, (PointCloud, Mesh)):
                raise InvalidShapeError(f"this point-cloud model takes a PointCloud, got {type(shape).__name__}")
            x = self._points(shape)
        else:
            if not isinstance(shape, Mesh):
                raise InvalidShapeError(f"this dense model takes a Mesh in its template's connectivity, got {type(shape).__name__}")
            if len(shape.verts) != self.n_vertices:
                raise InvalidShapeError(
                    f"this dense model takes meshes of its template's {self.n_vertices} vertices, got "
                    f"{len(shape.verts)}; recover from its spectrum instead (hearshape recover --mesh)"
                )
            x = torch.tensor(np.array(shape.verts), dtype=torch.float32, device=self._tensor_device())[None]
        return self.spectrum_of_code(self._eval(lambda: self.encode(x)))

    def spectrum_of_code(self, z: torch.Tensor) -> np.ndarray:
        """``rho(z)`` for one code (1, d), sorted ascending, (k,) float64: rho's outputs need not ascend;
        a spectrum does, and pi was trained on ascending ones."""
        return self._spectra_of_codes(torch.as_tensor(z).reshape(1, -1))[0]

    def _spectra_of_codes(self, z: torch.Tensor) -> np.ndarray:
        """``rho`` of codes (B, d), each sorted ascending: (B, k) float64 (:meth:`spectrum_of_code`)."""
        z = z.to(self._tensor_device()).float()
        return np.sort(self._eval(lambda: self.untransform(self.rho(z))).cpu().numpy().astype(np.float64), axis=1)


def _what(x) -> str:
    """An input's kind, for messages: ``a Mesh``, ``a str ('abc')``."""
    if isinstance(x, str):
        return f"a str ({x!r})"
    return f"a {getattr(x, 'noun', None) or type(x).__name__}"


def read_checkpoint(path: str | os.PathLike) -> SpectralModel:
    """A SpectralModel, in eval mode, from a checkpoint that training wrote: plain ``torch.load``, no Lightning.

    The networks are rebuilt from the checkpoint's hyperparameters (classes, registered names or
    ``class_path``/``init_args``), the weights loaded, and the metadata (spec, template, examples) read.
    """
    import inspect

    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        hp = dict(ckpt["hyper_parameters"])
        state = ckpt["state_dict"]
    except Exception as exc:
        raise ShapeIOError(f"{path}: not a readable hearshape checkpoint ({type(exc).__name__}: {exc})") from None
    params = inspect.signature(SpectralModel).parameters
    try:
        model = SpectralModel(**{k: v for k, v in hp.items() if k in params})
        model.load_state_dict(state)
    except Exception as exc:
        raise ShapeIOError(f"{path}: its networks do not fit this hearshape ({type(exc).__name__}: {exc})") from None
    model.load_metadata(ckpt.get("hearshape") or {})
    return model.eval()


def __getattr__(name: str):
    # SpectralAutoencoder is the training module; it imports Lightning, so it loads only when asked for
    if name == "SpectralAutoencoder":
        from hearshape.autoencoder import SpectralAutoencoder

        return SpectralAutoencoder
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
