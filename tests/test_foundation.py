"""Foundation: libLLVM discovery, variants and registration, parameters, plugin docs, scenes."""
import importlib
import os
import subprocess
import sys

import pytest

import mi_gems
import mitsuba as mi
from mi_gems import _llvm, registry
from mi_gems.params import Param, ParamError, param_table, parse_props
from mi_gems.paths import list_scenes


# ---------------------------------------------------------------- libLLVM discovery
def _touch(d, name):
    p = d / name
    p.write_bytes(b"\x7fELF fake")
    return p


@pytest.mark.parametrize("name,version", [
    ("libLLVM-19.so", 19), ("libLLVM-19.so.1", 19), ("libLLVM.so.19.1", 19),
    ("libLLVM-15.0.7.so", 15), ("libLLVM.18.dylib", 18), ("libLLVM-14.so", 14),
    ("libLTO.so", None), ("libLLVMSupport.a", None)])
def test_llvm_version_parsing(name, version):
    assert _llvm.parse_version("/x/" + name) == version


def test_llvm_only_old_versions_is_a_clear_error(tmp_path):
    _touch(tmp_path, "libLLVM-14.so.1")
    _touch(tmp_path, "libLLVM-15.so")
    with pytest.raises(_llvm.LLVMNotFoundError) as e:
        _llvm.find_libllvm(environ={}, search_dirs=[str(tmp_path)])
    msg = str(e.value)
    assert "14" in msg and "15" in msg and ">= 16" in msg
    assert "apt-get install -y libllvm19" in msg
    assert "\n" not in msg


def test_llvm_newest_suitable_wins(tmp_path):
    _touch(tmp_path, "libLLVM-15.so")
    _touch(tmp_path, "libLLVM-17.so")
    good = _touch(tmp_path, "libLLVM.so.19.1")
    path, v = _llvm.find_libllvm(environ={}, search_dirs=[str(tmp_path)])
    assert v == 19 and path == str(good)


def test_llvm_user_setting_wins(tmp_path):
    _touch(tmp_path, "libLLVM-19.so")
    mine = _touch(tmp_path, "libLLVM-15.so")
    path, v = _llvm.find_libllvm(environ={"DRJIT_LIBLLVM_PATH": str(mine)},
                                 search_dirs=[str(tmp_path)])
    assert path == str(mine)
    with pytest.raises(_llvm.LLVMNotFoundError, match="does not exist"):
        _llvm.find_libllvm(environ={"DRJIT_LIBLLVM_PATH": str(tmp_path / "nope.so")})


