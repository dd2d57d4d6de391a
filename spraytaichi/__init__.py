"""spraytaichi: spray-coating path planning and simulation on triangle meshes (after Kout 2015).

Importing the package is cheap: Taichi starts only when a compute function is first used.
"""

__version__ = "0.1.0"
