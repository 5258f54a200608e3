"""The compile service, the package's ground floor beside ``errors``, ``jit``
and ``provenance``: the kernel cache folder and the package digest
(``cache``), generated modules imported from it (``modules``), the portable
math every compiled component calls (``pmath``), the translator of numba's
subset to C99 (``translate``) and C libraries built from it and called like
numba's functions (``native``).  Nothing here imports a package above it."""
