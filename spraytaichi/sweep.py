"""`spraytaichi study sweep SCENE --vary KEY=v1,v2,...`: one scene run per value of one scene key, as
cluster tasks, and a table and plot of every task's metrics against that value.

KEY is a dotted path into the scene file (`workpiece.fillet_mm`, `gun.opening_angle_deg`,
`tasks.0.cover.weights.distance`), checked against the scene schema before anything runs; every
variant is validated as a scene of its own. Each variant is one `run_scene` in a cluster worker
(`compute.cluster`: a LocalCluster of spawned worker processes, or an existing scheduler), into its
own sub-folder of the sweep's folder; the variant's own parallel work (placement evaluations) then
runs inside that worker. The sweep writes `sweep.csv` (one row per variant: the value, status, wall
time and every task's scalar metrics, named `<NN>_<kind>.<metric>`), `sweep.png` (the numeric
metrics against the value) and `sweep.json`.
"""

from __future__ import annotations

import copy
import math
import re
import time
from pathlib import Path

import yaml
from pydantic import BaseModel

from .compute.cluster import TaskProgress, cluster_line, describe_client, gather_in_order, open_client
from .errors import SceneError, SprayTaichiError
from .io.output import ResultFolder, write_json
from .io.tables import write_records
from .render.sweep_plots import plot_sweep
from .scene import Scene, TaskEntry, check_files, parse_scene, read_scene_data, rename_deprecated_keys

MAX_PLOTTED_METRICS = 12


def parse_vary(text: str) -> tuple[str, list]:
    """'KEY=v1,v2,...' -> (KEY, [v1, v2, ...]), each value read as a YAML scalar (12 -> int, 0.5 ->
    float, true -> bool, beta -> str)."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise SceneError(f"--vary {text!r}: give KEY=v1,v2,... (e.g. workpiece.fillet_mm=5,8,12)")
    parsed = []
    for item in values.split(","):
        try:
            value = yaml.safe_load(item.strip())
        except yaml.YAMLError:
            value = item.strip()
        if value is None or isinstance(value, (list, dict)):
            raise SceneError(f"--vary {key}: {item.strip()!r} is not a single value (values are separated by commas)")
        parsed.append(value)
    if len(set(map(repr, parsed))) != len(parsed):
        raise SceneError(f"--vary {key}: a value is given twice: {values}")
    return key, parsed


def key_parts(key: str) -> list:
    """'tasks.0.cover.weights.distance' -> ['tasks', 0, 'cover', 'weights', 'distance']."""
    parts = key.split(".")
    if any(part == "" for part in parts):
        raise SceneError(f"--vary {key}: an empty part in the key path")
    return [int(part) if part.isdigit() else part for part in parts]


def field_model(annotation):
    """The scene model class inside a field annotation (Optional / Annotated / union), or None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for argument in getattr(annotation, "__args__", ()) or ():
        found = field_model(argument)
        if found is not None:
            return found
    metadata = getattr(annotation, "__origin__", None)
    return field_model(metadata) if metadata is not None and metadata is not annotation else None


def check_key(scene: Scene, key: str) -> None:
    """Raise SceneError naming the key unless it is a path to a value of the scene schema (a setting,
    not a whole section)."""
    current: object = scene
    model: type | None = Scene
    where = "the scene"
    parts = key_parts(key)
    for depth, part in enumerate(parts):
        done = ".".join(str(p) for p in parts[:depth + 1])
        if isinstance(current, list):
            if not isinstance(part, int) or not 0 <= part < len(current):
                raise SceneError(f"--vary {key}: {where} is a list of {len(current)}; '{part}' is not an index of it "
                                 f"(0..{len(current) - 1})")
            current = current[part]
            model = type(current) if isinstance(current, BaseModel) else None
        elif model is not None:
            fields = model.model_fields
            if not isinstance(part, str) or part not in fields:
                raise SceneError(f"--vary {key}: '{part}' is not a key of {where} (keys there: {', '.join(sorted(fields))})")
            if isinstance(current, TaskEntry) and part != current.kind:  # the one key of a task is its kind
                raise SceneError(f"--vary {key}: '{part}' is not set in {where} (that task is a {current.kind} task)")
            current = getattr(current, part) if current is not None else None
            model = type(current) if isinstance(current, BaseModel) else (
                field_model(fields[part].annotation) if current is None else None)
        else:
            raise SceneError(f"--vary {key}: {where} is a value, it has no key '{part}'")
        where = f"'{done}'"
    if model is not None or isinstance(current, list):
        raise SceneError(f"--vary {key}: '{key}' is a section of the scene, not a single setting; name a key inside it")


