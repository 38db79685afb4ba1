"""setuptools glue: builds gdpnet._native with CMake (configured in CMakeLists.txt).

Everything else lives in pyproject.toml. The extension is built by CMake, not by
setuptools' compiler, so the flags and dependencies are the same as the in-tree build.
"""
import os
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        out_dir = os.path.abspath(os.path.dirname(self.get_ext_fullpath(ext.name)))
        build_dir = os.path.abspath(os.path.join(self.build_temp, "cmake"))
        os.makedirs(build_dir, exist_ok=True)
        src = os.path.dirname(os.path.abspath(__file__))
        subprocess.check_call([
            "cmake", "-S", src, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
            f"-DPython_EXECUTABLE={sys.executable}", "-DGDPNET_BUILD_TESTS=OFF",
            f"-DGDPNET_PACKAGE_DIR={out_dir}",
        ])
        subprocess.check_call(["cmake", "--build", build_dir, "--target", "_native",
                               "--parallel", str(os.cpu_count() or 2)])


setup(ext_modules=[CMakeExtension("gdpnet._native")], cmdclass={"build_ext": CMakeBuild})
