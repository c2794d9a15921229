"""Laplace-Beltrami spectra of shapes: one at a time, or many in parallel with a cache."""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hearshape.errors import HearshapeError, InvalidOptionError, InvalidShapeError
from hearshape.shapes import Mesh, PointCloud, Shape, largest_component

if TYPE_CHECKING:
    from hearshape.discretization import Discretization

__all__ = ["Spectrum", "spectrum", "spectra", "resolve_discretization"]

NORMALIZE = ("none", "area")
COMPONENTS = ("error", "largest")
DEFAULT_DISCRETIZATION = "CubicFEM"
log = logging.getLogger("hearshape.spectra")


@dataclass(frozen=True, eq=False)
class Spectrum:
    """The ``k`` smallest non-zero Laplace-Beltrami eigenvalues of a shape.

    Attributes
    ----------
    eigenvalues : (k,) float64, ascending, the zero eigenvalue dropped
    discretization : the discretization's registered name
    options : its options
    k, normalize : as asked
    n_vertices : V, points of the shape the spectrum was computed on
    n_dofs : D, degrees of freedom of the discretization
    area : the shape's measure ``1 @ M @ 1`` (surface area; length for contours)
    eigenvectors : (V, k) float64 at the vertices, M-orthonormal on all D dofs, or None
    vertices : (V,) int64 indices into the input's points, when components='largest' kept a subset or
        repair=True merged or dropped vertices (each vertex's first input vertex); None otherwise
    seconds : wall time of the computation (for a spectrum read from the cache: of the computation
        that stored it)
    cached : whether the spectrum was read from the cache
    """

    eigenvalues: np.ndarray
    discretization: str
    options: dict[str, Any]
    k: int
    normalize: str
    n_vertices: int
    n_dofs: int
    area: float
    eigenvectors: np.ndarray | None = None
    vertices: np.ndarray | None = None
    seconds: float = field(default=0.0, compare=False)
    cached: bool = field(default=False, compare=False)

    def to_json(self, **extra: Any) -> dict[str, Any]:
        """A JSON-ready dict, ``extra`` first (``hearshape spectrum --format json`` adds the path)."""
        out = dict(extra)
        for key in ("discretization", "options", "k", "normalize", "n_vertices", "n_dofs", "area"):
            out[key] = getattr(self, key)
        out["eigenvalues"] = self.eigenvalues.tolist()
        out["seconds"] = round(self.seconds, 6)
        out["cached"] = self.cached
        return out


def resolve_discretization(discretization: str | Discretization | type | dict, registry=None) -> Discretization:
    """A Discretization from a registered name, a class, an instance, or a ``class_path``/``init_args`` dict."""
    from hearshape.discretization import Discretization

    if isinstance(discretization, Discretization):
        return discretization
    if isinstance(discretization, type) and issubclass(discretization, Discretization):
        return discretization()
    if registry is None:
        from hearshape.registry import default_registry

        registry = default_registry()
    if isinstance(discretization, str):
        return registry.create("discretization", discretization)
    if hasattr(discretization, "as_dict") and not isinstance(discretization, dict):  # a parsed jsonargparse Namespace
        discretization = discretization.as_dict()
    if isinstance(discretization, dict) and "class_path" in discretization:
        path = str(discretization["class_path"])
        module, _, name = path.rpartition(".")
        options = dict(discretization.get("init_args") or {})
        if not module:  # a registered name
            return registry.create("discretization", name, **options)
        import importlib

        try:  # a dotted path is that module's class, as jsonargparse reads it: registered or not
            cls = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            known = registry.get("discretization", name) if name in registry.names("discretization") else None
            where = f"; the registered {name} is {known.__module__}.{known.__qualname__}" if known is not None else ""
            raise InvalidOptionError(f"class_path {path!r}: no class {name} in a module {module}{where}") from None
        if not (isinstance(cls, type) and issubclass(cls, Discretization)):
            raise InvalidOptionError(f"class_path {path!r} is a {type(cls).__name__}, not a Discretization")
        if name in registry.names("discretization") and registry.get("discretization", name) is cls:
            return registry.create("discretization", name, **options)  # the registry's checks of the options
        return cls(**options)
    raise InvalidOptionError(
        f"discretization should be a registered name, a Discretization or a class_path dict, "
        f"got {type(discretization).__name__}"
    )


