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


INHERITED = """
import os
import numpy as np
from ebdt.runner.allocator import drop_inherited_free_memory, keep_freed_memory
def resident_mb():
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
keep_freed_memory()
held = [np.ones(500_000) for _ in range(40)]  # 160 MB in 4 MB arrays, from the heap
del held  # freed, and kept in the heap for the next frame
read, write = os.pipe()
if os.fork() == 0:  # a child: its free heap memory is its parent's too, copy-on-write
    before = resident_mb()
    assert drop_inherited_free_memory()
    os.write(write, f"{before:.0f} {resident_mb():.0f}".encode())
    os._exit(0)
os.wait()
print(os.read(read, 100).decode())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc only")
def test_a_forked_child_gives_back_the_free_memory_it_inherited():
    result = subprocess.run([sys.executable, "-c", INHERITED], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    before, after = map(float, result.stdout.split())
    assert before - after > 120  # most of the 160 MB freed: no page of it left to copy
