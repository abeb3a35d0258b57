"""Caps on untrusted map files and sheets (maps.limits), and the limited worker."""

from __future__ import annotations

import pytest

from maps.io import parse_yaml
from maps.limits import FileRefused, Limits
from maps.safe_load import run_limited
from maps.sheets import read_sheet_bytes


def test_anchor_without_alias_is_fine_alias_is_refused() -> None:
    assert parse_yaml("a: &x 1\n")[1] == {"a": 1}
    with pytest.raises(FileRefused, match="YAML aliases are not allowed") as caught:
        parse_yaml("a: &x 1\nb: *x\n")
    assert caught.value.line == 2


def test_merge_key_through_an_alias_is_refused() -> None:
    with pytest.raises(FileRefused, match=r"aliases are not allowed \(\*base\)"):
        parse_yaml("base: &base {x: 1}\nother:\n  <<: *base\n")


def test_nodes_depth_and_size_are_capped() -> None:
    with pytest.raises(FileRefused, match="more than 10 YAML nodes"):
        parse_yaml("[" + "1," * 20 + "]", Limits(max_yaml_nodes=10))
    with pytest.raises(FileRefused, match="nested deeper than 3 levels"):
        parse_yaml("a: [[[1]]]", Limits(max_yaml_depth=3))
    with pytest.raises(FileRefused, match="larger than 1 MB"):
        parse_yaml("#" * (1024 * 1024 + 1), Limits(max_file_bytes=1024 * 1024))


def test_sheet_rows_over_the_cap_are_refused() -> None:
    sheet = b"floor,from,to,dx,dy,orientation\n" + b"2,1,2,1,0,\n" * 30
    assert len(read_sheet_bytes(sheet, "s.csv", Limits(max_sheet_rows=31))) == 30
    with pytest.raises(FileRefused, match="'CSV' is more than 30 rows"):
        read_sheet_bytes(sheet, "s.csv", Limits(max_sheet_rows=30))


def test_limits_from_env() -> None:
    environ = {"LABFLEET_MAP_TIME_LIMIT_S": "2.5", "LABFLEET_MAP_MAX_SHEET_ROWS": "9"}
    limits = Limits.from_env(environ)
    assert (limits.time_limit_s, limits.max_sheet_rows) == (2.5, 9)
    assert limits.memory_limit_mb == Limits().memory_limit_mb


def test_worker_returns_values_and_raises_the_readers_exceptions() -> None:
    assert run_limited(parse_yaml, "a: 1\n")[1] == {"a": 1}
    with pytest.raises(FileRefused, match="aliases") as caught:
        run_limited(parse_yaml, "a: &x 1\nb: *x\n")
    assert caught.value.line == 2


def test_worker_over_its_memory_is_refused() -> None:
    with pytest.raises(FileRefused, match="needs more than 64 MB of memory"):
        run_limited(bytearray, 512 * 1024 * 1024, limits=Limits(memory_limit_mb=64))


def test_worker_over_its_time_is_killed() -> None:
    import time

    start = time.monotonic()
    with pytest.raises(FileRefused, match=r"took longer than 0\.5 s"):
        run_limited(time.sleep, 30, limits=Limits(time_limit_s=0.5))
    assert time.monotonic() - start < 5