def _prepare(shape: Shape, components: str, repair: bool) -> tuple[Shape, np.ndarray | None]:
    if components not in COMPONENTS:
        raise InvalidOptionError(f"components should be one of {COMPONENTS}, got {components!r}")
    if not isinstance(repair, (bool, np.bool_)):
        raise InvalidOptionError(f"repair should be True or False, got {repair!r}")
    if isinstance(shape, PointCloud):
        if not repair:
            return shape, None
        # a point cloud's repair: repeated points merged, the first of each kept, in the input's order
        _, first = np.unique(shape.points, axis=0, return_index=True)
        first = np.sort(first)
        return (shape, None) if len(first) == len(shape.points) else (PointCloud(shape.points[first]), first)
    if not isinstance(shape, Mesh):
        return shape, None
    kept = None  # which input vertices the prepared mesh's are, where it has other vertices than the input's
    if repair:
        from hearshape.shapes import _repair

        repaired, source = _repair(shape)
        if len(source) != len(shape.verts) or not np.array_equal(source, np.arange(len(source))):
            kept = source
        shape = repaired
    if components == "largest":  # pieces, parts joined at a vertex, loose vertices
        cut, part = largest_component(shape)
        if len(part) < len(shape.verts):
            shape, kept = cut, (part if kept is None else kept[part])
    return shape, kept


