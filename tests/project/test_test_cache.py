"""The tests build their kernels in the checkout's own cache, never in the user's."""

from __future__ import annotations

from pathlib import Path

from conftest import TEST_CACHE, checkout_root

from hemofmu.codegen.cache import cache_folder


def test_kernels_are_cached_under_the_checkout() -> None:
    assert cache_folder() == TEST_CACHE
    assert TEST_CACHE.is_relative_to(checkout_root())
    assert not TEST_CACHE.is_relative_to(Path.home() / ".cache")


def test_the_cache_is_ignored_by_git() -> None:
    ignored = (checkout_root() / ".gitignore").read_text().splitlines()
    assert ".cache/" in ignored
