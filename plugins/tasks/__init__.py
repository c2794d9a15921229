"""Built-in tasks: the paper's applications, each a callable and a ``hearshape`` subcommand."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_tasks"]


@hookimpl
def hearshape_register_tasks():
    from hearshape.plugins.tasks.edit_spectrum import EditSpectrum
    from hearshape.plugins.tasks.estimate_spectrum import EstimateSpectrum
    from hearshape.plugins.tasks.interpolate import Interpolate
    from hearshape.plugins.tasks.isospectralize import Isospectralize
    from hearshape.plugins.tasks.match import Match
    from hearshape.plugins.tasks.pointclouds import Reconstruct, Remesh, Sample, Scan
    from hearshape.plugins.tasks.recover import Recover
    from hearshape.plugins.tasks.segmentation import SegmentationTransfer
    from hearshape.plugins.tasks.style_transfer import StyleTransfer
    from hearshape.plugins.tasks.superres import SuperResolution

    return [Recover, SuperResolution, EstimateSpectrum, Interpolate, EditSpectrum, StyleTransfer, Isospectralize, Match,
            SegmentationTransfer, Sample, Scan, Reconstruct, Remesh]
