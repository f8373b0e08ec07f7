"""Device code of warpphys (imported as ``warpphys.kernels``).

Only ``@wp.func``, ``@wp.struct``, ``@wp.kernel`` and ``make_*`` kernel factories live here;
host-side orchestration lives in ``warpphys``. Modules are named by pipeline stage.
"""
