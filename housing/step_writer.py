"""Geometry built in gmsh, written as a STEP file with named parts.

The built-in housings (``meshes/``) are geometry builders: functions that take a gmsh model
and return {entity tag: part name}. This module runs them in a gmsh session and writes the
result as STEP (AP214, millimetres), each product named after its part, so that gmsh's
reader hands the names back as the entities' names and the materials find their volumes by
name, exactly as for a user's CAD file.
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

from .gmsh_session import gmsh_session, quiet_stdout

log = logging.getLogger(__name__)


def write_named_step(path, build, dim: int, name: str) -> Path:
    """Write the entities of dimension ``dim`` that ``build(model)`` makes in a new gmsh
    model (it returns {tag: part name}) to ``path`` as STEP, each product named after its
    part and the root product ``name``; returns the path.

    The file is byte-for-byte the same on every call: the HEADER's time stamp and OCC's
    process-wide counters are replaced by fixed values.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with gmsh_session() as gmsh:
        gmsh.model.add(name)
        part = build(gmsh.model)
        order = [t for _, t in gmsh.model.getEntities(dim)]
        tmp = path.with_name(path.name + ".tmp.step")
        # OCC's STEP writer takes the model's unit from a process-wide setting that the last
        # STEP import left behind (metres, in housing.cad_import): say millimetres explicitly
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
        with quiet_stdout():                # OCC's writer talks on fd 1
            gmsh.write(str(tmp))
        gmsh.model.remove()
    text = tmp.read_text()
    tmp.unlink()
    # OCC names the root product '... 1' and the solids (faces) '... 1.<i>' in entity order;
    # give them the part names, which OCC's reader hands back as the entities' names.
    names = {str(i + 1): part[t] for i, t in enumerate(order)}

    def rename(m):
        sub = m.group(2)
        name_ = name if sub is None else names[sub[1:]]
        return f"PRODUCT('{name_}',\n  '{name_}'"
    # (the root's number counts the writes in this process: 1, 2, ...)
    text, n = re.subn(r"PRODUCT\('(Open CASCADE STEP translator [0-9.]+ [0-9]+)(\.[0-9]+)?',"
                      r"\s*'[^']*'", rename, text)
    if n != len(order) + 1:
        raise RuntimeError(f"unexpected STEP product structure from OCC ({n} products)")
    # the assembly occurrences are numbered by a process-wide counter too
    counter = iter(range(1, 100000))
    text = re.sub(r"NEXT_ASSEMBLY_USAGE_OCCURRENCE\('[0-9]+'",
                  lambda m: f"NEXT_ASSEMBLY_USAGE_OCCURRENCE('{next(counter)}'", text)
    text = re.sub(r"FILE_NAME\('[^']*','[^']*'", f"FILE_NAME('{name}',"
                  "'2000-01-01T00:00:00'", text, count=1)
    path.write_text(text)
    log.info("wrote %s (%s)", path, name)
    return path
