"""Test-session settings.

The suite runs many small dense eigenvalue problems; on a 2-core CI machine
threaded OpenBLAS spends more time synchronising its threads than computing
(a 236 × 236 ``eig`` measured 8 s with two threads under load, 0.06 s with
one). One BLAS thread per process keeps the suite fast and its timing stable.
This must run before numpy is first imported, which conftest.py does.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
