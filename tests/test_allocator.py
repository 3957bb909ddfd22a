"""The allocator settings: freed tensors' memory reused, not faulted in anew (``multipark.allocator``)."""

import subprocess
import sys

import pytest

from multipark.allocator import keep_freed_memory

_LOOP = """
import resource, sys, torch
{setup}
x = torch.ones(10 * 2**20)  # 40 MiB: above glibc's largest dynamic mmap threshold (32 MiB)
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    y = x * 2.0
    del y
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0)
"""


def _faults(setup: str) -> int:
    out = subprocess.run([sys.executable, "-c", _LOOP.format(setup=setup)], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_tensors_are_reused_not_faulted_in_again():
    assert keep_freed_memory()
    pages = 10 * 2**20 * 4 // 4096  # one 40 MiB tensor's pages
    plain = _faults("")
    kept = _faults("from multipark.allocator import keep_freed_memory; assert keep_freed_memory()")
    assert plain > 15 * pages  # each of the 20 products faults its pages in anew
    assert kept < plain / 2  # most products reuse pages an earlier one faulted in


def test_command_line_sets_it(monkeypatch):
    calls = []
    monkeypatch.setattr("multipark.allocator.keep_freed_memory", lambda: calls.append(1) or True)
    from multipark.cli.main import main

    with pytest.raises(SystemExit):
        main(["--version"])
    assert calls == [1]
