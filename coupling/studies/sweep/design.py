"""The design of a sweep: which scene keys vary, over what, and the variants that follow.

``--vary KEY=VALUES`` names a scene key by its dotted path, as `gears check --keys` and
the scene errors spell it, with a table array's entry given by its position or its name:

    gears[0].backlash_m              motor.stall_torque_Nm
    gears[bevel].pitch_error.pinion_m
    bearings[armature-front].radial_stiffness_N_per_m

and VALUES one of

    0.2e-3,0.3e-3,0.4e-3      a list
    0.2e-3:0.4e-3:5           a range: start:stop:count, both ends included
    uniform(a,b)              a distribution (--design lhs or sobol, with --samples)
    normal(mu,sigma)
    lognormal(mu,sigma)       ln X ~ normal(mu, sigma): the median is exp(mu)

A KEY may list several paths joined by '+' (``gears[bevel].pitch_error.pinion_m+
gears[bevel].pitch_error.gear_m=uniform(0,90e-6)``): they take the same value.

Designs: ``grid`` (every combination of the lists and ranges), ``lhs`` (a Latin hypercube
of --samples points, scipy.stats.qmc) and ``sobol`` (Saltelli's scheme on a scrambled
Sobol sequence: base matrices A and B of --samples rows and one matrix AB_i per
parameter, (d + 2) N runs, docs/numerics.md "Variance-based sensitivity"). In lhs and
sobol a list or range is drawn from uniformly, each value equally likely.

Each variant has a stable id, a hash of its parameter values, so that a re-run of the same
sweep knows which variants are done.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import warnings
from dataclasses import dataclass
from typing import Any, Optional

from coupling.errors import GearsInputError
from coupling.scene.schema import build
from coupling.scene.spec import Scene

DISTRIBUTIONS = ("uniform", "normal", "lognormal")
DESIGNS = ("grid", "lhs", "sobol")
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[([^\]]+)\])?$")
_CALL = re.compile(r"^(\w+)\((.*)\)$")


@dataclass(frozen=True)
class Parameter:
    """One varied parameter: its key(s) and its values or distribution."""

    keys: tuple[str, ...]
    kind: str                               # 'list' or one of DISTRIBUTIONS
    values: tuple[float, ...] = ()          # a list (a range is expanded to one)
    params: tuple[float, ...] = ()          # a distribution's (a, b) or (mu, sigma)
    text: str = ""

    @property
    def name(self) -> str:
        return "+".join(self.keys)

    def from_unit(self, u: float) -> float:
        """The value at the quantile u in (0, 1)."""
        from scipy import stats

        if self.kind == "list":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        a, b = self.params
        if self.kind == "uniform":
            return a + (b - a) * u
        z = float(stats.norm.ppf(u))
        return a + b * z if self.kind == "normal" else math.exp(a + b * z)


def _number(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise GearsInputError(f"{option}: expected a number, got {text.strip()!r}") from None
    if not math.isfinite(value):
        raise GearsInputError(f"{option}: expected a finite number, got {text.strip()!r}")
    return value


def parse_vary(text: str, scene: Optional[Scene] = None) -> Parameter:
    """One --vary KEY=VALUES; with ``scene``, the keys are checked against it."""
    option = f"--vary {text}"
    if "=" not in text:
        raise GearsInputError(f"{option}: expected KEY=VALUES, e.g. gears[0].backlash_m="
                              "0.2e-3,0.3e-3 or motor.stall_torque_Nm=uniform(0.6,1.0)")
    key, values = (s.strip() for s in text.split("=", 1))
    keys = tuple(k.strip() for k in key.split("+"))
    if not all(keys):
        raise GearsInputError(f"{option}: expected a scene key before '=', e.g. "
                              "gears[0].backlash_m")
    call = _CALL.match(values.replace(" ", ""))
    if call:
        kind, args = call.group(1), call.group(2).split(",")
        if kind not in DISTRIBUTIONS:
            raise GearsInputError(f"{option}: expected a distribution among "
                                  f"{', '.join(DISTRIBUTIONS)}, got {kind!r}")
        if len(args) != 2:
            raise GearsInputError(f"{option}: expected {kind}(a,b) with two numbers, got "
                                  f"{values!r}")
        a, b = (_number(x, option) for x in args)
        if kind == "uniform" and not a < b:
            raise GearsInputError(f"{option}: expected uniform(a,b) with a < b, got {values}")
        if kind != "uniform" and not b > 0:
            raise GearsInputError(f"{option}: expected {kind}(mu,sigma) with sigma > 0, got "
                                  f"{values}")
        p = Parameter(keys, kind, params=(a, b), text=text)
    elif ":" in values:
        parts = values.split(":")
        if len(parts) != 3:
            raise GearsInputError(f"{option}: expected a range start:stop:count, got "
                                  f"{values!r}")
        start, stop = _number(parts[0], option), _number(parts[1], option)
        count = _number(parts[2], option)
        if count != int(count) or count < 2:
            raise GearsInputError(f"{option}: expected a whole count >= 2 in start:stop:count, "
                                  f"got {parts[2]!r}")
        n = int(count)
        p = Parameter(keys, "list", tuple(start + (stop - start) * i / (n - 1) for i in range(n)),
                      text=text)
    else:
        items = [x for x in values.split(",") if x.strip()]
        if not items:
            raise GearsInputError(f"{option}: expected values after '=': a list a,b,c, a "
                                  "range start:stop:count or a distribution such as "
                                  "uniform(a,b)")
        p = Parameter(keys, "list", tuple(_number(x, option) for x in items), text=text)
    if scene is not None:
        table = scene_table(scene)
        for k in keys:
            _locate(table, k, scene.source, option)
    return p


# ----------------------------------------------------------------- scene <-> table
def scene_table(scene: Scene) -> dict:
    """The scene as the TOML table it was built from (None keys left out)."""
    def plain(value):
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                    if f.name != "source" and getattr(value, f.name) is not None}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value
    return plain(scene)


def _locate(table: dict, key: str, file: str, option: str = ""):
    """(the table holding the key's last name, that name) for a dotted path."""
    where = f"{option}: " if option else ""
    node, path = table, ""
    names = key.split(".")
    for depth, segment in enumerate(names):
        m = _SEGMENT.match(segment)
        if not m:
            raise GearsInputError(f"{where}{key}: expected names joined by dots, with an "
                                  f"entry as name[0] or name[its-name], got {segment!r}")
        name, index = m.groups()
        if not isinstance(node, dict):
            raise GearsInputError(f"{where}{key}: {path} is a value, not a table")
        last = depth == len(names) - 1
        if name not in node:
            known = ", ".join(sorted(node))
            raise GearsInputError(f"{where}{key}: {file}: {_join(path, name)}: expected a key "
                                  f"of that table ({known})")
        path = _join(path, name)
        if index is None:
            if last:
                if isinstance(node[name], (dict, list)):
                    raise GearsInputError(f"{where}{key}: expected a number key, but {path} "
                                          "is a table or list")
                return node, name
            node = node[name]
            continue
        items = node[name]
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise GearsInputError(f"{where}{key}: {path} is not a list of tables")
        if re.fullmatch(r"-?\d+", index):
            i = int(index)
            if not 0 <= i < len(items):
                raise GearsInputError(f"{where}{key}: {path}[{i}]: expected an index from 0 "
                                      f"to {len(items) - 1}")
        else:
            names_here = [it.get("name") for it in items]
            if index not in names_here:
                raise GearsInputError(f"{where}{key}: {path}[{index}]: expected the name of "
                                      f"an entry ({', '.join(map(str, names_here))})")
            i = names_here.index(index)
        path = f"{path}[{index}]"
        if last:
            raise GearsInputError(f"{where}{key}: expected a number key after {path}")
        node = items[i]
    raise GearsInputError(f"{where}{key}: expected a key")      # empty path


def _join(path, name):
    return f"{path}.{name}" if path else name


def with_values(scene: Scene, values: dict[str, float], label: str = "") -> Scene:
    """The scene with each key of ``values`` (dotted paths, '+' joins) set, checked as a
    scene file is: a value out of a key's bounds raises SceneError naming the key."""
    table = scene_table(scene)
    for key, value in values.items():
        for k in key.split("+"):
            holder, name = _locate(table, k, scene.source)
            old = holder[name]
            holder[name] = int(round(value)) if isinstance(old, int) and not isinstance(
                old, bool) and float(value).is_integer() else value
    file = f"{scene.source} ({label})" if label else scene.source
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # the plausible-range hints: the user chose them
        out = build(Scene, table, "", file)
    return dataclasses.replace(out, source=scene.source)


# ------------------------------------------------------------------------ designs
@dataclass(frozen=True)
class Variant:
    """One point of the design: its id, its parameter values and, for the Sobol design,
    its place in Saltelli's matrices ('A3', 'B3', 'AB1:3': row 3 of A with column 1 from
    B)."""

    id: str
    values: dict[str, float]
    roles: tuple[str, ...] = ()


def variant_id(values: dict[str, float]) -> str:
    """A stable id from the parameter values (the same in every run and on every machine)."""
    text = json.dumps([[k, repr(float(v))] for k, v in sorted(values.items())])
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def make_design(parameters: list[Parameter], design: str, samples: Optional[int] = None,
                seed: int = 0) -> list[Variant]:
    """The variants of a design, in order; identical points are merged (one run)."""
    if not parameters:
        raise GearsInputError("--vary: expected at least one KEY=VALUES")
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise GearsInputError(f"--vary: each key once, got {', '.join(names)}")
    if design not in DESIGNS:
        raise GearsInputError(f"--design: expected one of {', '.join(DESIGNS)}, got {design!r}")
    rows: list[tuple[dict, str]] = []
    if design == "grid":
        dist = [p.text for p in parameters if p.kind != "list"]
        if dist:
            raise GearsInputError(f"--design grid: expected lists or ranges, got the "
                                  f"distribution {dist[0]!r} (use --design lhs or sobol "
                                  "with --samples)")
        if samples is not None:
            raise GearsInputError("--samples: for --design lhs or sobol; a grid runs every "
                                  "combination of its lists")
        for combo in itertools.product(*(p.values for p in parameters)):
            rows.append((dict(zip(names, combo)), ""))
    else:
        if samples is None or samples < 2:
            raise GearsInputError(f"--design {design}: expected --samples N with N >= 2, got "
                                  f"{samples}")
        from scipy.stats import qmc

        d = len(parameters)
        if design == "lhs":
            unit = qmc.LatinHypercube(d=d, seed=seed).random(samples)
            for i, u in enumerate(unit):
                rows.append(({p.name: p.from_unit(x) for p, x in zip(parameters, u)},
                             f"L{i}"))
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # scipy: balance needs a power of 2
                unit = qmc.Sobol(d=2 * d, scramble=True, seed=seed).random(samples)
            A, B = unit[:, :d], unit[:, d:]
            for i in range(samples):
                rows.append((_point(parameters, A[i]), f"A{i}"))
                rows.append((_point(parameters, B[i]), f"B{i}"))
                for j in range(d):
                    ab = A[i].copy()
                    ab[j] = B[i, j]
                    rows.append((_point(parameters, ab), f"AB{j}:{i}"))
    merged: dict[str, Variant] = {}
    for values, role in rows:
        vid = variant_id(values)
        if vid in merged:
            v = merged[vid]
            merged[vid] = Variant(vid, v.values, v.roles + ((role,) if role else ()))
        else:
            merged[vid] = Variant(vid, values, (role,) if role else ())
    return list(merged.values())


def _point(parameters, u) -> dict:
    return {p.name: p.from_unit(float(x)) for p, x in zip(parameters, u)}


def describe(parameters: list[Parameter]) -> list[dict[str, Any]]:
    return [{"key": p.name, "kind": p.kind, "values": list(p.values),
             "params": list(p.params), "text": p.text} for p in parameters]
