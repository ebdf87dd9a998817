"""Which method takes which option: the one table the command line's check
(:func:`check_method_options`), the docs' table and the QGIS algorithms' check are made from.

The table is the registry's (:mod:`obscurance.resolvers`): each method's entry names the
options it takes, so a method added there appears here, in ``--method``'s choices and in the
docs' table at once."""

from __future__ import annotations

from typing import Any

from .errors import ParameterError
from .resolvers import method_names, method_option_users
from .resolvers.registry import METHOD_OPTIONS

__all__ = ["METHOD_OPTION_FIELDS", "METHOD_OPTION_USERS", "check_method_options",
           "markdown_table", "methods_taking"]

#: Which methods take each method option, derived from the registry's methods as registered
#: when this module is loaded (:func:`~obscurance.resolvers.method_option_users` asks it
#: anew: the check in :func:`check_method_options`, the docs' table, the QGIS algorithms'
#: check). An option a method does not take is refused, never silently ignored.
METHOD_OPTION_USERS: dict[str, tuple[str, ...]] = method_option_users()
#: The :class:`~obscurance.resolvers.MethodOptions` field of each option of
#: :data:`METHOD_OPTION_USERS`.
METHOD_OPTION_FIELDS = dict(METHOD_OPTIONS)


def methods_taking(option: str) -> str:
    """``--method spline or horizon``: the methods that take ``option``, in words."""
    users = method_option_users()[option]
    return "--method " + " or ".join(users)


def check_method_options(options: Any) -> None:
    """Refuse any option given that ``options.method`` does not take (one line naming the
    methods that use it).

    Raises
    ------
    ParameterError
    """
    for option, users in method_option_users().items():
        field_name = METHOD_OPTION_FIELDS[option]
        if getattr(options, field_name, None) is None or options.method in users:
            continue
        raise ParameterError(f"{option} is used by {methods_taking(option)} only, not by "
                             f"--method {options.method} (drop it, or choose a method that "
                             "uses it)")


def markdown_table() -> str:
    """The Markdown table of which method takes which option (docs/options.md holds it;
    ``python -m obscurance.optiontable`` prints it)."""
    methods = method_names()
    lines = ["| option | " + " | ".join(f"`{m}`" for m in methods) + " |",
             "|---|" + "---|" * len(methods)]
    for option, users in method_option_users().items():
        marks = " | ".join("yes" if m in users else "refused" for m in methods)
        lines.append(f"| `{option}` | {marks} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover - the docs' table
    print(markdown_table(), end="")
