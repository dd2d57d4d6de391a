"""The cover analysis of thesis Sec. 2.8 on flat plates: Fig. 2.4 (a) and (b), Fig. 2.5 and Fig. 2.6.

`run_cover_figures(out_dir, quick=False)` runs `plan_cover` on square and rectangular plates with the
Gaussian-plus-constant target 0.1 + 0.05 exp(-r^2 / (2 sigma^2)) mm of Table 2.1 and the thesis's gun
(gamma 18.33 deg, V_T 300 mm^3/s, the default Gaussian profile) and writes four PNGs and
`cover_figures.json`:

- Fig. 2.4 (a) `cover_fig2_4a_weights.png`: rmse against the smoothness weight C_t (C_d held at 20)
  and against C_d (C_t held at 20), on the square plate.
- Fig. 2.4 (b) `cover_fig2_4b_density.png`: rmse against the gun density (samples fixed, every
  `sample_spacing_mm`) and against the sample density (guns fixed, every `gun_spacing_mm`). Both
  sweeps use re-sampled height samples, so the sample density is a free parameter; the rmse is the
  one over the samples (what the optimisation sees, and what the thesis reports), and the rmse at the
  mesh vertices (an independent check, the same points in every run) is plotted next to it.
- Fig. 2.5 `cover_fig2_5_time_area.png`: wall-clock time of `plan_cover` (total, optimisation,
  visibility) against the surface area of plates of width `patch_width_mm` and growing length, one
  gun and one sample per 16 mm^2 (4 mm spacing) and no boundary extension, as in the thesis (its
  40,000 mm^2 plate has about 2,500 guns and 2,500 samples), with least-squares lines (slope in s per
  1,000 mm^2 and R^2). Every run makes exactly `timing_iterations` LM iterations (ftol 1e-300), so the
  line measures the cost per area and not the stopping rule. Each plate runs `timing_repeats` times
  and the fastest run counts (the machine is shared; the minimum is the least disturbed time). The
  CPU time of the process (time.process_time, all threads) is recorded and fitted too: on a shared
  machine it is far less disturbed by other jobs than the wall clock.
- Fig. 2.6 `cover_fig2_6_objective.png`: objective Z (and rmse / max) against the LM iteration, from
  the run with the thesis's weights on the square plate.

`quick=True` uses a smaller plate, fewer sweep points and smaller patches (under a minute on two
cores); the full study is the one whose images the README shows. Plots come from render.plots; this
module only runs planners and collects numbers.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..cover import CoverOptions, CoverWarning, CoverWeights, plan_cover
from ..deposition.gun import GunModel
from ..deposition.targets import gaussian_target
from ..errors import OutputError
from ..io.output import write_json
from ..surface.mesh import Surface
from ..surface.shapes import make_shape

THESIS_WEIGHTS = CoverWeights(error=1.0, distance=20.0, time=20.0, regular=0.008)
IMAGE_NAMES = ("cover_fig2_4a_weights.png", "cover_fig2_4b_density.png", "cover_fig2_5_time_area.png",
               "cover_fig2_6_objective.png")


@dataclass(frozen=True)
class CoverFiguresConfig:
    """Sizes of the study (lengths mm). weight_values must hold 20 (the thesis's C_d = C_t)."""

    plate_mm: float
    edge_mm: float
    sigma_mm: float
    weight_values: tuple[float, ...]
    gun_spacings_mm: tuple[float, ...]
    sample_spacings_mm: tuple[float, ...]
    gun_spacing_mm: float
    sample_spacing_mm: float
    patch_width_mm: float
    patch_lengths_mm: tuple[float, ...]
    timing_repeats: int
    timing_iterations: int = 8
    max_iterations: int = 30


FULL = CoverFiguresConfig(plate_mm=200.0, edge_mm=4.0, sigma_mm=40.0, weight_values=(0.2, 2.0, 20.0, 200.0, 2000.0),
                          gun_spacings_mm=(4.0, 6.0, 8.0, 10.0, 12.0, 14.0), sample_spacings_mm=(3.0, 4.0, 6.0, 8.0),
                          gun_spacing_mm=4.0, sample_spacing_mm=4.0, patch_width_mm=200.0,
                          patch_lengths_mm=(25.0, 50.0, 75.0, 100.0, 125.0, 150.0, 175.0, 200.0), timing_repeats=2,
                          max_iterations=15)
QUICK = CoverFiguresConfig(plate_mm=80.0, edge_mm=4.0, sigma_mm=16.0, weight_values=(2.0, 20.0, 200.0, 2000.0),
                           gun_spacings_mm=(4.0, 8.0, 12.0), sample_spacings_mm=(3.0, 6.0), gun_spacing_mm=4.0,
                           sample_spacing_mm=4.0, patch_width_mm=100.0, patch_lengths_mm=(50.0, 100.0, 150.0, 200.0),
                           timing_repeats=2, max_iterations=12)


def plate(width_mm: float, length_mm: float, edge_mm: float) -> Surface:
    """A flat width x length plate in the xy plane, normal +z."""
    shape = make_shape("plane", edge_mm=edge_mm, size_mm=(width_mm, length_mm))
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name=f"plane_{width_mm:g}x{length_mm:g}")


