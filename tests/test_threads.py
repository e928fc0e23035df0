"""Compiling in threads (the console and the language server do): the same canon as one at a time."""

import pathlib
import threading

from rbcnc.canon import format_op
from rbcnc.interp.compile import compile_file
from rbcnc.lang import parser

PROGRAMS = sorted((pathlib.Path(__file__).parent.parent / "programs").glob("*.rbp"))
CORPUS = sorted((pathlib.Path(__file__).parent / "programs" / "ok").glob("*.rbp"))


def canon(path):
    compiled = compile_file(str(path))
    return [d.key() for d in compiled.diagnostics], [format_op(op) for op in compiled.ops]


def test_programs_compiled_in_threads_give_the_canon_they_give_alone():
    import sys

    files = PROGRAMS + CORPUS[:30]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # threads switch as often as they can: a race shows at once
    try:
        _compile_in_threads(files)
    finally:
        sys.setswitchinterval(interval)


def _compile_in_threads(files):
    parser._default_parser = None  # an empty shape cache: every shape is parsed, in whichever thread meets it
    alone = {path: canon(path) for path in files}
    for _ in range(4):
        parser._default_parser = None
        found: dict = {}
        barrier = threading.Barrier(len(files))

        def work(path, found=found, barrier=barrier):
            barrier.wait()
            found[path] = canon(path)

        threads = [threading.Thread(target=work, args=(path,)) for path in files]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert found == alone
