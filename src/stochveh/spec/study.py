"""Study files: validation (pydantic) and resolution into run specs.

See README "Study-file reference" for every key. Resolution order of a run's parameters
(STYLE.md rule 5): preset < model file < study ``[model].set`` < command line ``--set`` <
grid condition < design factor.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import AliasChoices, BaseModel, ConfigDict, Field, field_validator

from ..errors import SpecError
from ..params import ParameterTree, flatten
from ..uq.distributions import DIST_KEYS, Marginal, make_marginal
from .common import parse_cli_value, read_toml, read_toml_text, validate_model

SECTIONS = ("model", "terrain", "scenario")


class _Strict(BaseModel):
    # strict types at the file edge: TOML has real booleans and numbers, so "yes" is never true and
    # "3" never a number (an int is still accepted where a float is expected)
    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, strict=True)


class ModelSection(_Strict):
    template: str | None = None
    preset: str | None = None
    file: str | None = None
    set: dict[str, Any] = Field(default_factory=dict)


#: default bound on the number of runs of a study (``design.max_runs`` raises it)
MAX_RUNS = 100_000
#: bound on the output samples of one run and channel (duration x output rate)
MAX_TIME_SAMPLES = 10_000_000


class DesignSection(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)
    method: str = "lhs"
    samples: int = Field(16, ge=1, le=10_000_000)
    max_runs: int = Field(MAX_RUNS, ge=1)
    include_nominal: bool = True
    file: str | None = None
    columns: Literal["value", "unit"] = "value"


class FactorSection(_Strict):
    name: str | None = None
    path: str | None = None
    paths: list[str] | None = None
    mode: Literal["independent", "shared"] = "independent"
    dist: str = "normal"
    kind: Literal["multiply", "absolute"] = "multiply"
    mean: float | str | None = None
    std: float | str | None = None
    rel: float | None = None
    low: float | str | None = None
    high: float | str | None = None
    sigma: float | None = None
    values: list[Any] | None = None
    weights: list[float] | None = None
    tags: list[str] = Field(default_factory=list)


#: the forms ``[degrade] variance`` accepts (the error message of a bad value)
VARIANCE_FORMS = ("a positive number (the variance factor of every factor the rule degrades: the factors carrying a "
                  "tag of degrade.nominal, or every factor when nominal is empty) or a table of positive numbers by "
                  "factor tag, e.g. { stiffness = 2.0, damping = 2.0 }")


class DegradeSection(_Strict):
    """``[degrade]``: a derived population (thesis §6.3's degraded vehicle).

    ``nominal``: scale of the nominal by factor tag. ``variance``: variance factor of the factors'
    spread about their centre (std x sqrt(variance)), **by tag too**: a table ``{ tag = factor }``,
    or one number, which applies to the tags named in ``nominal`` (every factor when ``nominal`` is
    empty). Factors without a listed tag keep both their nominal and their spread (thesis §6.3: the
    tires are not degraded). A factor with several listed tags gets the product, as for ``nominal``."""

    name: str = "degraded"
    nominal: dict[str, float] = Field(default_factory=dict)
    variance: Any = 1.0
    include_original: bool = True

    @field_validator("nominal")
    @classmethod
    def _positive(cls, v):
        for k, s in v.items():
            if not (isinstance(s, (int, float)) and s > 0 and math.isfinite(s)):
                raise ValueError(f"a positive scale for tag {k!r}")
        return v

    @field_validator("variance")
    @classmethod
    def _variance(cls, v):
        def ok(x):
            return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0

        if isinstance(v, dict):
            for k, x in v.items():
                if not ok(x):
                    raise ValueError(f"a positive variance factor for tag {k!r} (a table by tag, e.g. "
                                     "{ stiffness = 2.0, damping = 2.0 })")
            return {str(k): float(x) for k, x in v.items()}
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isfinite(v):
            raise ValueError("a finite number")
        if not ok(v):
            raise ValueError(VARIANCE_FORMS)
        return float(v)

    def variance_by_tag(self) -> dict[str, float] | None:
        """Variance factor by tag; ``None`` when one number applies to every factor (empty ``nominal``)."""
        if isinstance(self.variance, dict):
            return dict(self.variance)
        if not self.nominal:
            return None
        return {t: self.variance for t in self.nominal}


class OutputsSection(_Strict):
    channels: list[str] | None = None
    percentiles: list[float] = Field(default_factory=lambda: [5.0, 95.0])
    report: bool = True
    plots: bool = True
    # interactive: plotly.js figures drawn by the browser (fast; each has a PNG download button);
    # png: matplotlib PNG files (for documents); both (stochveh.figspec explains the choice)
    figures: Literal["interactive", "png", "both"] = "interactive"
    max_plot_runs: int = Field(200, ge=1)

    @field_validator("percentiles")
    @classmethod
    def _pct(cls, v):
        if any(not (0 <= p <= 100) for p in v):
            raise ValueError("percentiles between 0 and 100")
        return v


_WALLTIME = re.compile(r"^(?:(\d+)-)?(\d{1,4}):(\d{2}):(\d{2})$")


def walltime_seconds(value: str) -> int:
    """A batch job's wall-clock limit in seconds: ``"HH:MM:SS"``, ``"D-HH:MM:SS"`` or a duration with a
    unit (``"90 min"``, ``"2 h"``). ValueError with the expected forms otherwise. (Two-field forms are
    refused: SLURM reads ``"30:00"`` as minutes:seconds, PBS as hours:minutes.)"""
    text = str(value).strip()
    m = _WALLTIME.match(text)
    if m:
        days, hours, minutes, seconds = (int(g) if g else 0 for g in m.groups())
        if minutes >= 60 or seconds >= 60:
            raise ValueError("a wall time HH:MM:SS (minutes and seconds below 60)")
        total = ((days * 24 + hours) * 60 + minutes) * 60 + seconds
    else:
        from ..units import to_si

        try:
            total = to_si(text, "s")
        except Exception:  # noqa: BLE001 - any unit error: the same message
            raise ValueError("a wall time 'HH:MM:SS', 'D-HH:MM:SS' or a duration such as '2 h'") from None
    if not (math.isfinite(total) and total >= 60):
        raise ValueError("a wall time of at least one minute")
    return int(round(total))


_MEMORY = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)\s*([kKMGTP]?)(i?)B?$")


def memory_bytes(value: str) -> int:
    """An amount of memory in bytes: ``"4 GB"`` (10^9), ``"500 MiB"`` (2^20), ``"16G"``. ValueError otherwise."""
    m = _MEMORY.match(str(value).strip())
    if not m or (not m.group(2) and m.group(3)):
        raise ValueError("an amount of memory such as '4 GB', '16G' or '500 MiB'")
    power = "_kMGTP".index(m.group(2).replace("K", "k")) if m.group(2) else 0
    return int(float(m.group(1)) * (1024 if m.group(3) else 1000) ** power)


class BatchSection(_Strict):
    """``[execution.batch]``: worker jobs of ``--executor slurm`` / ``pbs`` (dask-jobqueue), docs/cluster.md."""

    queue: str | None = Field(None, validation_alias=AliasChoices("queue", "partition"))  # SLURM partition / PBS queue
    account: str | None = None            # project charged for the jobs
    walltime: str = "01:00:00"            # per job; workers retire shortly before it
    cores: int = Field(1, ge=1, le=4096)  # per job
    processes: int | None = Field(None, ge=1, le=4096)  # Dask worker processes per job (default: cores)
    memory: str = "2 GB"                  # per job
    jobs: int | None = Field(None, ge=1, le=100000)     # a fixed number of jobs (no adaptive scaling)
    min_jobs: int = Field(1, ge=0, le=100000)           # adaptive scaling between these two
    max_jobs: int = Field(4, ge=1, le=100000)
    prologue: list[str] = Field(default_factory=list)   # job script lines before the worker starts
    directives: list[str] = Field(default_factory=list)  # extra #SBATCH / #PBS directives, e.g. "--exclusive"
    resource_spec: str | None = None      # PBS only: e.g. "select=1:ncpus=8:mem=16GB"
    interface: str | None = None          # network interface of scheduler and workers, e.g. "ib0"
    local_directory: str | None = None    # worker scratch (node-local disk), e.g. "$TMPDIR"
    job_name: str | None = None           # default "stochveh-<study name>"

    @field_validator("walltime")
    @classmethod
    def _walltime(cls, v):
        walltime_seconds(v)
        return v

    @field_validator("memory")
    @classmethod
    def _memory(cls, v):
        if memory_bytes(v) < 2**20:
            raise ValueError("an amount of memory of at least 1 MiB (e.g. '4 GB')")
        return str(v).strip()

    @field_validator("processes")
    @classmethod
    def _processes(cls, v, info):
        cores = info.data.get("cores", 1)
        if v is not None and cores % v:
            raise ValueError(f"a number of worker processes that divides cores ({cores})")
        return v

    @field_validator("max_jobs")
    @classmethod
    def _range(cls, v, info):
        if v < info.data.get("min_jobs", 0):
            raise ValueError(f"max_jobs >= min_jobs ({info.data.get('min_jobs')})")
        return v


class ExecutionSection(_Strict):
    jobs: int = Field(1, ge=1, le=4096)
    executor: str = "auto"
    timeout: float | str | None = None
    retries: int = Field(0, ge=0, le=100)
    scheduler: str | None = None
    retry_failed: bool = False
    batch: BatchSection | None = None


class StudyFile(_Strict):
    type: Literal["study"]
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63)
    model: ModelSection
    scenario: dict[str, Any] = Field(default_factory=dict)
    terrain: dict[str, Any] = Field(default_factory=lambda: {"kind": "flat"})
    design: DesignSection = Field(default_factory=DesignSection)
    factors: list[FactorSection] = Field(default_factory=list)
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    degrade: DegradeSection | None = None
    outputs: OutputsSection = Field(default_factory=OutputsSection)
    execution: ExecutionSection = Field(default_factory=ExecutionSection)
    analysis: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _folder_name(cls, v):
        if v.strip(".") == "":  # "." and ".." would put the study into (or above) the working folder
            raise ValueError("a study name that is not only dots (it names the folder studies/<name>)")
        return v


# ---------------------------------------------------------------------------------------------
@dataclass
class Column:
    """One design column: a factor applied to one or several paths."""

    name: str
    factor: int  # index into study factors
    paths: tuple[str, ...]  # full paths (model./terrain./scenario.)
    kind: str
    marginal: Marginal
    tags: tuple[str, ...]
    spec: dict[str, Any]
    nominal: Any = None  # the parameter's nominal value (absolute factors)

    @property
    def nominal_value(self):
        return 1.0 if self.kind == "multiply" else self.nominal


@dataclass
class RunSpec:
    """Everything one run needs, resolved (no reference back to the study file)."""

    index: int
    population: str
    sample: int  # -1 = nominal
    conditions: dict[str, Any]
    design: dict[str, Any]
    unit_design: dict[str, float]
    template: str
    model: dict[str, Any]
    terrain_kind: str
    terrain: dict[str, Any]
    scenario: dict[str, Any]
    seed: int
    terrain_seed_key: tuple[int, ...]
    model_seed_key: tuple[int, ...]
    base_dir: str
    model_file: str = ""
    hash: str = ""

    def content(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in (
            "index", "population", "sample", "conditions", "design", "unit_design", "template", "model",
            "terrain_kind", "terrain", "scenario", "seed", "terrain_seed_key", "model_seed_key", "base_dir",
            "model_file")}
        d["terrain_seed_key"] = list(self.terrain_seed_key)
        d["model_seed_key"] = list(self.model_seed_key)
        return d

    def compute_hash(self) -> str:
        text = json.dumps(self.content(), sort_keys=True, default=_json_default, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def run_id(self) -> str:
        return f"r{self.index:06d}"


def _json_default(o):
    if isinstance(o, tuple):
        return list(o)
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


@dataclass
class StudySpec:
    """A validated study: the file's content plus the resolved nominal trees."""

    file: Path
    raw: StudyFile
    text: str
    template: str
    model_tree: ParameterTree
    terrain_kind: str
    terrain_tree: ParameterTree
    scenario_tree: ParameterTree
    columns: list[Column]
    overrides: dict[str, Any] = field(default_factory=dict)
    model_file: str = ""
    realisation: str = "shared"
    template_obj: Any = None  # the bound template (external: bound to its model file)

    @property
    def name(self) -> str:
        return self.raw.name

    @property
    def seed(self) -> int:
        return self.raw.seed

    def tree(self, section: str) -> ParameterTree:
        return {"model": self.model_tree, "terrain": self.terrain_tree, "scenario": self.scenario_tree}[section]

    # -- design -----------------------------------------------------------------------------
    def unit_points(self) -> np.ndarray:
        """Design points in the unit cube (rows x columns), before any nominal row."""
        from ..uq import designs

        d = self.raw.design
        opts = {k: v for k, v in (d.model_extra or {}).items()}
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(0,)))
        if not self.columns:
            return np.zeros((0, 0))
        return designs.sample(d.method, d.samples, len(self.columns), rng, **opts)

    def design_rows(self) -> tuple[np.ndarray, list[list[Any]]]:
        """(unit points, applied values) for every sample row, nominal first when included."""
        d = self.raw.design
        ncol = len(self.columns)
        if d.method == "matrix":
            unit, values = self._matrix_rows()
        else:
            unit = self.unit_points()
            values = [[c.marginal.ppf(np.array([u[j]]))[0] for j, c in enumerate(self.columns)] for u in unit]
        if d.include_nominal:
            unit = np.vstack([np.full((1, ncol), 0.5), unit]) if ncol else np.zeros((1, 0))
            values = [[c.nominal_value for c in self.columns]] + list(values)
        return unit, values

    def _matrix_rows(self) -> tuple[np.ndarray, list[list[Any]]]:
        d = self.raw.design
        if not d.file:
            raise SpecError(self.file, "design.file", "a CSV file (relative to the study file) for method = 'matrix'")
        path = (self.file.parent / d.file)
        import csv

        from .common import regular_file

        if not path.exists():
            raise SpecError(self.file, "design.file", "an existing CSV file (relative to the study file)", d.file)
        regular_file(path, "CSV file")
        try:  # utf-8-sig: a byte-order mark (as spreadsheet programs write) is not part of the header
            with open(path, newline="", encoding="utf-8-sig") as fh:
                rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
        except UnicodeDecodeError:
            raise SpecError(path, "", "a UTF-8 text CSV file (this one is binary or in another encoding)") from None
        except csv.Error as exc:
            raise SpecError(path, "", f"a CSV text file ({exc})") from None
        if not rows:
            raise SpecError(path, "", "a header row naming the factor columns, then one row per sample")
        header = [h.strip() for h in rows[0]]
        names = [c.name for c in self.columns]
        missing = [n for n in names if n not in header]
        if missing:
            raise SpecError(path, "header", f"a column for every design factor ({', '.join(names)})", ",".join(header))
        extra = [h for h in header if h not in names and h.lower() not in ("sample", "run", "#", "id")]
        if extra:
            raise SpecError(path, "header", f"only factor columns ({', '.join(names)}) and an optional 'sample' column", extra[0])
        idx = [header.index(n) for n in names]
        unit_rows, value_rows = [], []
        for i, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise SpecError(path, f"line {i}", f"{len(header)} comma-separated values", ",".join(r))
            vals = []
            for j, c in zip(idx, self.columns):
                try:
                    v = float(r[j])
                except ValueError:
                    raise SpecError(path, f"line {i}, column {header[j]!r}", "a number", r[j]) from None
                if not math.isfinite(v):
                    raise SpecError(path, f"line {i}, column {header[j]!r}", "a finite number", r[j])
                vals.append(v)
            if self.raw.design.columns == "unit":
                if any(not (0 < v < 1) for v in vals):
                    raise SpecError(path, f"line {i}", "unit-cube values strictly between 0 and 1 (design.columns = 'unit')", r)
                unit_rows.append(vals)
                value_rows.append([c.marginal.ppf(np.array([v]))[0] for v, c in zip(vals, self.columns)])
            else:
                value_rows.append(vals)
                unit_rows.append([float(c.marginal.frozen.cdf(v)) if c.marginal.frozen is not None else 0.5
                                  for v, c in zip(vals, self.columns)])
        if not value_rows:
            raise SpecError(path, "", "at least one data row after the header")
        return np.asarray(unit_rows, dtype=float), value_rows

    # -- populations and grid -----------------------------------------------------------------
    def populations(self) -> list[tuple[str, dict[str, float], dict[str, float]]]:
        """(name, nominal scale by column, variance factor by column) for each population (the
        ``[degrade]`` rules by tag resolved onto the design columns; a column not listed is unchanged)."""
        g = self.raw.degrade
        if g is None:
            return [("original", {}, {})]
        pops = [("original", {}, {})] if g.include_original else []
        by_tag = g.variance_by_tag()
        scales, variances = {}, {}
        for c in self.columns:
            s = math.prod(g.nominal.get(t, 1.0) for t in c.tags)
            v = g.variance if by_tag is None else math.prod(by_tag.get(t, 1.0) for t in c.tags)
            if s != 1.0:
                scales[c.name] = s
            if v != 1.0:
                variances[c.name] = v
        pops.append((g.name, scales, variances))
        return pops

    def population_summary(self) -> list[str]:
        """One line per derived population: which design columns it changes and how (``validate``)."""
        out = []
        for name, scales, variances in self.populations():
            if name == "original":
                continue
            changed = [c for c in self.columns if c.name in scales or c.name in variances]
            groups: dict[tuple, list[str]] = {}
            for c in changed:
                groups.setdefault((scales.get(c.name, 1.0), variances.get(c.name, 1.0), c.tags), []).append(c.name)
            parts = [f"{len(v)} factor(s) tagged {', '.join(t) or '(none)'}: nominal x {s:.4g}, variance x {w:.4g}"
                     for (s, w, t), v in groups.items()]
            same = sorted({", ".join(c.tags) or "(none)" for c in self.columns if c not in changed})
            kept = len(self.columns) - len(changed)
            out.append(f"population {name!r}: " + ("; ".join(parts) or "no factor changed")
                       + (f"; unchanged: {kept} factor(s) tagged {' | '.join(same)}" if kept else ""))
        return out

    def grid_cells(self) -> list[dict[str, Any]]:
        keys = list(self.raw.grid)
        if not keys:
            return [{}]
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.raw.grid[k] for k in keys))]

    # -- runs -------------------------------------------------------------------------------
    def runs(self) -> list[RunSpec]:
        """Resolve every run (populations x grid cells x design rows)."""
        unit, values = self.design_rows()
        include_nominal = self.raw.design.include_nominal
        out: list[RunSpec] = []
        base = {s: self.tree(s) for s in SECTIONS}
        cells = []
        for cell in self.grid_cells():
            trees = dict(base)
            for key, raw in cell.items():
                sec, path = split_path(key)
                trees[sec] = trees[sec].with_raw({path: raw}, file=self.file, prefix=f"grid.{key}")
            cells.append((cell, trees))
        for pop_name, scales, variances in self.populations():
            for ci, (cell, trees) in enumerate(cells):
                for si, (u, vals) in enumerate(zip(unit, values)):
                    sample = si - 1 if include_nominal else si
                    idx = len(out)
                    flat = {s: dict(trees[s].items()) for s in SECTIONS}
                    design_values: dict[str, Any] = {}
                    for j, col in enumerate(self.columns):
                        v = vals[j]
                        scale = scales.get(col.name, 1.0)
                        var = variances.get(col.name, 1.0)
                        if var != 1.0 and isinstance(v, (int, float)) and col.marginal.frozen is not None:
                            c0 = col.nominal_value  # the spread about the centre: std x sqrt(var)
                            v = c0 + (v - c0) * math.sqrt(var)
                        if col.kind == "multiply":
                            applied = v * scale
                            for p in col.paths:
                                sec, path = split_path(p)
                                old = flat[sec][path]
                                flat[sec][path] = (tuple(x * applied for x in old) if isinstance(old, tuple) else old * applied)
                        else:
                            applied = v * scale if isinstance(v, (int, float)) and not isinstance(v, bool) else v
                            for p in col.paths:
                                sec, path = split_path(p)
                                flat[sec][path] = applied
                        design_values[col.name] = _plain(applied)
                    if self.realisation == "shared":
                        tkey = (2,)
                    elif self.realisation == "per_sample":
                        tkey = (3, si)
                    else:
                        tkey = (1, idx, 0)
                    rs = RunSpec(
                        index=idx, population=pop_name, sample=sample, conditions={k: _plain(v) for k, v in cell.items()},
                        design=design_values, unit_design={c.name: float(u[j]) for j, c in enumerate(self.columns)},
                        template=self.template, model=_plain_dict(flat["model"]), terrain_kind=self.terrain_kind,
                        terrain=_plain_dict(flat["terrain"]), scenario=_plain_dict(flat["scenario"]), seed=self.seed,
                        terrain_seed_key=tkey, model_seed_key=(1, idx, 1), base_dir=str(self.file.parent.resolve()),
                        model_file=self.model_file,
                    )
                    rs.hash = rs.compute_hash()
                    out.append(rs)
        return out

    def check_runs(self, runs: list[RunSpec]) -> dict[str, int]:
        """Reject runs whose parameters are physically impossible (e.g. a negative stiffness)."""
        from ..vehicles.base import get_template

        for rs in runs:
            sd = rs.terrain.get("seed", -1)
            if isinstance(sd, bool) or not isinstance(sd, (int, float)) or sd < -1 or float(sd) != int(sd):
                where = next((f"factors[{c.factor}]" for c in self.columns if "terrain.seed" in c.paths),
                             "grid.terrain.seed" if "terrain.seed" in self.raw.grid else "terrain.seed")
                raise SpecError(self.file, where, f"an integer >= 0, or -1 for the study's own stream (run {rs.index})", sd)

        d = self.raw.design
        if not runs:
            raise SpecError(self.file, "design", "a design with at least one run")
        if len(runs) > d.max_runs:
            raise SpecError(self.file, "design.samples", f"at most {d.max_runs:,} runs in all (this design makes "
                            f"{len(runs):,}; set design.max_runs to allow more)")
        for rs in runs:
            dur, rate = rs.scenario.get("duration", 0.0), rs.scenario.get("output_rate", 0.0)
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (dur, rate)):
                n = float(dur) * float(rate)
                if not (math.isfinite(n) and n <= MAX_TIME_SAMPLES):
                    raise SpecError(self.file, "scenario.duration", f"a duration of at most {MAX_TIME_SAMPLES:,} output "
                                    f"samples at the output rate (run {rs.index}: {dur:g} s x {rate:g} Hz)", dur)
        tpl = get_template(self.template)
        dims = self.model_tree.dims
        for rs in runs:
            try:
                tpl.check(ParameterTree({k: tuple(v) if isinstance(v, list) else v for k, v in rs.model.items()}, dims),
                          file=self.file, prefix="model")
            except SpecError as exc:
                path = exc.key.removeprefix("model.")
                blame = [f"factors[{c.factor}]" for c in self.columns if f"model.{path}" in c.paths]
                where = blame[0] if blame else exc.key
                raise SpecError(self.file, where, f"{exc.expected} for {exc.key} in every run (run {rs.index}, "
                                f"population {rs.population!r}, sample {rs.sample})", exc.got) from None

        return self.check_scenarios_and_terrains(runs)

    def _blame(self, key: str) -> str:
        """Where a run's value of ``key`` (``scenario.dt``, ``terrain.class``) comes from: a factor,
        a grid axis, a ``--set`` override or the study file's own table."""
        for c in self.columns:
            if key in c.paths:
                return f"factors[{c.factor}]"
        if key in self.raw.grid:
            return f"grid.{key}"
        if key in self.overrides:
            return f"--set {key}"
        return key

    def check_scenarios_and_terrains(self, runs: list[RunSpec]) -> dict[str, int]:
        """Every run's scenario through the template's :meth:`check_scenario` and every distinct
        terrain table through :func:`~stochveh.terrain.base.check_terrain` (files opened and
        parsed, tables checked without the synthesis): what a run would refuse, refused here,
        naming the study file and key, and the run when only some runs are affected. Returns the
        numbers of runs, distinct (model, scenario) pairs and terrain tables checked."""
        from ..terrain.base import TerrainContext, check_terrain

        tpl = self.template_obj if self.template_obj is not None else resolve_template(self.template, self.file)
        dims = self.model_tree.dims
        groups: dict[str, list[RunSpec]] = {}
        for rs in runs:
            key = json.dumps([rs.model, rs.scenario, rs.terrain_kind, {k: v for k, v in rs.terrain.items() if k != "seed"}],
                             sort_keys=True, default=_json_default)
            groups.setdefault(key, []).append(rs)
        base = self.file.parent.resolve()
        checked_terrain: dict[str, SpecError | None] = {}
        failures: list[tuple[list[RunSpec], SpecError]] = []
        for members in groups.values():
            rs = members[0]
            params = ParameterTree({k: tuple(v) if isinstance(v, list) else v for k, v in rs.model.items()}, dims)
            scenario = ParameterTree(_tuples_of(rs.scenario), self.scenario_tree.dims)
            try:
                tpl.check_scenario(params, scenario, file=self.file)
                tpl.check_terrain_kind(scenario, rs.terrain_kind, file=self.file)
                extra = {"path_length": tpl.travel_length(params, scenario)}
                # one check per terrain table: files are opened once, whatever the number of runs (the
                # travel length only sizes generated roads, which are checked without synthesis)
                tkey = json.dumps([rs.terrain_kind, {k: v for k, v in rs.terrain.items() if k != "seed"}],
                                  sort_keys=True, default=_json_default)
                if tkey not in checked_terrain:
                    try:
                        check_terrain(rs.terrain_kind, ParameterTree(_tuples_of(rs.terrain), self.terrain_tree.dims),
                                      TerrainContext(base_dir=base, cache_dir=None, extra=extra))
                        checked_terrain[tkey] = None
                    except SpecError as exc:
                        checked_terrain[tkey] = exc
                if checked_terrain[tkey] is not None:
                    raise checked_terrain[tkey]
            except SpecError as exc:
                failures.append((members, exc))
        if not failures:
            return {"runs": len(runs), "scenarios": len(groups), "terrains": len(checked_terrain)}
        members, exc = failures[0]
        rs = members[0]
        key = exc.key
        where = self._blame(key)
        affected = sum(len(m) for m, e in failures if e.key == key)
        design = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in rs.design.items())
        which = "" if affected >= len(runs) else (
            f" (run {rs.index}, population {rs.population!r}, sample {rs.sample}"
            f"{', design ' + design if design and where == key else ''}; {affected} of {len(runs)} runs)")
        expected = exc.expected if where == key else f"{exc.expected} for {key}"
        file = exc.file if exc.file not in ("<input>", str(self.file)) and where == key else self.file
        if where.startswith("--set "):
            file = "<command line>"
        raise SpecError(file, where, expected + which, exc.got) from None

    def study_hash(self, runs: list[RunSpec]) -> str:
        h = hashlib.sha256()
        for rs in runs:
            h.update(rs.hash.encode())
        return h.hexdigest()


