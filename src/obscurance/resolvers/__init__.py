"""The methods by name (:mod:`~obscurance.resolvers.registry`), one module each that resolves
the user's options into the method and registers it; importing the package registers them, in
the order of ``--method``'s choices."""

from . import multiscale, spline, horizon  # noqa: F401 - each registers its method
from .registry import (DEFAULT_METHOD, MethodEntry, MethodOptions, MethodScale, method_entries,
                       method_entry, method_names, method_option_users)

__all__ = ["DEFAULT_METHOD", "MethodEntry", "MethodOptions", "MethodScale", "method_entries",
           "method_entry", "method_names", "method_option_users"]
