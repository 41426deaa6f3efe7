"""Run the command line in this process and kill the process with SIGKILL at a chosen point, as a crash or
``kill -9`` would: no exception handler, no ``finally``, no manifest (tests/test_checkpoint.py).

    python tests/killed_run.py after-frame K  run|resume ...   killed once frame K is written
    python tests/killed_run.py in-checkpoint K run|resume ...  killed half-way through writing checkpoint K
                                                               (a partial temp file is left behind)
    python tests/killed_run.py never 0 run|resume ...          not killed
"""
import os
import signal
import sys

import numpy as np

from taichi_tube import runner
from taichi_tube.__main__ import main


def _kill():
    os.kill(os.getpid(), signal.SIGKILL)


def after_frame(frame):
    write = runner._Exporter.write

    def write_then_die(self):
        write(self)
        if self.frames == frame + 1:
            _kill()
    runner._Exporter.write = write_then_die


def in_checkpoint(frame):
    savez, write = np.savez, runner.Checkpoints.write

    def write_watched(self, sim, exporter, *args):
        if exporter.frames - 1 == frame:
            def savez_half_then_die(f, **arrays):
                savez(f, **arrays)
                f.flush()
                f.truncate(f.tell() // 2)
                f.flush()
                _kill()
            np.savez = savez_half_then_die
        return write(self, sim, exporter, *args)
    runner.Checkpoints.write = write_watched


if __name__ == "__main__":
    how, frame = sys.argv[1], int(sys.argv[2])
    if how != "never":
        {"after-frame": after_frame, "in-checkpoint": in_checkpoint}[how](frame)
    sys.exit(main(sys.argv[3:]))
