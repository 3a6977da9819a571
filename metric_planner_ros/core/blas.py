"""A scope in which the calling thread's BLAS runs on one thread (the Router of metric.field and the map planner)."""
from __future__ import annotations


class single_threaded_blas:
    """Scope in which this thread's OpenBLAS calls use one thread (``openblas_set_num_threads_local`` of scipy's
    bundled OpenBLAS, the library numba's ``@`` calls; a no-op where it is not found). The Router's small matrix
    products (``metric.router_kernel.scene_tables``) took 46 ms for 100 keypoints and 70 ms for 1000 with
    OpenBLAS's threads on the 2 shared cores, 0.5 ms and 9 ms with one."""

    _fn = False

    @classmethod
    def _setter(cls):
        if cls._fn is False:
            cls._fn = None
            try:
                import ctypes
                import glob
                import os
                import scipy
                for lib in sorted(glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs",
                                                         "libscipy_openblas*.so*"))):
                    fn = getattr(ctypes.CDLL(lib), "openblas_set_num_threads_local", None)
                    if fn is not None:
                        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_int]
                        cls._fn = fn
                        break
            except Exception:  # noqa: BLE001 - any failure: leave the threads as they are
                cls._fn = None
        return cls._fn

    def __enter__(self):
        fn = self._setter()
        self.old = fn(1) if fn is not None else None
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            self._setter()(self.old)
        return False
