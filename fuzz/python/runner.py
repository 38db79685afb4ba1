"""Runs one target of targets.py under atheris (coverage-guided, libFuzzer's engine).

    .venv-fuzz/bin/python fuzz/python/fuzz_<target>.py [libFuzzer flags] [CORPUS_DIR...]

The gdpnet package, the add-on and the standard-library and NumPy readers they call
(json, wave, zipfile, pickle, numpy.lib.format) are instrumented for coverage.
"""
from __future__ import annotations

import sys

import atheris

INSTRUMENTED = ["gdpnet", "gdpnet_blender", "targets", "json", "wave", "chunk", "zipfile", "pickle",
                "numpy.lib.format", "numpy.lib.npyio", "numpy.lib._npyio_impl", "numpy.lib._format_impl"]


def main(target: str) -> None:
    with atheris.instrument_imports(include=INSTRUMENTED):
        import targets
        if target == "batch_list":
            targets._headless()  # imports the add-on, instrumented, before fuzzing starts
        if target in ("npy_windows", "corpus", "lips"):
            import gdpnet.experiment  # noqa: F401 - the readers these targets import lazily
        if target == "npy_windows":
            targets.ready_model()
        if target == "model_metadata":
            import gdpnet.bake  # noqa: F401
            targets._ready_model_parts()
    fn = targets.TARGETS[target]

    def one_input(data: bytes) -> None:
        fn(data)

    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
