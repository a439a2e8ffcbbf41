"""``cosim.ngsim.analyze``: load a file, run the analysis, write every output into a directory."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from cosim.driver.population import PopulationParams

from .analysis import Analysis, AnalysisParams, analyze_frame, population_params
from .loader import Format, NgsimError, load
from .output import analysis_dict, comparison_markdown, population_toml


@dataclass(frozen=True)
class AnalysisResult:
    """What :func:`analyze` returns: the analysis, the derived population, the files written."""

    analysis: Analysis
    population: PopulationParams
    numbers: dict[str, Any]
    """the content of analysis.json"""
    files: dict[str, Path]
    """output name -> path (empty when no out_dir was given)"""


def analyze(
    path: str | Path,
    out_dir: str | Path | None = None,
    *,
    fmt: Format = "auto",
    units: Literal["ft", "m"] | None = None,
    params: AnalysisParams | None = None,
    bootstrap: int | None = None,
    seed: int | None = None,
    figures: bool = True,
) -> AnalysisResult:
    """Analyse one NGSIM trajectory file; write the outputs into ``out_dir`` when given.

    Parameters
    ----------
    path : trajectory file (CSV / CSV.gz) in one of the formats of :mod:`cosim.ngsim.loader`.
    out_dir : directory for ``population.toml``, ``analysis.json``, ``comparison.md`` and the PNG
        figures (created if needed); None writes nothing.
    fmt, units : see :func:`cosim.ngsim.loader.load`.
    params : analysis settings (defaults: :class:`AnalysisParams`); ``bootstrap`` and ``seed``
        override the corresponding fields.
    figures : write the PNG figures (only with ``out_dir``).

    Raises
    ------
    NgsimError
        Missing file, missing columns, unknown format, too few drivers.
    cosim.config.ConfigError
        Invalid analysis settings.
    """
    params = params or AnalysisParams()
    over = {k: v for k, v in (("bootstrap", bootstrap), ("seed", seed)) if v is not None}
    if over:
        params = replace(params, **over)
    traj = load(path, fmt=fmt, units=units)
    res = analyze_frame(traj, params)
    pop = population_params(res)
    numbers = analysis_dict(res, pop)
    files: dict[str, Path] = {}
    if out_dir is not None:
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise NgsimError(out, f"cannot create the output directory ({err})") from None
        header = (
            f"Driver population derived from NGSIM by `cosim ngsim analyze`\n"
            f"file: {Path(path).name} (format {res.format}, {res.params.headway} headway)\n"
            f"Include this [population] section in a scenario file."
        )
        files["population.toml"] = out / "population.toml"
        files["population.toml"].write_text(population_toml(pop, header), encoding="utf-8")
        files["analysis.json"] = out / "analysis.json"
        files["analysis.json"].write_text(json.dumps(numbers, indent=2) + "\n", encoding="utf-8")
        files["comparison.md"] = out / "comparison.md"
        files["comparison.md"].write_text(comparison_markdown(res, pop), encoding="utf-8")
        if figures:
            from .figures import write_all

            for p in write_all(res, out):
                files[p.name] = p
    return AnalysisResult(analysis=res, population=pop, numbers=numbers, files=files)
