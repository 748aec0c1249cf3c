"""The distribution's package list: every package folder ships, and the built-ins import as `avos_plugins`."""
import importlib.util
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_folder_is_in_the_package_list():
    st = _pyproject()["tool"]["setuptools"]
    listed = set(st["packages"])
    dirs = {imp: Path(d) for imp, d in st["package-dir"].items()}
    want = set()
    for imp, d in dirs.items():
        want |= {".".join([imp, *p.parent.relative_to(ROOT / d).parts]) for p in (ROOT / d).rglob("__init__.py")}
    for top in ("avos_core", "avos_nav"):
        want.add(top)
        want |= {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / top).rglob("__init__.py")}
    missing = sorted(want - listed)
    assert not missing, f"pyproject.toml [tool.setuptools] packages lacks {missing}: a wheel would not ship them"


def test_the_builtins_import_as_avos_plugins_not_plugins():
    spec = importlib.util.find_spec("avos_plugins.prpsearcher")
    assert spec is not None and Path(spec.origin).resolve().parent == (ROOT / "plugins" / "prpsearcher").resolve()
    eps = _pyproject()["project"]["entry-points"]["avos"]
    assert all(v.startswith("avos_plugins.") for v in eps.values()), eps
