"""One translation of errors into "corrupt bag" (:func:`hydro_iso.bag.errors.is_damage`): what a
damaged file makes the decoding libraries raise becomes a one-line BagReadError, while the same
exception types raised by a bug in this project keep their traceback."""

from __future__ import annotations

import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import hydro_iso.bag.reader as reader_module
from hydro_iso.bag.errors import BagReadError, is_damage
from hydro_iso.bag.reader import BagReader
from hydro_iso.cli import main


def _raiser_in(module: str, exc: type[Exception]) -> Callable[..., Any]:
    """A function whose frame belongs to ``module`` (as a library's own code would), raising
    ``exc``."""
    namespace: dict[str, Any] = {"__name__": module, "exc": exc}
    exec("def make_reader(*args, **kwargs):\n    raise exc('deep inside')\n", namespace)
    fn: Callable[..., Any] = namespace["make_reader"]
    return fn


@pytest.mark.parametrize("exc", [TypeError, AttributeError, AssertionError])
def test_a_bug_in_this_project_is_not_reported_as_a_corrupt_bag(
        interop_bag: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], exc: type[Exception]) -> None:
    bag = interop_bag("talker")

    def buggy_make_reader(*_a: object, **_k: object) -> None:
        raise exc("a bug")

    monkeypatch.setattr(reader_module, "make_reader", buggy_make_reader)
    with pytest.raises(exc, match="a bug") as info:
        BagReader(bag).close()
    assert "buggy_make_reader" in [f.name for f in traceback.extract_tb(info.tb)]
    with pytest.raises(exc):  # the command line does not swallow it either
        main(["bag", "info", str(bag)])
    assert "corrupt" not in capsys.readouterr().err


@pytest.mark.parametrize("exc", [TypeError, AttributeError, AssertionError])
def test_the_same_error_from_inside_the_mcap_library_is_damage(
        interop_bag: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch,
        exc: type[Exception]) -> None:
    bag = interop_bag("talker")
    monkeypatch.setattr(reader_module, "make_reader", _raiser_in("mcap.reader", exc))
    with pytest.raises(BagReadError, match=f"truncated or corrupt .{exc.__name__}: deep inside"):
        BagReader(bag).close()


def test_is_damage_by_type_and_origin() -> None:
    assert is_damage(EOFError()) and is_damage(KeyError("x"))  # data errors, wherever raised
    assert not is_damage(TypeError("never raised: no traceback, no library frame"))
    for module, expected in (("zstandard", True), ("lz4.frame", True),
                             ("hydro_iso.bag.cdr", False)):
        try:
            _raiser_in(module, TypeError)()
        except TypeError as err:
            assert is_damage(err) is expected, module


def test_a_cut_file_is_still_reported_in_one_line(interop_bag: Callable[[str], Path],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bag = interop_bag("talker")
    mcap = bag / "talker.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    assert main(["bag", "info", str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert "truncated or corrupt" in err and len(err.splitlines()) == 1, err
