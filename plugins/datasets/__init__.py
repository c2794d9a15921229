"""Built-in datasets: shape collections with their spectra, as Lightning data modules."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_datasets"]


@hookimpl
def hearshape_register_datasets():
    # imported here, not at module import: Lightning loads only when datasets are asked for
    from hearshape.plugins.datasets.coma import CoMA
    from hearshape.plugins.datasets.contours import ContourFolder, SyntheticContours
    from hearshape.plugins.datasets.mesh_folder import MeshFolder
    from hearshape.plugins.datasets.shapenet import ShapeNet
    from hearshape.plugins.datasets.smal import SMAL
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    return [SyntheticShapes, MeshFolder, CoMA, SMAL, ShapeNet, SyntheticContours, ContourFolder]