def run_one(surface: Surface, sigma_mm: float, options: CoverOptions) -> dict:
    """One plan_cover run on the Gaussian-plus-constant target; metrics, history and wall / CPU seconds."""
    target = gaussian_target(surface.vertices, 0.1, 0.05, sigma_mm)
    wall, cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)  # recorded in result.warnings
        result = plan_cover(surface, GunModel(), target, options)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    m = result.metrics
    vertex = m.get("vertex_check", {})
    return {
        "rmse_percent": m["rmse_percent"], "max_percent": m["max_percent"],
        "vertex_rmse_percent": vertex.get("rmse_percent", m["rmse_percent"]),
        "vertex_max_percent": vertex.get("max_percent", m["max_percent"]),
        "iterations": m["iterations"], "objective": m["objective"], "n_guns": m["n_guns"],
        "n_samples": m["n_samples"], "area_mm2": surface.area, "wall_s": wall, "cpu_s": cpu,
        "visibility_s": m["timings_s"]["visibility"], "optimisation_s": m["timings_s"]["optimisation"],
        "history": [{k: h[k] for k in ("iteration", "cost", "rmse_percent", "max_percent")} for h in result.history],
        "warnings": list(result.warnings),
    }


def linear_fit(x: np.ndarray, y: np.ndarray) -> dict:
    """Least-squares line y = slope x + intercept and its coefficient of determination R^2."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    slope, intercept = np.polyfit(x, y, 1)
    residual = y - (slope * x + intercept)
    total = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(residual @ residual) / total if total > 0 else 0.0
    return {"slope": float(slope), "intercept": float(intercept), "r2": r2}


def weight_sweep(cfg: CoverFiguresConfig, say) -> dict:
    """Fig. 2.4 (a): rmse against C_t (C_d = 20) and against C_d (C_t = 20) on the square plate."""
    surface = plate(cfg.plate_mm, cfg.plate_mm, cfg.edge_mm)
    runs: dict[tuple[float, float], dict] = {}
    for c_t, c_d in [(c, 20.0) for c in cfg.weight_values] + [(20.0, c) for c in cfg.weight_values]:
        if (c_t, c_d) in runs:
            continue
        weights = CoverWeights(error=1.0, distance=c_d, time=c_t, regular=THESIS_WEIGHTS.regular)
        runs[(c_t, c_d)] = run_one(surface, cfg.sigma_mm, CoverOptions(weights=weights, spacing_mm=cfg.gun_spacing_mm,
                                                                       max_iterations=cfg.max_iterations))
        say(f"  C_t {c_t:g}, C_d {c_d:g}: rmse {runs[(c_t, c_d)]['rmse_percent']:.4f} %")
    values = list(cfg.weight_values)
    return {
        "values": values,
        "rmse_vs_time_weight": [runs[(c, 20.0)]["rmse_percent"] for c in values],
        "rmse_vs_distance_weight": [runs[(20.0, c)]["rmse_percent"] for c in values],
        "max_vs_time_weight": [runs[(c, 20.0)]["max_percent"] for c in values],
        "max_vs_distance_weight": [runs[(20.0, c)]["max_percent"] for c in values],
        "thesis_weights_run": runs[(20.0, 20.0)],
    }


def density_sweep(cfg: CoverFiguresConfig, say) -> dict:
    """Fig. 2.4 (b): rmse against gun density (samples fixed) and against sample density (guns fixed)."""
    surface = plate(cfg.plate_mm, cfg.plate_mm, cfg.edge_mm)

    def options(gun_spacing, sample_spacing):
        return CoverOptions(weights=THESIS_WEIGHTS, spacing_mm=gun_spacing, samples="resampled",
                            sample_spacing_mm=sample_spacing, max_iterations=cfg.max_iterations)

    guns = []
    for spacing in cfg.gun_spacings_mm:
        guns.append(run_one(surface, cfg.sigma_mm, options(spacing, cfg.sample_spacing_mm)))
        say(f"  guns every {spacing:g} mm: rmse {guns[-1]['rmse_percent']:.4f} %")
    samples = []
    for spacing in cfg.sample_spacings_mm:
        samples.append(run_one(surface, cfg.sigma_mm, options(cfg.gun_spacing_mm, spacing)))
        say(f"  samples every {spacing:g} mm: rmse {samples[-1]['rmse_percent']:.4f} %")

    def per_100(spacings):
        return [100.0 / s**2 for s in spacings]

    def pick(runs, key):
        return [r[key] for r in runs]

    return {
        "gun_spacing_mm": list(cfg.gun_spacings_mm), "gun_density_per_100mm2": per_100(cfg.gun_spacings_mm),
        "rmse_vs_gun_density": pick(guns, "rmse_percent"), "vertex_rmse_vs_gun_density": pick(guns, "vertex_rmse_percent"),
        "n_guns": pick(guns, "n_guns"),
        "sample_spacing_mm": list(cfg.sample_spacings_mm),
        "sample_density_per_100mm2": per_100(cfg.sample_spacings_mm),
        "rmse_vs_sample_density": pick(samples, "rmse_percent"),
        "vertex_rmse_vs_sample_density": pick(samples, "vertex_rmse_percent"), "n_samples": pick(samples, "n_samples"),
        "fixed_sample_spacing_mm": cfg.sample_spacing_mm, "fixed_gun_spacing_mm": cfg.gun_spacing_mm,
    }


def time_area_sweep(cfg: CoverFiguresConfig, say) -> dict:
    """Fig. 2.5: plan_cover time against plate area (one gun and one sample per 16 mm^2)."""
    rows = []
    for length in cfg.patch_lengths_mm:
        surface = plate(cfg.patch_width_mm, length, cfg.edge_mm)
        options = CoverOptions(weights=THESIS_WEIGHTS, spacing_mm=4.0, samples="resampled", sample_spacing_mm=4.0,
                               boundary="none", max_iterations=cfg.timing_iterations, ftol=1e-300)
        runs = [run_one(surface, 0.2 * cfg.patch_width_mm, options) for _ in range(cfg.timing_repeats)]
        best = dict(runs[0])
        for key in ("wall_s", "cpu_s", "optimisation_s", "visibility_s"):
            best[key] = min(r[key] for r in runs)
        rows.append(best)
        say(f"  {cfg.patch_width_mm:g} x {length:g} mm: {best['wall_s']:.2f} s wall, {best['cpu_s']:.2f} s CPU "
            f"(optimisation {best['optimisation_s']:.2f} s, visibility {best['visibility_s']:.3f} s), "
            f"{best['iterations']} iterations, {best['n_guns']} guns")
    area = np.array([r["area_mm2"] for r in rows])
    result = {"area_mm2": area.tolist(), "lengths_mm": list(cfg.patch_lengths_mm), "width_mm": cfg.patch_width_mm}
    for key in ("wall_s", "optimisation_s", "visibility_s", "cpu_s"):
        values = np.array([r[key] for r in rows])
        result[key] = values.tolist()
        # slope in s per 1,000 mm^2
        result[f"fit_{key}"] = linear_fit(area / 1000.0, values)
    for key in ("iterations", "n_guns", "n_samples", "rmse_percent"):
        result[key] = [r[key] for r in rows]
    result["visibility_share"] = float(np.sum(result["visibility_s"]) / np.sum(result["optimisation_s"]))
    return result


def write_plots(numbers: dict, out: Path) -> list[str]:
    """The four PNGs of the study from its numbers."""
    from ..render.plots import plot_convergence, plot_linear_fit, plot_xy

    w, d, t = numbers["weights"], numbers["density"], numbers["time_area"]
    files = [
        plot_xy(out / IMAGE_NAMES[0], {"rmse, C_t varied (C_d = 20)": (w["values"], w["rmse_vs_time_weight"]),
                                       "rmse, C_d varied (C_t = 20)": (w["values"], w["rmse_vs_distance_weight"])},
                title=f"Fig. 2.4 (a): cover error against smoothness weights\n{numbers['plate']}",
                xlabel="smoothness weight C_t or C_d", ylabel="coating rmse [% of mean target]", logx=True, logy=True),
        plot_xy(out / IMAGE_NAMES[1],
                {f"gun density varied (samples every {d['fixed_sample_spacing_mm']:g} mm)":
                     (d["gun_density_per_100mm2"], d["rmse_vs_gun_density"]),
                 "gun density varied, rmse at mesh vertices": (d["gun_density_per_100mm2"], d["vertex_rmse_vs_gun_density"]),
                 f"sample density varied (guns every {d['fixed_gun_spacing_mm']:g} mm)":
                     (d["sample_density_per_100mm2"], d["rmse_vs_sample_density"]),
                 "sample density varied, rmse at mesh vertices":
                     (d["sample_density_per_100mm2"], d["vertex_rmse_vs_sample_density"])},
                title=f"Fig. 2.4 (b): cover error against gun and sample density\n{numbers['plate']}",
                xlabel="points per 100 mm^2", ylabel="coating rmse [% of mean target]", logx=True, logy=True),
        plot_linear_fit(out / IMAGE_NAMES[2],
                        {"plan_cover wall clock": (np.array(t["area_mm2"]) / 1000.0, t["wall_s"], t["fit_wall_s"]),
                         "plan_cover CPU (all threads)": (np.array(t["area_mm2"]) / 1000.0, t["cpu_s"], t["fit_cpu_s"]),
                         "optimisation": (np.array(t["area_mm2"]) / 1000.0, t["optimisation_s"], t["fit_optimisation_s"]),
                         "visibility": (np.array(t["area_mm2"]) / 1000.0, t["visibility_s"], t["fit_visibility_s"])},
                        title=f"Fig. 2.5: cover time against area\n{t['width_mm']:g} mm wide plates, 1 gun and 1 sample per 16 mm^2",
                        xlabel="surface area [1,000 mm^2]", ylabel="time [s]", slope_unit=" s per 1,000 mm^2"),
        plot_convergence(w["thesis_weights_run"]["history"], out / IMAGE_NAMES[3],
                         title=f"Fig. 2.6: objective against iteration, {numbers['plate']}"),
    ]
    return files


def run_cover_figures(out_dir: str | Path, quick: bool = False, log=None) -> dict:
    """Run the study, write the PNGs and cover_figures.json into out_dir; return the numbers."""
    say = log or (lambda text: None)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"study output {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    cfg = QUICK if quick else FULL
    if 20.0 not in cfg.weight_values:
        raise ValueError("the weight sweep must include the thesis's weight 20")
    start = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    numbers: dict = {"quick": quick, "config": asdict(cfg), "load_average_1min_start": load,
                     "plate": f"{cfg.plate_mm:g} x {cfg.plate_mm:g} mm plate"}
    say("Fig. 2.4 (a): smoothness weights")
    numbers["weights"] = weight_sweep(cfg, say)
    say("Fig. 2.4 (b): gun and sample density")
    numbers["density"] = density_sweep(cfg, say)
    say("Fig. 2.5: time against area")
    numbers["time_area"] = time_area_sweep(cfg, say)
    history = numbers["weights"]["thesis_weights_run"]["history"]
    numbers["objective"] = {"iteration": [h["iteration"] for h in history], "objective": [h["cost"] for h in history],
                            "rmse_percent": [h["rmse_percent"] for h in history]}
    numbers["load_average_1min_end"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    numbers["seconds"] = time.perf_counter() - start
    numbers["images"] = [Path(f).name for f in write_plots(numbers, out)]
    write_json(out / "cover_figures.json", numbers)
    wall, cpu = numbers["time_area"]["fit_wall_s"], numbers["time_area"]["fit_cpu_s"]
    say(f"time against area: wall {wall['slope']:.3g} s per 1,000 mm^2 (R^2 {wall['r2']:.4f}), CPU {cpu['slope']:.3g} s "
        f"per 1,000 mm^2 (R^2 {cpu['r2']:.4f}); study {numbers['seconds']:.0f} s")
    return numbers
