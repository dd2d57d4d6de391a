"""A worker process of `evaluation_pool.PlacementEvaluator`: `python -m spraytaichi.robot.evaluation_worker`.

The evaluator starts its workers as fresh interpreters rather than forking itself: the evaluation
calls Taichi kernels, and a Taichi runtime inherited through fork hangs, while a fresh process starts
its own (one CPU thread each, `SPRAYTAICHI_CPU_THREADS=1`). A fresh interpreter also never imports the
user's main script, so scripts need no `if __name__ == "__main__"` guard.

Protocol on stdin / stdout, one pickle per message: first the PlacementProblem, then placements X
(k, 5), each answered by ("ok", [Evaluation, ...]) or ("error", traceback text); None ends the process.
Anything libraries print goes to /dev/null (pybullet and Taichi write banners to stdout, which would
break the protocol); error output stays on stderr. Ctrl-C is left to the parent, which stops handing
out chunks and ends its workers.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import traceback


def main() -> None:
    # Ctrl-C reaches the whole process group: the parent handles it and ends its workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    messages_out = os.fdopen(os.dup(1), "wb")
    messages_in = sys.stdin.buffer
    quiet = os.open(os.devnull, os.O_WRONLY)
    os.dup2(quiet, 1)
    from .placement_evaluation import PlacementWorker

    problem = pickle.load(messages_in)
    worker = PlacementWorker(problem)
    while True:
        try:
            X = pickle.load(messages_in)
        except EOFError:
            break
        if X is None:
            break
        try:
            answer = ("ok", worker.evaluate(X))
        except Exception:  # noqa: BLE001 - any failure goes back to the parent, which raises it
            answer = ("error", traceback.format_exc())
        pickle.dump(answer, messages_out, protocol=pickle.HIGHEST_PROTOCOL)
        messages_out.flush()
    worker.close()


if __name__ == "__main__":
    main()
