"""Every public module imports: the API reference (docs/conf.py) documents each, and a user may import any."""

import importlib
import pkgutil

import pytest

import hlmdp


def public_modules() -> list[str]:
    return [
        m.name
        for m in pkgutil.walk_packages(hlmdp.__path__, "hlmdp.")
        if not any(part.startswith("_") for part in m.name.split("."))
    ]


@pytest.mark.parametrize("name", public_modules())
def test_public_module_imports(name):
    module = importlib.import_module(name)
    for attr in getattr(module, "__all__", []):
        assert hasattr(module, attr), f"{name}.__all__ names {attr!r}, which {name} does not define"