def _tuples_of(d: dict) -> dict:
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}


def _same_value(first: RunSpec, other: RunSpec, key: str, failing: RunSpec) -> bool:
    """Whether ``other`` has the failing run's value of ``key`` (``scenario.x`` / ``terrain.x``)."""
    sec, path = split_path(key)
    table = {"scenario": "scenario", "terrain": "terrain"}.get(sec)
    if table is None or path not in getattr(failing, table, {}):
        return True
    return getattr(other, table).get(path) == getattr(failing, table).get(path)


def _plain(v):
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.str_):
        return str(v)
    return v


def _plain_dict(d: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else _plain(v)) for k, v in d.items()}


def split_path(full: str) -> tuple[str, str]:
    """``"terrain.soil.k_c"`` -> ("terrain", "soil.k_c"); a path without a section prefix is a model path."""
    head, _, rest = full.partition(".")
    if head in SECTIONS and rest:
        return head, rest
    return "model", full


# ---------------------------------------------------------------------------------------------
def load_study(path: Path | str, overrides: dict[str, Any] | list[str] | None = None, text: str | None = None) -> StudySpec:
    """Load and fully validate a study file. ``overrides``: ``--set`` items (``"a.b=v"`` strings or a dict).
    ``text``: the file's content when it is read from elsewhere (a study folder's own copy); relative
    names still resolve next to ``path``."""
    from ..terrain.base import terrain_defaults
    from ..vehicles.base import get_template

    file = Path(path)
    if text is None:
        data, text = read_toml(file, with_text=True)
    else:
        data = read_toml_text(text, file)
    raw: StudyFile = validate_model(StudyFile, data, file)
    ovr = parse_overrides(overrides)
    all_ovr = dict(ovr)  # recorded by the study folder (resume replays them)
    raw, ovr = _apply_table_overrides(raw, ovr)
    cli_grid = {k.split(".", 1)[1] for k in overrides or () if isinstance(k, str) and k.startswith("grid.")} \
        if isinstance(overrides, dict) else {k.split("=", 1)[0].strip()[5:] for k in overrides or ()
                                             if k.strip().startswith("grid.")}

    # model -----------------------------------------------------------------------------------
    m = raw.model
    model_file = ""
    if m.file:
        if m.template or m.preset:
            raise SpecError(file, "model", "either file = '...' or template/preset, not both")
        mpath = file.parent / m.file
        if not mpath.is_file():
            raise SpecError(file, "model.file", "an existing model file (relative to the study file)", m.file)
        from .model import load_model_file

        ms = load_model_file(mpath)
        template, model_tree = ms.template, ms.params
        model_file = str(mpath.resolve())
    else:
        if not m.template:
            raise SpecError(file, "model.template", "a template name or model.file")
        if m.template.startswith("python:"):
            template = m.template
            model_tree = _python_template_tree(m.template, file)
        else:
            try:
                tpl = get_template(m.template)
            except KeyError:
                raise SpecError(file, "model.template", f"a registered template ({_known_templates()})", m.template) from None
            template = m.template
            if not m.preset:
                raise SpecError(file, "model.preset", f"one of the {m.template} presets: {', '.join(tpl.presets())}")
            try:
                model_tree = tpl.nominal(m.preset)
            except SpecError as exc:
                if exc.key == "model.preset":
                    raise SpecError(file, "model.preset", exc.expected, exc.got) from None
                raise
    model_tree = model_tree.with_raw(flatten(m.set) if m.set else {}, file=file, prefix="model.set")
    tpl = resolve_template(template, file)
    if template == "external":  # its scenario keys come from the model file
        from ..external.model import load_external_model

        tpl = load_external_model(model_file)[0]

    # scenario ---------------------------------------------------------------------------------
    scen = ParameterTree.from_nested(tpl.scenario_defaults, file=file, prefix="scenario")
    scenario_tree = scen.with_raw(flatten(raw.scenario), file=file, prefix="scenario")

    # terrain ----------------------------------------------------------------------------------
    tdata = dict(raw.terrain)
    kind = tdata.pop("kind", "flat")
    realisation = tdata.pop("realisation", "shared")
    if realisation not in ("shared", "per_sample", "per_run"):
        raise SpecError(file, "terrain.realisation", "'shared', 'per_sample' or 'per_run'", realisation)
    if not isinstance(kind, str):
        raise SpecError(file, "terrain.kind", "a terrain kind name", kind)
    try:
        tdefaults = terrain_defaults(kind)
    except KeyError:
        from ..terrain.base import TERRAINS

        raise SpecError(file, "terrain.kind", f"a registered terrain kind ({', '.join(TERRAINS.names())})", kind) from None
    from ..terrain.base import TERRAINS as _TERRAINS

    resolve = getattr(_TERRAINS.get(kind), "resolve_defaults", None)
    if resolve is not None:  # kinds whose defaults depend on a preset named in the table (soil)
        tdefaults = resolve(tdata, file)
    # every kind accepts `seed`: -1 = the study's own stream (see `realisation`); an integer >= 0
    # fixes the realisation, so a grid or a discrete factor over terrain.seed varies the road
    tdefaults = {**tdefaults, "seed": tdefaults.get("seed", -1)}
    terrain_tree = ParameterTree.from_nested(tdefaults, file=file, prefix="terrain").with_raw(
        flatten(tdata), file=file, prefix="terrain")

    trees = {"model": model_tree, "terrain": terrain_tree, "scenario": scenario_tree}
    # command-line overrides ---------------------------------------------------------------------
    for key, value in ovr.items():
        sec, p = split_path(key)
        if sec == "terrain" and p == "realisation":
            if value not in ("shared", "per_sample", "per_run"):
                raise SpecError("<command line>", "--set terrain.realisation", "'shared', 'per_sample' or 'per_run'", value)
            realisation = value
            continue
        trees[sec] = trees[sec].with_raw({p: value}, file="<command line>", prefix=f"--set {sec}")

    # grid --------------------------------------------------------------------------------------
    for key, values in raw.grid.items():
        gfile, gkey = ("<command line>", f"--set grid.{key}") if key in cli_grid else (file, f"grid.{key}")
        if not values:
            raise SpecError(gfile, gkey, "a non-empty list of values")
        sec, p = split_path(key)
        if p not in trees[sec]:
            raise trees[sec].unknown_path(p, gfile, gkey)
        for i, v in enumerate(values):
            trees[sec].with_raw({p: v}, file=gfile, prefix=f"{gkey}[{i}]")

    # factors -----------------------------------------------------------------------------------
    columns: list[Column] = []
    seen: set[str] = set()
    for fi, f in enumerate(raw.factors):
        where = f"factors[{fi}]"
        if (f.path is None) == (f.paths is None):
            raise SpecError(file, where, "exactly one of path = '...' or paths = [...]")
        paths = [f.path] if f.path is not None else list(f.paths or [])
        if not paths:
            raise SpecError(file, f"{where}.paths", "a non-empty list of parameter paths")
        full = []
        for p in paths:
            sec, rest = split_path(p)
            if rest not in trees[sec]:
                raise trees[sec].unknown_path(rest, file, f"{where}.path")
            full.append(f"{sec}.{rest}")
        spec = f.model_dump(exclude_none=True)
        allowed = DIST_KEYS.get(f.dist)
        if allowed is None:
            from ..uq.distributions import DISTRIBUTIONS

            raise SpecError(file, f"{where}.dist", f"one of {', '.join(DISTRIBUTIONS.names())}", f.dist)
        for k in ("mean", "std", "rel", "low", "high", "sigma", "values", "weights"):
            if k in spec and k not in allowed:
                raise SpecError(file, f"{where}.{k}", f"no {k!r} for dist = {f.dist!r} (it takes {', '.join(sorted(allowed))})")
        groups = [full] if (f.mode == "shared" or len(full) == 1) else [[p] for p in full]
        for g in groups:
            sec, rest = split_path(g[0])
            nominal = trees[sec][rest]
            dim = trees[sec].dimension(rest)
            dspec = dict(spec)
            if f.kind == "multiply":
                for k in ("mean", "std", "low", "high"):
                    if isinstance(dspec.get(k), str):
                        raise SpecError(file, f"{where}.{k}", "a plain number (a multiplier) for kind = 'multiply'", dspec[k])
                if isinstance(nominal, str) or isinstance(nominal, bool):
                    raise SpecError(file, f"{where}.kind", f"'absolute' for the non-numeric parameter {g[0]}", f.kind)
                if f.dist == "discrete" and any(isinstance(v, (str, bool)) for v in (f.values or [])):
                    raise SpecError(file, f"{where}.values", "numbers (multipliers) for kind = 'multiply'", f.values)
                center = 1.0
            else:
                from ..units import display_unit, to_si

                unit = display_unit(dim) if dim else None
                for k in ("mean", "std", "low", "high"):
                    if k in dspec:
                        dspec[k] = to_si(dspec[k], unit, file=file, key=f"{where}.{k}")
                if f.dist == "discrete":
                    dspec["values"] = [to_si(v, unit, file=file, key=f"{where}.values[{i}]")
                                       if isinstance(nominal, float) else v for i, v in enumerate(f.values or [])]
                    if isinstance(nominal, str) and any(not isinstance(v, str) for v in dspec["values"]):
                        raise SpecError(file, f"{where}.values", f"strings (the parameter {g[0]} is a string)", f.values)
                if isinstance(nominal, tuple):
                    raise SpecError(file, f"{where}.kind", f"'multiply' for the list parameter {g[0]}", f.kind)
                if isinstance(nominal, str) and f.dist != "discrete":
                    raise SpecError(file, f"{where}.dist", f"'discrete' for the string parameter {g[0]}", f.dist)
                center = nominal if isinstance(nominal, float) else 0.0
            marg = make_marginal(f.dist, dspec, center, file, where)
            if f.kind == "multiply":
                _check_multiplier(marg, f, file, where)
            if f.kind == "multiply" and f.dist != "discrete":
                lo, _ = marg.support
                if lo < 0 and f.dist != "normal":
                    raise SpecError(file, where, f"a multiplier distribution with non-negative support (its lower bound is {lo:g})")
            if f.mode == "shared" or len(full) == 1:
                name = f.name or (g[0].removeprefix("model.") if len(g) == 1 else f"factor{fi}")
            else:
                base = f.name or "factor"
                name = f"{base}[{g[0].removeprefix('model.')}]" if f.name else g[0].removeprefix("model.")
            if name in seen:
                raise SpecError(file, f"{where}.name", "a factor name not used by another factor", name)
            seen.add(name)
            columns.append(Column(name, fi, tuple(g), f.kind, marg, tuple(f.tags), spec, nominal))

    # design -------------------------------------------------------------------------------------
    from ..uq import designs

    d = raw.design
    names = designs.design_names()
    if d.method not in names:
        raise SpecError(file, "design.method", f"one of {', '.join(names)}", d.method)
    if d.method != "matrix":
        opts = set((d.model_extra or {}))
        bad = sorted(opts - designs.DESIGN_OPTIONS.get(d.method, set()))
        if bad:
            allowed = sorted(designs.DESIGN_OPTIONS.get(d.method, set()))
            raise SpecError(file, f"design.{bad[0]}", f"a known option of design {d.method!r} ({', '.join(allowed) or 'none'})")
        if d.file:
            raise SpecError(file, "design.file", "no file unless method = 'matrix'", d.file)
    if raw.degrade is not None:
        tags = {t for c in columns for t in c.tags}
        for t in raw.degrade.nominal:
            if t not in tags:
                raise SpecError(file, f"degrade.nominal.{t}", f"a tag used by a factor ({', '.join(sorted(tags)) or 'none defined'})", t)
        if isinstance(raw.degrade.variance, dict):
            for t in raw.degrade.variance:
                if t not in tags:
                    raise SpecError(file, f"degrade.variance.{t}", f"a tag used by a factor ({', '.join(sorted(tags)) or 'none defined'})", t)

    _check_run_count(raw, len(columns), file)
    spec = StudySpec(file=file, raw=raw, text=text, template=template, model_tree=trees["model"],
                     terrain_kind=kind, terrain_tree=trees["terrain"], scenario_tree=trees["scenario"],
                     columns=columns, overrides=all_ovr, model_file=model_file, realisation=realisation,
                     template_obj=tpl)
    if raw.outputs.channels:
        known = [c.name for c in tpl.channels(spec.model_tree)]
        for i, ch in enumerate(raw.outputs.channels):
            if ch not in known:
                raise SpecError(file, f"outputs.channels[{i}]", f"a channel of {template} ({', '.join(known)})", ch)
    return spec


