"""Which method takes which option: the one table the command line's check
(:func:`check_method_options`), the docs' table and the QGIS algorithms' check are made from."""

from __future__ import annotations

from typing import Any

from .errors import ParameterError

__all__ = ["METHOD_OPTION_FIELDS", "METHOD_OPTION_USERS", "check_method_options",
           "methods_taking"]

#: Which methods take each method option (the one source of truth: the check in
#: :func:`check_method_options`, the docs' table, the QGIS algorithms' check). An option a
#: method does not take is refused, never silently ignored.
METHOD_OPTION_USERS: dict[str, tuple[str, ...]] = {
    "--piece-size": ("multiscale", "spline", "horizon"),
    "--offset": ("spline",),
    "--decay": ("spline", "horizon"),
    "--directions": ("horizon",),
    "--radius": ("horizon",),
    "--horizon-algorithm": ("horizon",),
    "--z-unit": ("multiscale", "spline", "horizon"),
    "--z-factor": ("multiscale", "spline", "horizon"),
}
#: The :class:`MethodOptions` field of each option of :data:`METHOD_OPTION_USERS`.
METHOD_OPTION_FIELDS = {option: option[2:].replace("-", "_") for option in METHOD_OPTION_USERS}


def methods_taking(option: str) -> str:
    """``--method spline or horizon``: the methods that take ``option``, in words."""
    users = METHOD_OPTION_USERS[option]
    return "--method " + " or ".join(users)


def check_method_options(options: Any) -> None:
    """Refuse any option given that ``options.method`` does not take (one line naming the
    methods that use it).

    Raises
    ------
    ParameterError
    """
    for option, users in METHOD_OPTION_USERS.items():
        field_name = METHOD_OPTION_FIELDS[option]
        if getattr(options, field_name, None) is None or options.method in users:
            continue
        raise ParameterError(f"{option} is used by {methods_taking(option)} only, not by "
                             f"--method {options.method} (drop it, or choose a method that "
                             "uses it)")


def markdown_table() -> str:
    """The Markdown table of which method takes which option (docs/options.md holds it;
    ``python -m obscurance.optiontable`` prints it)."""
    methods = ("multiscale", "spline", "horizon")
    lines = ["| option | " + " | ".join(f"`{m}`" for m in methods) + " |",
             "|---|" + "---|" * len(methods)]
    for option, users in METHOD_OPTION_USERS.items():
        marks = " | ".join("yes" if m in users else "refused" for m in methods)
        lines.append(f"| `{option}` | {marks} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover - the docs' table
    print(markdown_table(), end="")