def spectrum(
    shape: Shape | str | os.PathLike,
    discretization: str | Discretization | type | dict = DEFAULT_DISCRETIZATION,
    k: int = 30,
    normalize: str = "none",
    eigenvectors: bool = False,
    *,
    components: str = "error",
    repair: bool = False,
    factorization: str = "auto",
    threads: int | None = None,
) -> Spectrum:
    """The ``k`` smallest non-zero eigenvalues of the Laplace-Beltrami operator of ``shape``.

    Parameters
    ----------
    shape : a Mesh, PointCloud or Contour, or a path that :func:`hearshape.load` reads
    discretization : registered name (``"CubicFEM"``, ``"LinearFEM"``, ...), class or instance
    k : number of non-zero eigenvalues
    normalize : ``"none"``, or ``"area"`` to multiply by ``area ** (2 / dim)`` (scale-invariant)
    eigenvectors : also return the eigenvectors at the vertices
    components : ``"error"`` refuses a mesh of several connected components; ``"largest"`` keeps the
        one of largest area (of a point cloud: the piece of its operator's graph of largest mass)
    repair : first merge duplicate vertices and drop degenerate faces and unreferenced vertices (of a
        point cloud: merge repeated points)
    factorization : sparse factorization of the shift-invert solves, see :mod:`hearshape.eigen`
    threads : BLAS and OpenMP threads for this call (None: as the libraries set themselves); 1 on a
        busy machine, where a face's CubicFEM spectrum took 1.38 s on two threads and 0.89 s on one
    """
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise InvalidOptionError(f"threads should be a positive integer or None, got {threads!r}")
        with _thread_limit(int(threads)):
            return spectrum(shape, discretization, k, normalize, eigenvectors, components=components, repair=repair,
                            factorization=factorization)
    start = time.perf_counter()
    if isinstance(shape, (str, os.PathLike)):
        from hearshape.io import load

        shape = load(shape)
    if not isinstance(shape, Shape):
        raise InvalidShapeError(f"shape should be a Mesh, PointCloud, Contour or path, got {type(shape).__name__}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InvalidOptionError(f"k should be a positive integer, got {k!r}")
    if normalize not in NORMALIZE:
        raise InvalidOptionError(f"normalize should be one of {NORMALIZE}, got {normalize!r}")
    if not isinstance(eigenvectors, (bool, np.bool_)):
        raise InvalidOptionError(f"eigenvectors should be True or False, got {eigenvectors!r}")
    from hearshape.discretization import assembled

    disc = resolve_discretization(discretization)
    shape, kept = _prepare(shape, components, repair)
    L, M = assembled(disc, shape)
    if components == "largest" and isinstance(shape, PointCloud) and L.shape[0] == shape.n_points:
        # a point cloud's pieces are those of its operator's graph: the one of largest mass is kept
        from scipy.sparse import csgraph

        n, labels = csgraph.connected_components(L != 0, directed=False)  # stored zeros join nothing
        if n > 1:
            part = np.flatnonzero(labels == np.argmax(np.bincount(labels, weights=np.asarray(M.sum(axis=1)).ravel())))
            shape = PointCloud(shape.points[part])
            kept = part if kept is None else kept[part]
            L, M = assembled(disc, shape)
    D = L.shape[0]
    from hearshape import eigen  # scipy's solvers load with the first spectrum, not with hearshape

    pairs = eigen.laplace_eigenpairs(
        L, M, k, dim=disc.dim, vectors=eigenvectors, factorization=factorization,
        what=disc.name, where=f"on this {shape.noun} of {shape.n_points} points",
    )
    area = pairs.area
    evals = pairs.eigenvalues
    if normalize == "area":
        evals = evals * area ** (2.0 / disc.dim)
        evals.setflags(write=False)
    vecs = None
    if pairs.eigenvectors is not None:
        vecs = np.ascontiguousarray(pairs.eigenvectors[: shape.n_points])
    return Spectrum(
        eigenvalues=evals,
        discretization=disc.name,
        options=disc.options,
        k=int(k),
        normalize=normalize,
        n_vertices=shape.n_points,
        n_dofs=D,
        area=area,
        eigenvectors=vecs,
        vertices=kept,
        seconds=time.perf_counter() - start,
    )


# -- many spectra: parallel, cached ---------------------------------------------------------------


def _cache_root(cache: bool | str | os.PathLike) -> Path | None:
    if cache is False or cache is None:
        return None
    if cache is True:
        base = os.environ.get("HEARSHAPE_CACHE_DIR") or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "hearshape"
        )
        return Path(base) / "spectra"
    return Path(cache)


def _worker_init() -> None:
    """One thread per worker: the workers are the parallelism. The environment caps the OpenMP
    threads of libraries a worker loads later (cholespy's CHOLMOD: two workers of two OpenMP threads
    each on two cores ran 2.5x slower than one worker alone); threadpoolctl caps the BLAS already loaded.
    Ctrl-C at a terminal reaches the workers too: they leave it to the parent, which stops them (each
    had printed its KeyboardInterrupt's traceback under "Process ForkServerProcess-1:")."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass


def _bootstrapping() -> bool:
    """Whether this process is a new worker of a process pool still importing its parent's script."""
    import multiprocessing as mp

    return bool(getattr(mp.current_process(), "_inheriting", False))


def _main_file() -> str | None:
    import sys

    return getattr(sys.modules.get("__main__"), "__file__", None)


def _main_importable() -> bool:
    """Whether worker processes can import the script that started this one: it has none (an
    interactive session, ``python -c``, a notebook) or it is a file (not ``python - < script``)."""
    main = _main_file()
    return main is None or os.path.isfile(main)