#: a multiply factor whose central 99 % lies entirely outside [1/5, 5] is not a multiplier
MULTIPLIER_RANGE = (0.2, 5.0)


def _check_multiplier(marg: Marginal, f: FactorSection, file, where: str) -> None:
    """Refuse a ``kind = "multiply"`` distribution far from 1 (absolute values written as a
    multiplier, e.g. mean = 167000 on a spring rate)."""
    if f.dist == "discrete":
        vals = [v for v in (f.values or []) if isinstance(v, (int, float)) and not isinstance(v, bool)]
        lo, hi = (min(vals), max(vals)) if vals else (1.0, 1.0)
    else:
        q = np.asarray(marg.ppf(np.array([0.005, 0.995])), dtype=float)
        lo, hi = float(q[0]), float(q[1])
    if lo > MULTIPLIER_RANGE[1] or hi < MULTIPLIER_RANGE[0]:
        name = f.name or f.path or ",".join(f.paths or [])
        raise SpecError(file, where, f"a distribution of multipliers around 1 for factor {name!r} (its central 99 % "
                        f"is {lo:.4g}..{hi:.4g}): multiply factors are multipliers of the nominal value; for "
                        "absolute values use kind = absolute")


def _check_run_count(raw: StudyFile, n_columns: int, file) -> None:
    """Refuse, before anything is generated, a study of no runs or of more than ``design.max_runs``
    (the number of design rows of saltelli/morris designs grows with the factors)."""
    d = raw.design
    pops = 1 if raw.degrade is None else (2 if raw.degrade.include_original else 1)
    cells = math.prod(len(v) for v in raw.grid.values()) if raw.grid else 1
    if d.method == "matrix" or not n_columns:
        rows = 0
    else:
        per = {"saltelli": n_columns + 2, "morris": n_columns + 1}.get(d.method, 1)
        rows = d.samples * per
    rows += 1 if d.include_nominal else 0
    if d.method != "matrix" and rows == 0:
        raise SpecError(file, "design.include_nominal", "true when the study has no factors (else it has no runs)", False)
    n = pops * cells * rows
    if n > d.max_runs:
        where = "grid" if cells > d.max_runs or (cells > 1 and rows <= 1) else "design.samples"
        parts = [f"{rows:,} design rows"] + ([f"{cells:,} grid cells"] if cells > 1 else []) + \
            ([f"{pops} populations"] if pops > 1 else [])
        raise SpecError(file, where, f"at most {d.max_runs:,} runs in all ({' x '.join(parts)} make {n:,}; set "
                        "design.max_runs to allow more)")


