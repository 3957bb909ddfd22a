"""The allocator settings: large tensors served from the heap and reused, not mapped anew (``multipark.allocator``)."""

import platform
import subprocess
import sys

import pytest

# In a fresh process: how many blocks glibc has mapped on their own (mallinfo2's hblks) while a 40 MiB tensor lives,
# and how many bytes of the heap are in use then and after it is freed (a page-size-independent count).
_PROBE = """
import ctypes, torch
{setup}
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
                 "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
before = libc.mallinfo2().hblks
x = torch.ones(10 * 2**20)  # 40 MiB: above glibc's largest dynamic mmap threshold (32 MiB)
during = libc.mallinfo2().hblks
print(during - before)
"""


def _mapped_blocks(setup: str) -> int:
    out = subprocess.run([sys.executable, "-c", _PROBE.format(setup=setup)], capture_output=True, text=True,
                         check=True)
    return int(out.stdout.split()[-1])


def _glibc_at_least(major: int, minor: int) -> bool:
    lib, version = platform.libc_ver()
    return lib == "glibc" and tuple(int(v) for v in version.split(".")[:2]) >= (major, minor)


@pytest.mark.skipif(not _glibc_at_least(2, 35), reason="glibc 2.35 or later (mmap thresholds above 32 MiB)")
def test_a_large_tensor_comes_from_the_heap_with_the_settings():
    assert _mapped_blocks("") == 1  # glibc's defaults: a mapping of its own, unmapped when freed
    assert _mapped_blocks("from multipark.allocator import keep_freed_memory; assert keep_freed_memory()") == 0


def test_command_line_sets_it(monkeypatch):
    calls = []
    monkeypatch.setattr("multipark.allocator.keep_freed_memory", lambda: calls.append(1) or True)
    from multipark.cli.main import main

    with pytest.raises(SystemExit):
        main(["--version"])
    assert calls == [1]
