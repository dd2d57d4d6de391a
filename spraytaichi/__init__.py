"""spraytaichi: spray-coating path planning and simulation on triangle meshes (after Kout 2015).

    import spraytaichi as st
    shape = st.make_shape("saddle", edge_mm=4)
    surface = st.Surface(shape.vertices, shape.faces, given_normals=shape.normals)
    report = st.run_scene("scenes/demo.yaml", "results/demo")

Importing the package is cheap: names are loaded on first use, and Taichi starts only when a compute
function runs (spraytaichi.compute.device owns ti.init).
"""

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Surface": "spraytaichi.surface.mesh",
    "load_surface": "spraytaichi.surface.mesh",
    "make_shape": "spraytaichi.surface.shapes",
    "SHAPE_NAMES": "spraytaichi.surface.shapes",
    "resample_uniform": "spraytaichi.surface.resample",
    "GunModel": "spraytaichi.deposition.gun",
    "GunSet": "spraytaichi.deposition.coating",
    "SamplePoints": "spraytaichi.deposition.coating",
    "influence_pairs": "spraytaichi.deposition.coating",
    "coating_heights": "spraytaichi.deposition.coating",
    "sample_points_at_vertices": "spraytaichi.deposition.coating",
    "coating_metrics": "spraytaichi.deposition.metrics",
    "TriangleBVH": "spraytaichi.compute.bvh",
    "init_compute": "spraytaichi.compute.device",
    "run_scene": "spraytaichi.runner",
    "load_scene": "spraytaichi.scene",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'spraytaichi' has no attribute {name!r}")
    module = importlib.import_module(_EXPORTS[name])
    value = getattr(module, "init" if name == "init_compute" else name)
    globals()[name] = value
    return value