def test_import_without_llvm_fails_cleanly(tmp_path):
    """A fake folder with only an old libLLVM: `import mi_gems` raises, never aborts."""
    _touch(tmp_path, "libLLVM-14.so.1")
    env = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    env["MI_GEMS_LLVM_SEARCH_PATH"] = str(tmp_path)
    r = subprocess.run([sys.executable, "-c", "import mi_gems"], capture_output=True,
                       text=True, env=env, timeout=120)
    assert r.returncode == 1, r.stderr           # an exception, not a signal (abort = -6)
    assert "LLVMNotFoundError" in r.stderr and "apt-get install -y libllvm19" in r.stderr
    # the command line reports it in one line
    exe = os.path.join(os.path.dirname(sys.executable), "mi-gems")
    r = subprocess.run([exe, "info"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("mi-gems:") and "Traceback" not in r.stderr


def test_llvm_in_use_is_recent():
    assert mi_gems.LLVM_VERSION is None or mi_gems.LLVM_VERSION >= 16
    assert os.environ["DRJIT_LIBLLVM_PATH"] == mi_gems.LLVM_PATH


# ---------------------------------------------------------------- variants and registration
def test_default_variant():
    assert mi.variant() == "llvm_ad_rgb"


def test_registration_is_idempotent():
    count = dict(registry.REGISTRATION_COUNT)
    assert registry.register_all() is False          # same variant: no work
    mi_gems.set_variant("llvm_ad_rgb")
    assert registry.REGISTRATION_COUNT == count


def test_variant_switch_reregisters():
    before = registry.REGISTRATION_COUNT.get("llvm_ad_rgb", 0)
    mi.set_variant("scalar_rgb")                      # through Mitsuba: the callback fires
    assert registry.REGISTRATION_COUNT.get("scalar_rgb", 0) >= 1
    mi_gems.set_variant("llvm_ad_rgb")
    assert registry.REGISTRATION_COUNT["llvm_ad_rgb"] == before + 1
    assert mi.variant() == "llvm_ad_rgb"


def test_unknown_variant_is_clear():
    with pytest.raises(ValueError, match="not available"):
        mi_gems.set_variant("llvm_ad_nonsense")


def _plugin_files() -> list[str]:
    """Every plugin module in plugins/, from the file system (not from what registered)."""
    import mi_gems.plugins as pk
    from pathlib import Path
    return sorted(f"mi_gems.plugins.{f.stem}" for f in Path(pk.__path__[0]).glob("*.py")
                  if not f.stem.startswith("_"))


def _registered(modname: str) -> list[str]:
    return [n for n, i in registry.PLUGINS.items() if i["module"] == modname]


def test_no_plugin_module_failed():
    assert registry.FAILED == {}, registry.FAILED


def test_every_plugin_module_registers_one_plugin():
    files = _plugin_files()
    assert len(files) >= 10 and registry.plugin_modules() == files
    for m in files:
        assert len(_registered(m)) == 1, f"{m} registers {_registered(m)}"


@pytest.mark.parametrize("modname", _plugin_files())
def test_plugin_docstrings_carry_parameter_tables(modname):
    """Every plugin module (every file of plugins/, loaded or not) has a parameter table
    naming every Param of every table the module holds."""
    assert _registered(modname), f"{modname} registered no plugin ({registry.FAILED.get(modname)})"
    mod = sys.modules[modname]
    doc = mod.__doc__ or ""
    assert "pluginparameters" in doc, f"{modname} has no parameter table"
    cls = registry.PLUGINS[_registered(modname)[0]]["cls"]
    specs = [v for k, v in list(vars(mod).items()) + list(vars(cls).items())
             if k.endswith("SPEC") and isinstance(v, (list, tuple))]
    for spec in specs:
        for p in spec:
            if isinstance(p, Param):
                assert p.name in doc, f"{modname} docstring does not document '{p.name}'"


@pytest.mark.parametrize("modname", _plugin_files())
def test_every_plugin_has_xml_and_python_examples_that_load(modname, monkeypatch):
    """Every plugin's docstring ends with an XML and a mi.load_dict example (the form of
    CONTRIBUTING.md), and both, loaded as they are, instantiate the plugin."""
    from mi_gems.plugindoc import (PYTHON_HEADING, XML_HEADING, load_xml_example,
                                   parse_docstring, run_python_example)
    assert _registered(modname), f"{modname} registered no plugin"
    name = _registered(modname)[0]
    doc = parse_docstring(sys.modules[modname].__doc__ or "")
    assert doc["xml"], f"{modname}: no '{XML_HEADING}' block at the end of the docstring"
    assert doc["python"], f"{modname}: no '{PYTHON_HEADING}' block at the end of the docstring"
    assert f'type="{name}"' in doc["xml"] and "mi.load_dict(" in doc["python"]
    cls = registry.PLUGINS[name]["cls"]
    made = []
    init = cls.__init__

    def counting_init(self, props, _init=init):
        made.append(name)
        _init(self, props)
    monkeypatch.setattr(cls, "__init__", counting_init)
    load_xml_example(doc["xml"])
    assert made, f"{modname}: the XML example does not instantiate {name}"
    made.clear()
    run_python_example(doc["python"])
    assert made, f"{modname}: the Python example does not instantiate {name}"


def test_unsupported_variant_message():
    class Dummy(mi.BSDF):
        def __init__(self, props):
            super().__init__(props)
    registry.register_plugin("bsdf", "mi_gems_test_dummy", Dummy, variants=("cuda_ad_rgb",))
    try:
        with pytest.raises(RuntimeError, match="mi_gems_test_dummy: variant 'llvm_ad_rgb' is not supported"):
            mi.load_dict({"type": "mi_gems_test_dummy"})
    finally:
        registry.PLUGINS.pop("mi_gems_test_dummy", None)


# ---------------------------------------------------------------- parameters
SPEC = [Param("eta", float, 1.55, "index", range=(1.0, 3.0)),
        Param("count", int, 4, "count", range=(1, 64)),
        Param("mode", str, "a", "mode", choices=("a", "b")),
        Param("on", bool, True, "flag"),
        Param("colour", "rgb", (0.1, 0.2, 0.3), "colour", range=(0.0, None))]


class _Props(dict):
    def mark_queried(self, k):
        pass


def test_params_defaults_and_values():
    v = parse_props("demo", _Props(eta=2.0, colour=[0.5, 0.5, 0.5]), SPEC)
    assert v == {"eta": 2.0, "count": 4, "mode": "a", "on": True, "colour": (0.5, 0.5, 0.5)}


@pytest.mark.parametrize("props,match", [
    ({"eta": 0.5}, r"demo: parameter 'eta' = 0.5 is out of range \[1, 3\]"),
    ({"eta": float("nan")}, r"parameter 'eta' = nan is out of range"),
    ({"count": 2.5}, r"parameter 'count' = 2.5 must be an integer, \[1, 64\]"),
    ({"mode": "c"}, r"parameter 'mode' = 'c' is not one of 'a', 'b'"),
    ({"on": 3}, r"parameter 'on' = 3 must be a boolean"),
    ({"colour": (-1, 0, 0)}, r"parameter 'colour' = \(-1, 0, 0\) is out of range \[0, inf\]"),
    ({"bogus": 1}, r"parameter 'bogus' is unknown \(accepted parameters: colour, count, eta, mode, on\)"),
])
def test_params_errors(props, match):
    with pytest.raises(ParamError, match=match) as e:
        parse_props("demo", _Props(props), SPEC)
    assert "\n" not in str(e.value)


def test_params_from_mitsuba_properties():
    p = mi.Properties("demo")
    p["eta"] = 1.3
    p["colour"] = mi.ScalarColor3f(0.2, 0.3, 0.4)
    v = parse_props("demo", p, SPEC)
    assert v["eta"] == pytest.approx(1.3) and v["colour"] == pytest.approx((0.2, 0.3, 0.4))


def test_param_table_lists_everything():
    t = param_table(SPEC)
    assert t.startswith(".. pluginparameters::")
    for p in SPEC:
        assert f" * - {p.name}" in t


# ---------------------------------------------------------------- scenes
@pytest.mark.parametrize("path", list_scenes(), ids=lambda p: p.name)
def test_every_bundled_scene_loads(path):
    """Every bundled scene is well-formed XML for any parser (no double hyphen inside a
    comment: Mitsuba's parser lets it through, ElementTree, and with it load_scene's film
    override, does not), declares spp, width and height, and loads."""
    import xml.etree.ElementTree as ET
    ET.parse(path)
    text = path.read_text()
    for d in ("spp", "width", "height"):
        assert f'<default name="{d}"' in text, f"{path.name} lacks <default name=\"{d}\">"
    scene = mi.load_file(str(path), width="16", height="16", spp="1")
    assert scene.sensors()


@pytest.mark.parametrize("variant", ["scalar_rgb", "llvm_ad_spectral"])
def test_other_variants_fail_clearly_or_load(variant):
    """In another variant every plugin either loads or fails with a line naming it."""
    from mi_gems.errors import one_line
    mi_gems.set_variant(variant)
    try:
        assert registry.FAILED == {}
        assert len(registry.PLUGINS) == len(_plugin_files())
        for name in sorted(registry.PLUGINS):
            try:
                mi.load_dict({"type": name})
            except Exception as e:
                assert f"{name}:" in one_line(e), one_line(e)
    finally:
        mi_gems.set_variant("llvm_ad_rgb")


@pytest.mark.parametrize("path", list_scenes(), ids=lambda p: p.name)
def test_every_bundled_scene_renders(path):
    """A tiny render of every bundled scene: finite, not black."""
    import numpy as np
    from mi_gems.render import load_scene, render
    img = render(load_scene(str(path), size=(12, 8), spp=2))
    assert img.shape[:2] == (8, 12)
    assert np.all(np.isfinite(img)) and img[..., :3].mean() > 1e-3


def test_readme_layout_table_names_every_subpackage():
    """The README's layout table matches the tree: every subpackage of mi_gems is named in it,
    and every `mi_gems/...` path it names exists."""
    import pathlib
    import re
    root = pathlib.Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    table = readme[readme.index("## Layout"):readme.index("## ", readme.index("## Layout") + 3)]
    rows = [ln.split("|")[1] for ln in table.splitlines() if ln.startswith("| `")]
    named = set()
    for cell in rows:
        parts = re.findall(r"`([^`]+)`", cell)
        # `mi_gems/hair/`, `post/`: the names after the first are relative to its folder
        base = "mi_gems/" if parts and parts[0].startswith("mi_gems/") else ""
        for part in parts:
            path = part if part.startswith("mi_gems/") or not base else base + part
            named.add(path.rstrip("/"))
    subpackages = {f"mi_gems/{p.name}" for p in (root / "mi_gems").iterdir()
                   if p.is_dir() and (p / "__init__.py").exists()}
    assert subpackages <= named, sorted(subpackages - named)
    missing = [n for n in named if not (root / n).exists()]
    assert not missing, missing
