"""The trusstouch MAVLink dialect: ``trusstouch.xml`` (common.xml and the
``TRUSSTOUCH_RECOGNITION`` message), generated for Python by pymavlink's mavgen on first use
and cached per XML digest, then registered where pymavlink looks for dialects."""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import ModuleType

import pymavlink
import pymavlink.dialects.v20
from pymavlink.generator import mavgen, mavparse

from trusstouch.skills.errors import InputError

DIALECT = "trusstouch"
XML = Path(__file__).with_name(f"{DIALECT}.xml")
_INCLUDES = ("common.xml", "standard.xml", "minimal.xml")
_MODULE = f"pymavlink.dialects.v20.{DIALECT}"


def generate(out_dir: Path) -> Path:
    """Run mavgen (Python 3, MAVLink 2, validating) on the dialect into ``out_dir``; the
    module's path. The XML's includes come from the installed pymavlink."""
    out_dir.mkdir(parents=True, exist_ok=True)
    shipped = Path(pymavlink.__file__).parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        for name in _INCLUDES:
            shutil.copy(shipped / name, Path(tmp) / name)
        xml = Path(tmp) / XML.name
        shutil.copy(XML, xml)
        out = out_dir / f"{DIALECT}.py"
        opts = mavgen.Opts(str(out), wire_protocol=mavparse.PROTOCOL_2_0, language="Python3")
        with contextlib.redirect_stdout(io.StringIO()) as said:
            if not mavgen.mavgen(opts, [str(xml)]):
                raise RuntimeError(f"mavgen failed on {XML}:\n{said.getvalue()}")
    return out


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    digest = hashlib.sha256(XML.read_bytes() + pymavlink.__version__.encode()).hexdigest()
    return Path(base) / "trusstouch" / "mavlink" / digest[:16]


def load() -> ModuleType:
    """The generated dialect module, registered as ``pymavlink.dialects.v20.trusstouch`` so
    that ``mavutil.mavlink_connection(dialect="trusstouch")`` (and MAVProxy) find it."""
    os.environ["MAVLINK20"] = "1"  # pymavlink's switch to MAVLink 2 (signing, 24-bit ids)
    if _MODULE in sys.modules:
        return sys.modules[_MODULE]
    target = _cache_dir()
    if not (target / f"{DIALECT}.py").exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=target.parent))
        generate(staging)
        try:
            staging.rename(target)  # atomic: a reader sees no half-written module
        except OSError:  # another process won the race
            shutil.rmtree(staging, ignore_errors=True)
    spec = importlib.util.spec_from_file_location(_MODULE, target / f"{DIALECT}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[_MODULE] = module
    spec.loader.exec_module(module)
    setattr(pymavlink.dialects.v20, DIALECT, module)
    return module


def run_mavproxy(argv: list[str]) -> int:
    """MAVProxy (a ground station, when installed) in this process, with the dialect loaded
    so that it decodes ``TRUSSTOUCH_RECOGNITION``: ``argv`` as MAVProxy's own options."""
    import runpy

    if importlib.util.find_spec("MAVProxy") is None:
        raise InputError("MAVProxy is not installed: pip install 'trusstouch[gcs]'")
    load()
    sys.argv = ["mavproxy.py", f"--dialect={DIALECT}", *argv]
    try:
        runpy.run_module("MAVProxy.mavproxy", run_name="__main__")
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 0
    return 0
