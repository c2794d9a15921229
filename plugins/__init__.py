"""hearshape's built-in components, registered through the same hooks as any third-party plugin.

One subpackage per kind; its ``__init__`` is the table of contents of that kind and holds the one
``@hookimpl`` that registers it.
"""
