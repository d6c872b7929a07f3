"""The public names of ``spr_reference.model`` resolve lazily and are listed sorted."""

from __future__ import annotations

import pytest

import spr_reference.model as model


def test_every_exported_name_resolves() -> None:
    assert list(model.__all__) == sorted(model.__all__)
    for name in model.__all__:
        assert getattr(model, name) is not None


def test_an_unknown_name_raises_attribute_error() -> None:
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        model.nope  # noqa: B018
