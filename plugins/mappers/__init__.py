"""Built-in mappers between spectra and latent codes (pi and rho)."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_mappers"]


@hookimpl
def hearshape_register_mappers():
    # imported here, not at module import: torch loads only when networks are asked for
    from hearshape.plugins.mappers.mlp import MLPMapper

    return [MLPMapper]