def _known_templates() -> str:
    from ..vehicles.base import TEMPLATES

    return ", ".join(TEMPLATES.names() + ["python:MODULE:FUNCTION"])


def resolve_template(name: str, file=None):
    """The template registered as ``name`` (or built for ``python:MODULE:FUNCTION``); a
    :class:`SpecError` naming ``file`` and ``model.template`` for an unknown name."""
    from ..vehicles.base import get_template

    try:
        return get_template(name)
    except KeyError:
        raise SpecError(file, "model.template", f"a registered template ({_known_templates()})", name) from None


def _python_template_tree(name: str, file) -> ParameterTree:
    try:
        from ..vehicles.python_fn import make_python_template
    except ModuleNotFoundError:
        raise SpecError(file, "model.template", "a registered template (the python template is not available)", name) from None
    try:
        tpl = make_python_template(name)
    except SpecError as exc:  # name the study file
        raise (exc.at(file) if exc.file == "<input>" else exc) from None
    return tpl.nominal("")


#: the study tables ``--set`` reaches besides the parameter sections (``design.samples=4``,
#: ``grid.scenario.speed=['30 km/h']``)
TABLE_OVERRIDES = ("design", "grid")


def _apply_table_overrides(raw: StudyFile, ovr: dict[str, Any]) -> tuple[StudyFile, dict[str, Any]]:
    """Apply the ``--set design.KEY=VALUE`` and ``--set grid.PATH=[...]`` items to the validated
    study file (validated again, errors naming the command line); the rest of ``ovr`` is returned
    for the parameter trees. ``design.KEY`` is a key of ``[design]`` (method, samples, max_runs,
    include_nominal, file, columns, or an option of the design method); ``grid.PATH`` replaces
    (or adds) the grid condition PATH with a non-empty list of values."""
    from ..uq import designs

    rest = {k: v for k, v in ovr.items() if k.split(".", 1)[0] not in TABLE_OVERRIDES}
    dset = {k.split(".", 1)[1] if "." in k else "": v for k, v in ovr.items() if k.split(".", 1)[0] == "design"}
    gset = {k.split(".", 1)[1] if "." in k else "": v for k, v in ovr.items() if k.split(".", 1)[0] == "grid"}
    update = {}
    if dset:
        d = raw.design.model_dump()
        for key, value in dset.items():
            if not key or "." in key:
                raise SpecError("<command line>", f"--set design.{key}" if key else "--set design", "design.KEY=VALUE with one key of [design] "
                                f"({', '.join(DesignSection.model_fields)} or an option of the design method)", value)
            d[key] = value
        new = validate_model(DesignSection, d, "<command line>", prefix="--set design")
        if new.method != "matrix":
            known = set(DesignSection.model_fields) | designs.DESIGN_OPTIONS.get(new.method, set())
            for key in dset:
                if key not in known:
                    raise SpecError("<command line>", f"--set design.{key}", f"a key of [design] "
                                    f"({', '.join(DesignSection.model_fields)}) or an option of design {new.method!r} "
                                    f"({', '.join(sorted(designs.DESIGN_OPTIONS.get(new.method, set()))) or 'none'})")
        update["design"] = new
    if gset:
        grid = dict(raw.grid)
        for key, value in gset.items():
            if not key:
                raise SpecError("<command line>", "--set grid", "grid.PATH=[v1, v2, ...] (e.g. grid.scenario.speed="
                                "['30 km/h'])", value)
            if not isinstance(value, list) or not value:
                raise SpecError("<command line>", f"--set grid.{key}", "a non-empty list of values, e.g. ['30 km/h']", value)
            grid[key] = value
        update["grid"] = grid
    return (raw.model_copy(update=update) if update else raw), rest


def parse_overrides(overrides) -> dict[str, Any]:
    if not overrides:
        return {}
    if isinstance(overrides, dict):
        return dict(overrides)
    out = {}
    for item in overrides:
        if "=" not in item:
            raise SpecError("<command line>", "--set", "PATH=VALUE (e.g. spring.rate='954 lbf/in')", item)
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise SpecError("<command line>", "--set", "PATH=VALUE with a non-empty path", item)
        out[k] = parse_cli_value(v.strip())
    return out