def _cores() -> int:
    """The cores this process may run on (its CPU affinity, where the system has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def rank_threads(world_size: int, local: int | None = None) -> int:
    """The BLAS and OpenMP threads of one of ``world_size`` processes that compute spectra at once:
    this machine's cores shared among the ``local`` processes on it (None: torchrun's
    ``LOCAL_WORLD_SIZE``, else all ``world_size``, the most there can be), at least 1."""
    cores = _cores()
    if local is None:
        given = os.environ.get("LOCAL_WORLD_SIZE", "")
        local = int(given) if given.isdigit() and int(given) > 0 else world_size  # unset or unreadable: the safe side
    return max(1, cores // max(1, local))


def _load_factorizations() -> None:
    """Import the factorizations' libraries that are installed, so that a thread limit reaches their
    BLAS and OpenMP too (threadpoolctl limits the libraries already loaded); one that fails to import
    is left to the factorization that asks for it."""
    import importlib

    from hearshape.eigen import _MODULES, available_factorizations

    for name in available_factorizations():
        try:
            importlib.import_module(_MODULES[name])
        except ImportError:
            pass


def _thread_limit(threads: int | None):
    """A context in which this process's BLAS and OpenMP libraries run ``threads`` threads (the
    factorizations' libraries imported first, so that the limit reaches them too); none where None."""
    if threads is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    _load_factorizations()
    return threadpool_limits(threads)


def _compute(item: Shape | str | os.PathLike, config: dict[str, Any]) -> Spectrum:
    return spectrum(item, **config)


