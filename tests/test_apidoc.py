"""The API reference generated from the docstrings covers every public object."""

from __future__ import annotations

import pkgutil

import vesph_jax
from vesph_jax import apidoc


def test_every_public_object_has_a_docstring():
    assert apidoc.missing() == []


def test_reference_lists_every_module():
    found = {
        m.name
        for m in pkgutil.walk_packages(vesph_jax.__path__, "vesph_jax.")
        if not m.ispkg and m.name != "vesph_jax.apidoc"
    }
    assert found <= set(apidoc.MODULES), sorted(found - set(apidoc.MODULES))
    text = apidoc.markdown()
    assert "### `def fit(" in text and "### `class FitProblem(" in text
    # jitted functions are listed too, with their own signatures
    assert "### `def rollout(st: 'ParticleState', nbrs" in text and "### `def initialise(" in text
