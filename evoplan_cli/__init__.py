"""evoplan: evolvable motion planning for robot arms carrying payloads of unknown mass."""

import os

# numpy's BLAS single-threaded unless the user says otherwise (set before numpy loads; worker processes
# inherit it): the products here are small (a segment's ticks), where a second BLAS thread only contends
# with the simulation workers for the cores (about 3x slower per product on a loaded 2-core machine).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
