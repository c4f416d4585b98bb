"""scipy.signal.sosfiltfilt on the files written by the filter_bench example (one process,
as scipy filters; the Rust side uses two threads)."""

import sys
import time

import numpy as np
from scipy import signal

folder = sys.argv[1]
sos = np.fromfile(f"{folder}/sos.f64", dtype="<f8").reshape(-1, 6)
x = np.fromfile(f"{folder}/signals.f64", dtype="<f8").reshape(66, -1)
started = time.perf_counter()
y = signal.sosfiltfilt(sos, x, axis=-1)
secs = time.perf_counter() - started
print(f"scipy sosfiltfilt: {secs:.2f} s (check {y[:, x.shape[1] // 2].sum():.6f})")
