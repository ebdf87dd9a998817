"""``obscurance warm-up``: compile the kernels ahead of the first run (see
:mod:`obscurance.warmup`)."""

from __future__ import annotations

import click

from .options import echo
from ..errors import ObscuranceError

__all__ = ["report_warm_up", "warm_up_command"]


def report_warm_up(quiet: bool = False) -> None:
    """Warm up and say in one line what was done (the compile notice comes before it)."""
    from ..kernel_cache import configure_notice
    from ..warmup import warm_up

    configure_notice(quiet=quiet)
    try:
        done = warm_up()
    except ObscuranceError as exc:  # pragma: no cover - the synthetic DEMs are valid
        raise click.ClickException(f"warm-up failed: {exc}") from None
    if quiet:
        return
    where = done.location.folder
    if where is None:
        echo(f"compiled the kernels in memory in {done.seconds:.1f} s: nothing could be kept "
             "(no writable cache folder), so each run compiles them again")
    elif done.compiled:
        echo(f"compiled the kernels in {done.seconds:.1f} s; cached in {where}")
    else:
        echo(f"the kernels are compiled already (loaded in {done.seconds:.1f} s from {where})")


@click.command(name="warm-up")
@click.option("--quiet", "-q", is_flag=True, help="Say nothing (but a warning).")
def warm_up_command(quiet: bool) -> None:
    """Compile every kernel the commands use, once, so that the first run starts at once.

    The compiled kernels are cached per user ($XDG_CACHE_HOME/obscurance or ~/.cache/obscurance;
    $OBSCURANCE_CACHE_DIR overrides it), keyed by the version and the kernels' sources; later
    runs load them. Without a writable folder the kernels compile in memory in every run.
    """
    report_warm_up(quiet)
