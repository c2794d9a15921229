"""Built-in decoders: latent codes to vertices in the template's connectivity."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_decoders"]


@hookimpl
def hearshape_register_decoders():
    # imported here, not at module import: torch loads only when networks are asked for
    from hearshape.plugins.decoders.mlp import MLPDecoder

    return [MLPDecoder]
