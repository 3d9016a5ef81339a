"""A sweep stopped at a chosen point: the child process signals itself right after its n-th chunk is on
disk, so the stop falls part-way however fast the machine (an outside signal races the chunks).  The child
takes SIGINT as Ctrl-C even where it was started in the background (where SIGINT is ignored, and Python
then keeps ignoring it)."""

import signal
import subprocess
import sys

CHILD = """
import os, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C as at a terminal (a background job ignores it)
from spong_mj.maps.checkpoint import ChunkStore
save = ChunkStore.save
sent = []
def save_then_stop(self, *args, **kwargs):
    save(self, *args, **kwargs)
    if len(self.done) >= {n_chunks} and not sent:  # once
        sent.append(True)
        os.kill(os.getpid(), {signal})
ChunkStore.save = save_then_stop
from spong_mj.cli import run
from spong_mj.cli.sweep import main
sys.argv[0] = "spong_mj.sweep"
sys.exit(run("spong_mj.sweep", main))
"""


def sweep_stopped_after(n_chunks: int, sig: signal.Signals, args: list[str], **kwargs) -> subprocess.CompletedProcess:
    """`python -m spong_mj.sweep *args`, sent `sig` by itself once `n_chunks` chunks are saved."""
    child = CHILD.format(n_chunks=n_chunks, signal=int(sig))
    return subprocess.run([sys.executable, "-c", child, *args], capture_output=True, text=True, timeout=300, **kwargs)
