"""FMI 2.0 Co-Simulation FMU of a design's sampled-data controller (docs/equations.md §14, ``fuzzyhinf export fmu``).

The FMU holds ``modelDescription.xml``, ``sources/`` (the C export of
:func:`fuzzyhinf.export.export_c`, the FMI wrapper
``templates/fmi2_wrapper.c.in`` and the FMI 2.0 headers FMPy ships) and
``binaries/<platform>/NAME.<so|dylib|dll>`` built here with the system's C
compiler under the strict flags of :data:`~fuzzyhinf.export.native.STRICT_FLAGS`.

Variables: inputs ``y`` and ``r[0]..r[n]`` (the reference and its n
derivatives), outputs ``u`` (``ū_1`` at the present sample) and ``v`` (the
control law at the present state and inputs, the value the next ``doStep``
holds), parameters ``sample_time`` (fixed: the code is generated for it)
and ``adaptation`` (tunable Boolean: false freezes θ_f and θ_g).
"""
from __future__ import annotations

import hashlib
import io
import os
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

from ..design import Design
from ..errors import OptionError
from ..extras import require
from .ccode import check_prefix, controller_texts
from .ctext import header_values, render

__all__ = ["export_fmu"]

FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def fmi_headers() -> Path:
    """The folder of the FMI 2.0 headers shipped with FMPy (``fmpy/c-code``)."""
    fmpy = require("fmpy")
    folder = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    if not all((folder / h).is_file() for h in FMI2_HEADERS):
        raise FileNotFoundError(f"FMI 2.0 headers not found in {folder} (is FMPy installed?)")
    return folder


def _variable(name, vr, causality, variability, description, start=None, kind="Real", initial=None):
    attrs = f'name="{escape(name)}" valueReference="{vr}" causality="{causality}" variability="{variability}"'
    attrs += f' initial="{initial}"' if initial else ""
    start_attr = "" if start is None else f' start="{start}"'
    inner = f"<{kind}{start_attr}/>"
    return (f'    <ScalarVariable {attrs} description="{escape(description)}">{inner}</ScalarVariable>')


def model_variables(part) -> str:
    """The ``<ScalarVariable>`` list: y, r[0..n] (inputs), u, v (outputs), sample_time, adaptation."""
    n = part.n
    rows = [_variable("y", 0, "input", "continuous", "measured output y_m(t_k)", "0")]
    rows += [_variable(f"r[{i}]", 1 + i, "input", "continuous",
                       "reference y_d(t_k)" if i == 0 else f"reference derivative y_d^({i})(t_k)", "0")
             for i in range(n + 1)]
    rows += [_variable("u", n + 2, "output", "discrete", "u = ubar_1 at the present sample (u = v when m = 0)"),
             _variable("v", n + 3, "output", "discrete", "v = u^(m): the control law at the present state and inputs"),
             _variable("sample_time", n + 4, "parameter", "fixed", "T_s, s (fixed by the export)",
                       repr(part.sample_time), initial="exact"),
             _variable("adaptation", 0, "parameter", "tunable", "false freezes theta_f and theta_g", "true",
                       kind="Boolean", initial="exact")]
    return "\n".join(rows)


def fmu_files(part, name: str) -> dict:
    """The FMU's members: archive name -> bytes (without the binary)."""
    texts = controller_texts(part, name)
    values = header_values(part, name, False)
    digest = hashlib.sha256(texts["source"].encode()).hexdigest()
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"fuzzyhinf:{digest}")) + "}"
    n = part.n
    values.update({"GUID": guid, "VR_U": n + 2, "VR_V": n + 3, "VR_TS": n + 4, "STOP_TIME": repr(float(part.design.T)),
                   "VARIABLES": model_variables(part), "IDX_U": n + 3, "IDX_V": n + 4,
                   "INPUT_INDICES": " ".join(str(i) for i in range(1, n + 3))})
    files = {"modelDescription.xml": render("modelDescription.xml.in", values),
             f"sources/{name}.c": texts["source"], f"sources/{name}.h": texts["header"],
             f"sources/fmi2_{name}.c": render("fmi2_wrapper.c.in", values)}
    out = {k: v.encode("utf-8") for k, v in files.items()}
    for header in FMI2_HEADERS:
        out[f"sources/{header}"] = (fmi_headers() / header).read_bytes()
    return out


def _platform() -> tuple[str, str]:
    """FMI platform folder and shared-library suffix (``linux64``, ``.so``) of this machine."""
    fmpy = require("fmpy")
    return fmpy.platform, fmpy.sharedLibraryExtension


def export_fmu(design: Design, path, sample_time: float | None = None, substeps: int | None = None) -> Path:
    """Write an FMI 2.0 Co-Simulation FMU of the design's sampled-data controller.

    Parameters
    ----------
    design : Design or path-like
    path : path-like
        ``NAME.fmu``; NAME (the model identifier and C prefix) must be a C
        identifier.  Written atomically; the caller applies the output policy.
    sample_time, substeps :
        As :func:`fuzzyhinf.export.export_c`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OptionError
        A bad name (option ``-o``), ``sample_time`` or ``substeps``.
    RuntimeError
        The C compiler failed (its messages included).
    """
    from ..controller_part import ControllerPart
    from ..files import atomic_write_bytes
    from .native import compile_c
    target = Path(path)
    if target.suffix != ".fmu":
        raise OptionError("-o", os.fspath(path), "a file name ending in .fmu")
    try:
        name = check_prefix(target.stem)
    except OptionError:
        raise OptionError("-o", os.fspath(path), "NAME.fmu with NAME the FMU's model identifier, a C identifier CasADi "
                          "accepts: letters and digits, starting with a letter, single '_' between them (no '__', "
                          "no leading or trailing '_')") from None
    from ..design import load_design
    design = design if isinstance(design, Design) else load_design(design)
    part = ControllerPart(design, sample_time=sample_time, substeps=substeps)
    files = fmu_files(part, name)
    platform, suffix = _platform()
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-fmu-") as tmp:
        src = Path(tmp)
        for member, data in files.items():
            if member.startswith("sources/"):
                (src / Path(member).name).write_bytes(data)
        binary = compile_c([src / f"{name}.c", src / f"fmi2_{name}.c"], src / f"{name}{suffix}", include=[src])
        files[f"binaries/{platform}/{name}{suffix}"] = binary.read_bytes()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for member in sorted(files):
            archive.writestr(member, files[member])
    atomic_write_bytes(target, buffer.getvalue())
    return target
