"""Flow ``talent-pareto`` (paper stage b): N x NSGA-II in parallel -> merge -> boundary fit -> figure."""

from __future__ import annotations

from prefect import flow

from codesign_core.config import RunConfig, capacity_surface_settings
from codesign_core.talents.pareto import derive_run_seeds
from tasks.pareto import fit_talent_boundary, merge_pareto, nsga2_run, write_pareto_outputs


@flow(name="talent-pareto", log_prints=True)
def talent_pareto(cfg: RunConfig, case: str, out_dir: str) -> dict[str, str]:
    """Talent Pareto front and boundary model of one case, written to ``out_dir``.

    Args:
        config: a resolved :class:`~codesign_core.config.RunConfig` as a dict (``model_dump``).
        case: 'mrta' or 'srta'.
        out_dir: folder for pareto.parquet, boundary.json and pareto_front.png.
    """
    bounds = cfg.case_bounds(case)
    bounds_arg = {"lower": list(bounds.lower), "upper": list(bounds.upper)}
    constants = cfg.uav_constants().as_dict()
    seeds = derive_run_seeds(cfg.case_seed(case), cfg.pareto.runs)
    futures = [
        nsga2_run.with_options(task_run_name=f"nsga2-{case}-run{run}").submit(
            bounds_arg, constants, cfg.pareto.pop_size, cfg.pareto.generations, seed, run
        )
        for run, seed in enumerate(seeds)
    ]
    pareto = merge_pareto([future.result() for future in futures])
    case_cfg = getattr(cfg, case)
    surface = capacity_surface_settings(case_cfg)
    boundary = fit_talent_boundary(pareto, cfg.boundary_settings(case), surface, cfg.case_seed(case), case)
    paths = write_pareto_outputs(pareto, boundary, out_dir, case)
    print(
        f"{case}: {len(pareto)} Pareto designs, range {boundary['range_km']['min']:.2f}-"
        f"{boundary['range_km']['max']:.2f} km, capacity R^2 {boundary['capacity_surface']['r2']:.3f}, "
        f"decoded talents beyond the front {100 * boundary['beyond_front']['fraction']:.2f} % "
        f"(by > 1 %: {100 * boundary['beyond_front']['deeper_than']['0.01']:.2f} %)"
    )
    return paths
