"""The methods in one place: names, documented options, what each refuses, DEFAULT resolved once."""

import pytest

from o3dface.deform import DEFAULT, DEFORMERS, DeformError
from o3dface.deform.registry import METHODS, method, resolve


def test_every_method_documents_its_options_and_refusals():
    assert list(METHODS) == list(DEFORMERS)
    for name, m in METHODS.items():
        assert m.cls is DEFORMERS[name] and m.cls.name == name
        assert set(m.defaults) == set(m.options) and set(m.choices) <= set(m.options)
        assert m.refuses and all(isinstance(r, str) and r for r in m.refuses) and m.doc


def test_default_is_resolved_here():
    assert resolve() == (DEFAULT[0], DEFAULT[1]) and resolve()[1] is not DEFAULT[1]
    name, opts = resolve(None, {"unit": 10.0})
    assert name == DEFAULT[0] and opts == {**DEFAULT[1], "unit": 10.0}
    assert resolve("rbf", {"sigma": 40}) == ("rbf", {"sigma": 40})          # a named method: options as given


@pytest.mark.parametrize("args, text", [
    (("spline", {}), "unknown method 'spline'; known: laplacian, rbf, rbf-regions"),
    (("rbf", [("sigma", 3)]), "method options must be an object of name: value"),
    (("laplacian", {"sigma": 3}), "laplacian: unknown option 'sigma'; known: weights, anchors, falloff, mouth, "),
    ((None, {"kernal": "exp"}), "laplacian: unknown option 'kernal'"),
])
def test_bad_names_and_options_say_so(args, text):
    with pytest.raises(DeformError) as e:
        resolve(*args)
    assert str(e.value).startswith(text)
    with pytest.raises(DeformError, match="unknown method 'arap'"):
        method("arap")