def spectra(
    shapes: Iterable[Shape | str | os.PathLike],
    discretization: str | Discretization | type | dict = DEFAULT_DISCRETIZATION,
    k: int = 30,
    normalize: str = "none",
    eigenvectors: bool = False,
    *,
    components: str = "error",
    repair: bool = False,
    workers: int = 1,
    cache: bool | str | os.PathLike = True,
    progress: bool | str = True,
    factorization: str = "auto",
    names: list[str] | None = None,
    rank: int = 0,
    world_size: int = 1,
    barrier: Callable[[], None] | None = None,
    threads: int | None = None,
) -> list[Spectrum]:
    """Spectra of many shapes, in input order, computed by ``workers`` processes, with a cache.

    The cache (``cache=True``: ``$HEARSHAPE_CACHE_DIR``, else ``~/.cache/hearshape``, ``/spectra``;
    a path; or ``False``) is keyed by the content of each shape and the whole configuration:
    discretization class and options, k, normalize, eigenvectors, components, repair. Entries are
    written atomically; one that fails to read or to match its checksum is computed again.
    A shape that fails raises :class:`HearshapeError` naming it (by ``names[i]`` when given, else
    its path or position); nothing is returned then.

    Across processes (DDP ranks, torchrun, several machines over one shared file system): with
    ``world_size > 1`` this process, of rank ``rank``, computes only its share (every
    ``world_size``-th shape from ``rank`` on, those the cache lacks) into the cache, calls
    ``barrier()`` (every rank waits there for the others), then reads every spectrum from the cache.
    Every rank returns all of them. It needs the cache (``cache`` a path all ranks see) and the same
    ``shapes`` on every rank. Each rank logs what it computed to the ``hearshape.spectra`` logger.

    ``progress``: a bar on a terminal (True), none (False), or ``"lines"``: a line on stderr at every
    tenth of a job of 20 shapes or more, with its rate and the time left, for a batch job's log
    (what ``hearshape spectrum`` and the datasets show where stderr is no terminal).

    ``threads``: how many BLAS and OpenMP threads this process computes with (threadpoolctl; each of
    ``workers`` runs one). None: as the libraries set themselves for one process, and with
    ``world_size > 1`` :func:`rank_threads`, the machine's cores shared among the ranks on it: ranks
    that each run every core's worth of threads oversubscribe the machine (two ranks of two OpenBLAS
    threads on two cores computed face spectra 4.4x slower than capped, docs/discretizations.md).

    Shapes of one connectivity (a template dataset) share their assembly's pattern
    (:func:`hearshape.fem.pattern`): it is built once, in each worker process.

    ``workers > 1`` starts processes (forkserver) that import the script that called it, as every
    Python process pool does: a script calls it under ``if __name__ == "__main__":``. Where a worker
    ends early (that guard missing, or killed for memory), the error says so; what was computed
    before is in the cache. Each spectrum is stored as it arrives; the first shape that fails, or
    Ctrl-C, stops every worker at once. More workers than the cores this process may run on
    (its CPU affinity) are capped at them, with a warning. A shape given twice (the same cache key)
    is computed once.
    """
    if isinstance(shapes, (str, os.PathLike, Shape)):
        raise InvalidOptionError(f"spectra takes a list of shapes or paths, got one {'path' if not isinstance(shapes, Shape) else shapes.noun}"
                                 "; pass [it], or use hearshape.spectrum for one shape")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidOptionError(f"workers should be a positive integer, got {workers!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InvalidOptionError(f"k should be a positive integer, got {k!r}")  # before any shape is read or solved
    from hearshape.eigen import check_factorization

    check_factorization(factorization)
    if workers > 1 and _bootstrapping():
        # a worker importing a script without the __main__ guard: leave quietly; the script's own
        # process then says, in one error, what to do (multiprocessing would print a long traceback here)
        raise SystemExit(1)
    if isinstance(world_size, bool) or not isinstance(world_size, int) or world_size < 1:
        raise InvalidOptionError(f"world_size should be a positive integer, got {world_size!r}")
    if isinstance(rank, bool) or not isinstance(rank, int) or not 0 <= rank < world_size:
        raise InvalidOptionError(f"rank should be an integer from 0 to world_size - 1 = {world_size - 1}, got {rank!r}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise InvalidOptionError(f"threads should be a positive integer or None, got {threads!r}")
    if threads is None and world_size > 1:
        threads = rank_threads(world_size)
    shapes = list(shapes)
    if names is not None and (isinstance(names, str) or len(names) != len(shapes)):
        given = "one string" if isinstance(names, str) else f"{len(names)} names"
        raise InvalidOptionError(f"names should give one name per shape: {given} for {len(shapes)} shapes")
    options = dict(discretization=discretization, k=k, normalize=normalize, eigenvectors=eigenvectors,
                   components=components, repair=repair, workers=workers, cache=cache, factorization=factorization)
    if world_size == 1:
        with _thread_limit(threads):
            return _spectra(list(shapes), names=names, progress=progress, **options)
    if not cache:
        raise InvalidOptionError("spectra across processes (world_size > 1) meet in the cache: pass cache=True or a path every rank sees, not False")
    if barrier is None:
        raise InvalidOptionError("spectra across processes (world_size > 1) need barrier, a function every rank calls to wait for the others")
    from hearshape.cache import SpectrumCache

    cap = threads or rank_threads(world_size)  # this rank's share of its machine's cores (threads: the caller knows it)
    if workers > cap:
        log.warning("hearshape: warning: workers=%d on each of this machine's ranks is more than its share of the cores (%d); "
                    "computing with %d", workers, cap, cap)
        options["workers"] = cap
    items = list(shapes)
    names = names if names is not None else _default_names(items)
    share = list(range(rank, len(items), world_size))
    # the shapes read and their cache keys once, for the three passes; what an earlier run left is
    # what "cached" will say (not what a rank of this job wrote)
    items, keys, before = _keyed(items, names, **options)
    root = _cache_root(cache)
    if not all(before) and not SpectrumCache(root).writable():  # each rank would compute its share, then all again
        raise InvalidOptionError(f"spectra across processes (world_size > 1) meet in the cache, and {root} cannot be written: "
                                 "set HEARSHAPE_CACHE_DIR (or cache=) to a folder every rank can write")
    _wait(barrier, rank, world_size)  # every rank has looked before any writes
    with _thread_limit(threads):
        _spectra([items[i] for i in share], names=[names[i] for i in share], progress=progress, keys=[keys[i] for i in share],
                 report=f"rank {rank} of {world_size}: its share", **options)
        _wait(barrier, rank, world_size)
        out = _spectra(items, names=names, progress=False, keys=keys, report=f"rank {rank} of {world_size}: all, after the barrier",
                       **options)
    return [replace(r, cached=was) for r, was in zip(out, before)]


def _wait(barrier: Callable[[], None], rank: int, world_size: int) -> None:
    """``barrier()``; where it fails (another rank stopped before it, and its own error comes first on
    its stderr; or the process group's timeout), one line instead of the process group's traceback."""
    try:
        barrier()
    except Exception as exc:
        said = str(exc).lower()
        why = ("the barrier timed out waiting for the other ranks (one is slower than the process group's timeout, or hangs)"
               if "timeout" in said or "timed out" in said else
               "another rank stopped before the barrier (its error comes first)")
        raise HearshapeError(f"rank {rank} of {world_size}: {why}, so its spectra will not come "
                             f"(the process group's {type(exc).__name__})") from None


def _config(discretization, **options) -> tuple:
    """The discretization resolved, and what one spectrum is computed with (the cache key's part
    besides the shape): one place for every pass of :func:`spectra`."""
    disc = resolve_discretization(discretization)
    return disc, dict(discretization=disc, **options)


def _keyed(items: list, names: list[str], *, discretization, k, normalize, eigenvectors, components, repair, cache,
           factorization, **_) -> tuple[list, list[str], list[bool]]:
    """The items read (paths loaded), their cache keys, and whether the cache holds each one now (its
    file exists; a corrupt one is found later)."""
    from hearshape.cache import SpectrumCache, spectrum_key
    from hearshape.io import load

    disc, config = _config(discretization, k=k, normalize=normalize, eigenvectors=eigenvectors,
                           components=components, repair=repair, factorization=factorization)
    store = SpectrumCache(_cache_root(cache))
    shapes, keys = [], []
    for item, name in zip(items, names):
        shape = _named(name, load, item) if isinstance(item, (str, os.PathLike)) else item
        shapes.append(shape)
        keys.append(spectrum_key(shape, disc, config))
    return shapes, keys, [store.path(key).exists() for key in keys]


def _spectra(items: list, *, discretization, k, normalize, eigenvectors, components, repair, workers, cache,
             factorization, names, progress, report: str | None = None, keys: list[str] | None = None) -> list[Spectrum]:
    """:func:`spectra` in one process (of ``workers``); logs what it computed under ``report``'s name."""
    from hearshape.cache import SpectrumCache, spectrum_key
    from hearshape.io import load

    items = list(items)
    disc, config = _config(discretization, k=k, normalize=normalize, eigenvectors=eigenvectors,
                           components=components, repair=repair, factorization=factorization)
    root = _cache_root(cache)
    store = SpectrumCache(root) if root else None
    names = names if names is not None else _default_names(items)
    results: list[Spectrum | None] = [None] * len(items)
    given = keys
    keys: list[str | None] = [None] * len(items)
    todo = []
    same: dict[int, int] = {}  # a shape given again (the same key) -> where it is computed
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        if store is not None:
            try:
                shape = load(item) if isinstance(item, (str, os.PathLike)) else item
            except HearshapeError as exc:
                raise type(exc)(str(exc)) from None
            keys[i] = given[i] if given is not None else spectrum_key(shape, disc, config)
            results[i] = _cached(store, keys[i])
            items[i] = shape
            if results[i] is None and keys[i] in first:
                same[i] = first[keys[i]]
                continue
            first.setdefault(keys[i], i)
        if results[i] is None:
            todo.append(i)
    if len(todo) > 1:  # every shape's cheap checks before the first eigensolve: all the bad ones named at once
        _check_all(disc, [items[i] for i in todo], [names[i] for i in todo], components, repair, total=len(items))
    n_workers = min(workers, len(todo))
    if n_workers > _cores():
        log.warning("hearshape: warning: workers=%d is more than the %d cores this process may run on, and each worker "
                    "computes on one core; computing with %d", workers, _cores(), _cores())
        n_workers = _cores()
    if n_workers > 1 and not _main_importable():
        log.warning("hearshape: warning: worker processes import the calling script, and this one (%s) is no file they "
                    "can read (a script on standard input?); computing in this process", _main_file())
        n_workers = 1
    bar = _progress(len(todo), progress)
    try:
        if n_workers <= 1:
            for i in todo:
                results[i] = _named(names[i], _compute, items[i], config)
                _store(store, keys[i], results[i])
                bar.update(1)
        else:
            _in_pool(n_workers, todo, items, config, names, results, lambda i: (_store(store, keys[i], results[i]), bar.update(1)),
                     kept=store is not None, workers=workers)
    finally:
        bar.close()
    for i, j in same.items():
        results[i] = results[j]
    if report is not None:
        log.info("%s: computed %d of %d spectra, %d from the cache", report, len(todo), len(items), len(items) - len(todo))
    return results  # type: ignore[return-value]


SHOWN_BAD = 5  # the bad shapes named one by one in _check_all's error


def _check_all(disc: Discretization, items: list, names: list[str], components: str, repair: bool, *, total: int) -> None:
    """``disc.check`` of every shape to compute, as :func:`spectrum` prepares it (``repair``,
    ``components``): one error that names each that fails (the first few; ``total``: the shapes of the
    whole job), or nothing. A shape given as a path is loaded for it (then read again by its worker: a
    file, not a spectrum, is what a worker is sent). Another failure (a file that does not load, a
    plugin's own error) is left to that shape's spectrum, which says it in order, as it always did."""
    from hearshape.io import load

    bad: dict[str, str] = {}  # name -> the error, once a name (a shape given twice is one)
    for name, item in zip(names, items):
        try:
            shape = load(item) if isinstance(item, (str, os.PathLike)) else item
            disc.check(_prepare(shape, components, repair)[0])
        except InvalidShapeError as exc:
            bad.setdefault(name, str(exc) if str(exc).startswith(str(name)) else f"{name}: {exc}")
        except Exception:
            continue
    said = list(bad.values())
    if len(said) == 1:
        raise InvalidShapeError(said[0])
    if said:
        more = f"; and {len(said) - SHOWN_BAD} more" if len(said) > SHOWN_BAD else ""
        raise InvalidShapeError(f"{len(said)} of {total} shapes cannot be computed, none was: " + "; ".join(said[:SHOWN_BAD]) + more)


def _in_pool(n_workers: int, todo: list[int], items: list, config: dict, names: list[str], results: list,
             done: Callable[[int], Any], *, kept: bool, workers: int) -> None:
    """The spectra of ``items[i]`` for ``i`` in ``todo`` into ``results``, by ``n_workers`` processes,
    ``done(i)`` as each arrives (in the order they finish). A shape that fails, or Ctrl-C, stops the
    workers at once: what had arrived is kept (in the cache), the spectra under way are lost."""
    import multiprocessing as mp
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    import multiprocessing.forkserver

    from hearshape.interrupts import held

    multiprocessing.forkserver.ensure_running()  # the server first (it imports the script: about a second)
    pool = ProcessPoolExecutor(n_workers, mp_context=mp.get_context("forkserver"), initializer=_worker_init)
    try:
        # the workers are started by the first submissions: a Ctrl-C or SIGTERM there is held until
        # each is known to the pool, to be killed with it below (one started but not yet known
        # outlived this process and printed its own traceback)
        with held():
            futures = {pool.submit(_compute, items[i], config): i for i in todo}
        for fut in as_completed(futures):
            i = futures[fut]
            results[i] = _named(names[i], fut.result)
            done(i)
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        n = sum(results[i] is not None for i in todo)
        raise HearshapeError(
            f"a worker process of spectra(workers={workers}) ended before its spectra were done ({n} of "
            f"{len(todo)} computed{', kept in the cache' if kept and n else ''}): it was killed "
            "(for memory?), or the calling script lacks the guard that worker processes need, since each "
            "imports the script that started it: put the script's top-level code under "
            "`if __name__ == \"__main__\":`, or pass workers=1") from None
    except BaseException:  # a shape failed, Ctrl-C or SIGTERM: stop now, not after every queued shape
        running = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        # killed and waited for: they compute only (the cache is written here), and one still starting
        # would otherwise print its own traceback when this process's semaphores are gone
        for proc in running:
            proc.kill()
        for proc in running:
            proc.join(timeout=5)
        # and the pool's thread, which now sees its workers gone and closes its pipe: left running, it
        # raced the interpreter's exit hook writing to that pipe ("Exception ignored in threading")
        manager = getattr(pool, "_executor_manager_thread", None)
        if manager is not None:
            manager.join(timeout=10)
        raise
    pool.shutdown(wait=True)


def _default_names(items: list) -> list[str]:
    """How errors name the shapes when the caller gave no names: a path, or the position."""
    return [str(s) if isinstance(s, (str, os.PathLike)) else f"shape {i}" for i, s in enumerate(items)]


def _named(name: str, fn, *args):
    try:
        return fn(*args)
    except HearshapeError as exc:
        raise type(exc)(f"{name}: {exc}" if not str(exc).startswith(name) else str(exc)) from None


_CACHED_FIELDS = ("discretization", "options", "k", "normalize", "n_vertices", "n_dofs", "area", "seconds")
_CACHED_ARRAYS = ("eigenvalues", "eigenvectors", "vertices")


def _store(store, key, result: Spectrum) -> None:
    if store is not None and key is not None:
        arrays = {n: getattr(result, n) for n in _CACHED_ARRAYS if getattr(result, n) is not None}
        store.put(key, arrays, {n: getattr(result, n) for n in _CACHED_FIELDS})


def _cached(store, key) -> Spectrum | None:
    entry = store.get(key)
    if entry is None:
        return None
    arrays, meta = entry
    if "eigenvalues" not in arrays or set(meta) != set(_CACHED_FIELDS):  # not an entry of ours: compute again
        return None
    arrays["eigenvalues"].setflags(write=False)
    return Spectrum(**{n: arrays.get(n) for n in _CACHED_ARRAYS}, **meta, cached=True)


LINES_MIN = 20  # progress="lines": jobs of fewer shapes say nothing until they end


def _progress(total: int, enabled: bool | str, desc: str = "spectra", unit: str = "shape"):
    """A bar on a terminal (``enabled`` True: tqdm's, shown on a terminal only, so pipes stay clean),
    or with ``"lines"`` a line on stderr at every tenth of a job of at least ``LINES_MIN`` (a batch
    job's log, where a bar's redraws would be noise and nothing at all says nothing for an hour)."""
    if enabled == "lines":
        return _Lines(total, desc) if total >= LINES_MIN else _Lines(0, desc)
    from tqdm.auto import tqdm

    # disable=None: tqdm shows the bar on a terminal only, so logs and pipes stay clean
    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled and total > 1 else True, leave=False)


def progress_kind() -> bool | str:
    """What a command shows of a long job: the bar on a terminal, lines in a log (``"lines"``)."""
    import sys

    return True if sys.stderr.isatty() else "lines"


class _Lines:
    """Progress as lines: ``hearshape: spectra: 196 of 1953 (10%), 1.9 a second, about 15 min left``."""

    def __init__(self, total: int, desc: str):
        self.total, self.desc, self.n, self.said, self.start = total, desc, 0, 0, time.perf_counter()

    def update(self, n: int = 1) -> None:
        import sys

        self.n += n
        tenth = 10 * self.n // self.total if self.total else 0
        if self.total and tenth > self.said and self.n < self.total:
            self.said = tenth
            rate = self.n / max(time.perf_counter() - self.start, 1e-9)
            left = (self.total - self.n) / rate
            when = f"{left / 60:.0f} min" if left >= 90 else f"{left:.0f} s"
            print(f"hearshape: {self.desc}: {self.n} of {self.total} ({100 * self.n // self.total}%), {rate:.3g} a second, "
                  f"about {when} left", file=sys.stderr, flush=True)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