def set_key(data: dict, key: str, value) -> dict:
    """A deep copy of scene data with the value at the dotted key path (missing mappings created)."""
    data = copy.deepcopy(data)
    parts = key_parts(key)
    holder = data
    for part in parts[:-1]:
        if isinstance(holder, list):
            holder = holder[part]
            continue
        if not isinstance(holder.get(part), (dict, list)):
            holder[part] = {}
        holder = holder[part]
    holder[parts[-1]] = value
    return data


def variant_name(key: str, value) -> str:
    """The sub-folder of a variant, e.g. 'fillet_mm=12' (the last part of the key)."""
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", f"{key.split('.')[-1]}={value}")


def scene_variants(scene_path: str | Path, key: str, values: list) -> list[dict]:
    """The scene data of every variant, each validated as a scene (SceneError naming the key and the
    value otherwise)."""
    path = Path(scene_path)
    if not path.is_file():
        raise SceneError(f"scene file not found: {path.resolve()}")
    data = read_scene_data(path)
    scene = parse_scene(data, str(path))
    check_key(scene, key)
    data, _ = rename_deprecated_keys(data)
    variants = []
    for value in values:
        variant = set_key(data, key, value)
        variant.pop("compute", None)  # a variant's own parallel work stays inside its cluster worker
        check_files(parse_scene(variant, f"{path} with {key}={value}"), path.resolve().parent, str(path))
        variants.append(variant)
    return variants


def flat_metrics(report: dict) -> dict:
    """Every task's scalar metrics as {'<NN>_<kind>.<name>': value} (nested ones joined by dots)."""
    flat = {}

    def add(prefix: str, value) -> None:
        if isinstance(value, dict):
            for name, inner in value.items():
                add(f"{prefix}.{name}", inner)
        elif isinstance(value, (bool, int, float, str)) or value is None:
            flat[prefix] = value

    for index, task in enumerate(report["tasks"]):
        add(f"{index + 1:02d}_{task['kind']}", task.get("metrics", {}))
    return flat


def run_variant(scene_path: str, data: dict, out_dir: str, in_worker: bool = False) -> dict:
    """A cluster task (in_worker) or a plain call: one scene run of a variant into out_dir; returns its
    status, wall time and flat metrics (the run's own error message as status when it fails on bad
    input). In a worker the off-screen renderer is released in the thread that used it."""
    from .runner import run_scene

    start = time.perf_counter()
    try:
        report = run_scene(scene_path, out_dir, quiet=True, workers=1, scene_data=data)
    except SprayTaichiError as error:
        return {"status": f"error: {error}", "wall_time_s": time.perf_counter() - start, "metrics": {}}
    finally:
        if in_worker:
            from .render.offscreen import release_renderer

            release_renderer()
    return {"status": "ok", "wall_time_s": time.perf_counter() - start, "metrics": flat_metrics(report)}


