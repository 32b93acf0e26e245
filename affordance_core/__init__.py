"""Affordance Factory core: plain, importable Python (no Prefect).

Modules, one concept each:

- :mod:`affordance_core.errors`       -- ``ToolInputError`` for bad input.
- :mod:`affordance_core.cloud`        -- the ``ToolCloud`` value type.
- :mod:`affordance_core.io`           -- read/write .ply .pcd .obj .stl .off.
- :mod:`affordance_core.preprocess`   -- rescale, centre, downsample, outliers, normals.
- :mod:`affordance_core.superquadric` -- the ``Superquadric`` value type.
- :mod:`affordance_core.materials`    -- density table.
- :mod:`affordance_core.tools`        -- procedural built-in tools.
- :mod:`affordance_core.render`       -- headless PNG pictures.

SI units throughout: metres, kilograms, radians, kg*m^2, seconds.
"""

__version__ = "0.1.0"
