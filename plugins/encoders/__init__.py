"""Built-in encoders: shapes to latent codes."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_encoders"]


@hookimpl
def hearshape_register_encoders():
    # imported here, not at module import: torch loads only when networks are asked for
    from hearshape.plugins.encoders.mlp import MLPEncoder
    from hearshape.plugins.encoders.pointnet import PointNetEncoder

    return [MLPEncoder, PointNetEncoder]
