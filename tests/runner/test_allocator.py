"""``allocator.keep_freed_memory``: a frame's temporaries reuse memory, no page faults."""

from __future__ import annotations

import subprocess
import sys

import pytest

FAULTS = """
import resource, sys, threading
import numpy as np
if sys.argv[1] == "tuned":
    from ebdt.runner.allocator import keep_freed_memory
    assert keep_freed_memory() and keep_freed_memory()  # once per process, then a no-op
base = np.random.default_rng(0).random(500_000)  # 4 MB: a (3, 3, F) array at 56k faces
def frame():
    held = [base * k for k in range(10)]  # a frame's temporaries, alive together
    return sum(float(h[0]) for h in held)
def frames():
    for _ in range(20):
        frame()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):  # warm-up: the heaps reach their size
    frame()
before = faults()
if sys.argv[2] == "thread":  # as the runner's frames run, on a thread (its own heap)
    worker = threading.Thread(target=frames)
    worker.start()
    worker.join()
frames()
print(faults() - before)
"""
FRAME_PAGES = 40 * 2**20 // 4096  # the pages of one frame's temporaries


def _faults(mode: str, where: str) -> int:
    command = [sys.executable, "-c", FAULTS, mode, where]
    result = subprocess.run(command, capture_output=True, text=True, check=True)
    return int(result.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc only")
def test_freed_memory_is_reused_instead_of_faulted_in_again():
    # glibc's defaults give a frame's temporaries back to the kernel and fault them in
    # again on the next frame (20 frames: about 20 x 10k pages)
    assert _faults("default", "main") > 10 * FRAME_PAGES
    assert _faults("tuned", "main") < FRAME_PAGES  # kept: the frames reuse them
    # on a thread, its heap grows once (one frame's pages), then is reused
    assert _faults("tuned", "thread") < 3 * FRAME_PAGES


def test_keep_freed_memory_is_idempotent():
    from ebdt.runner.allocator import keep_freed_memory

    first = keep_freed_memory()
    assert keep_freed_memory() == first
    assert first == sys.platform.startswith("linux")