def run_sweep(scene_path: str | Path, vary: str, out_dir: str | Path | None = None, scheduler: str | None = None,
              workers: int | None = None, say=print) -> dict:
    """Run every variant of the scene (vary 'KEY=v1,v2,...') and write the sweep folder; returns the
    sweep's summary (also sweep.json). workers: the local cluster's size (default: one per variant, at
    most one per core); one worker and no scheduler: the variants run one after another in this process."""
    from .compute.cluster import default_workers

    key, values = parse_vary(vary)
    variants = scene_variants(scene_path, key, values)
    name = variants[0].get("name", "scene")
    destination = Path(out_dir) if out_dir is not None else Path("results") / f"{name}_sweep_{key.split('.')[-1]}"
    names = [variant_name(key, value) for value in values]
    n = workers if workers is not None else min(len(values), default_workers())
    started = time.perf_counter()
    with ResultFolder(destination) as folder:
        folders = [str(folder.path / sub) for sub in names]
        if scheduler is None and n == 1:
            say(f"sweep {key}: {len(values)} variants, one after another in this process")
            cluster = None
            outcomes = []
            for index, (variant, sub) in enumerate(zip(variants, folders)):
                outcomes.append(run_variant(str(scene_path), variant, sub))
                say(f"sweep {key}: {index + 1}/{len(values)} variants done")
        else:
            with open_client(scheduler, n) as client:
                cluster = describe_client(client)
                say(cluster_line(cluster))
                say(f"sweep {key}: {len(values)} variants as cluster tasks")
                futures = [client.submit(run_variant, str(Path(scene_path).resolve()), variant, sub, True, pure=False)
                           for variant, sub in zip(variants, folders)]
                outcomes = gather_in_order(futures, TaskProgress(say, label=f"sweep {key}", every_s=0.0))
        summary = sweep_summary(scene_path, key, values, names, outcomes, cluster, time.perf_counter() - started)
        columns = ["value", "folder", "status", "wall_time_s"] + summary["metrics"]
        write_records(folder.file("sweep.csv"), columns, [row_of(row, summary["metrics"]) for row in summary["variants"]])
        write_json(folder.file("sweep.json"), summary)
        plotted = plotted_metrics(summary)
        if plotted:
            plot_sweep(folder.file("sweep.png"), key, [row["value"] for row in summary["variants"]], plotted,
                       title=f"{name}: metrics against {key}")
    summary["folder"] = str(destination.resolve())
    return summary


def sweep_summary(scene_path, key: str, values: list, names: list, outcomes: list, cluster: dict | None,
                  wall_s: float) -> dict:
    """The sweep's numbers: per variant its value, folder, status, wall time and flat metrics."""
    metrics: list[str] = []
    for outcome in outcomes:
        metrics += [name for name in outcome["metrics"] if name not in metrics]
    rows = [{"value": value, "folder": name, "status": outcome["status"], "wall_time_s": outcome["wall_time_s"],
             "metrics": outcome["metrics"]} for value, name, outcome in zip(values, names, outcomes)]
    return {"scene_file": str(Path(scene_path).resolve()), "key": key, "values": values, "variants": rows,
            "metrics": metrics, "cluster": cluster, "wall_time_s": wall_s}


def row_of(row: dict, metrics: list[str]) -> dict:
    """A CSV row: value, folder, status, wall time and every metric (empty where a variant has none)."""
    out = {"value": row["value"], "folder": row["folder"], "status": row["status"],
           "wall_time_s": f"{row['wall_time_s']:.3f}"}
    for name in metrics:
        value = row["metrics"].get(name)
        out[name] = "" if value is None else (f"{value:.9g}" if isinstance(value, float) else value)
    return out


def plotted_metrics(summary: dict) -> dict:
    """The numeric metrics to plot, {name: [value or nan per variant]}: those that differ between
    variants (a constant one says nothing about the key; the CSV has it), at most MAX_PLOTTED_METRICS
    (first in report order), then the wall time."""
    chosen = {}
    for name in summary["metrics"]:
        column = [row["metrics"].get(name) for row in summary["variants"]]
        numbers = [float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan for v in column]
        finite = {v for v in numbers if math.isfinite(v)}
        if len(finite) > 1 and len(chosen) < MAX_PLOTTED_METRICS:
            chosen[name] = numbers
    chosen["wall_time_s"] = [row["wall_time_s"] for row in summary["variants"]]
    return chosen
