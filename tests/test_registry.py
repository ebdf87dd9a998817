"""The methods by name: an option of one method is refused by the others, an unknown name is
refused with the registered ones, a method registered from its own module is what ``resolve``
runs, and the option table, ``--method``'s choices and the docs' table follow the entries."""

import click
import pytest
from conftest import assert_one_line_error, invoke_all

from obscurance.cli.options import method_options
from obscurance.errors import ParameterError
from obscurance.io.reading import describe_dem
from obscurance.optiontable import check_method_options, markdown_table
from obscurance.params import MethodOptions, resolve
from obscurance.resolvers import method_entry, method_option_users, registry


@pytest.mark.parametrize("method", ["multiscale", "spline"])
def test_an_option_of_another_method_is_a_usage_error(tmp_path, dem_path, method):
    out = tmp_path / "o.tif"
    [proc] = invoke_all(["run", dem_path, out, "--method", method,
                         "--horizon-algorithm", "exact"])
    assert_one_line_error(proc, 2, "--horizon-algorithm is used by --method horizon only",
                          f"not by --method {method}")
    assert not out.exists()


def test_an_unknown_method_names_the_registered_ones(dem_path):
    with pytest.raises(ParameterError, match="unknown method 'nope'; use one of "
                                             "multiscale, spline, horizon"):
        resolve(MethodOptions(method="nope"), describe_dem(str(dem_path)))


def test_the_entries_state_the_table_of_who_takes_what():
    """Written out here, from the methods' definitions (not from the registry): the paper's
    C is the spline's alone, k the spline's and the integral's, the horizon search the
    horizon's; every method takes the ground scale and the heights."""
    every = ("multiscale", "spline", "horizon")
    assert method_option_users() == {
        "--piece-size": every, "--offset": ("spline",), "--decay": ("spline", "horizon"),
        "--directions": ("horizon",), "--radius": ("horizon",),
        "--horizon-algorithm": ("horizon",), "--z-unit": every, "--z-factor": every}
    assert method_entry("spline").piece_per_scale == 0.5
    assert method_entry("multiscale").piece_per_scale == 1.0


@pytest.fixture
def flat_method(monkeypatch):
    """A method ``flat`` registered as a method module would register it: pieces of 3 S, and
    ``--radius`` among its options."""
    seen = {}

    class Flat:
        name = "flat"

    def resolve_flat(options, scale):
        seen["piece"] = (scale.piece_x, scale.piece_y, round(scale.piece_m, 6))
        seen["radius"] = options.radius
        return Flat(), ["method: flat"]

    entry = registry.MethodEntry(name="flat", summary="a test", adapter=Flat,
                                 resolve=resolve_flat, piece_per_scale=3.0,
                                 options=("--radius",))
    monkeypatch.setitem(registry._ENTRIES, "flat", entry)
    return entry, Flat, seen


def test_a_registered_method_is_resolved_with_the_piece_it_asks_for(dem_path, flat_method):
    """resolve gives the method's resolver the default piece scaled by the entry's
    piece_per_scale (S = 32 px on this 10 m grid, so 3 x S = 96 px)."""
    entry, flat, seen = flat_method
    resolution = resolve(MethodOptions(method="flat", radius="5px"),
                         describe_dem(str(dem_path)))
    assert isinstance(resolution.method, flat) and resolution.details == ("method: flat",)
    assert seen == {"piece": (96, 96, 960.0), "radius": "5px"}
    with pytest.raises(ValueError, match="registered twice"):
        registry.register(entry)


def test_a_registered_method_joins_the_table_the_check_and_the_choices(flat_method):
    assert method_option_users()["--radius"] == ("horizon", "flat")
    assert method_option_users()["--offset"] == ("spline",)
    check_method_options(MethodOptions(method="flat", radius="5px"))
    with pytest.raises(ParameterError, match="--offset is used by --method spline only, "
                                             "not by --method flat"):
        check_method_options(MethodOptions(method="flat", offset="-1m"))
    assert markdown_table().splitlines()[0] == ("| option | `multiscale` | `spline` | "
                                                "`horizon` | `flat` |")
    command = click.command()(method_options(lambda method_opts: None))
    [choice] = [p for p in command.params if p.name == "method"]
    assert list(choice.type.choices) == ["multiscale", "spline", "horizon", "flat"]
    assert choice.default == "multiscale" and "flat: a test." in choice.help


def test_an_option_that_is_no_method_option_is_refused_at_registration():
    with pytest.raises(ValueError, match="--radii is no method option"):
        registry.register(registry.MethodEntry(name="bad", summary="", adapter=object,
                                               resolve=lambda o, s: (None, []),
                                               options=("--radii",)))
    assert "bad" not in registry.method_names()


@pytest.mark.parametrize("name", ["multiscale", "spline", "horizon"])
def test_each_method_names_kernel_modules_that_exist(name):
    """What the first run precompiles is the method's entry's modules: each must be one."""
    import importlib.util

    kernels = method_entry(name).kernels
    assert kernels and all(importlib.util.find_spec(module) for module in kernels)
