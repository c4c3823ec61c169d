#!/usr/bin/env bash
# Private development build: tools/dev_build.sh NAME
# Builds the extension into build/dev-NAME and stages an importable package at
# build/dev-NAME/stage (symlinks to python/peclet plus the fresh .so), so several people
# can build and test side by side without reinstalling into .venv. Use it as
#   PYTHONPATH=build/dev-NAME/stage .venv/bin/python -m pytest tests/...
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: tools/dev_build.sh NAME}
b=build/dev-$name
py=.venv/bin/python
if [ ! -f "$b/build.ninja" ]; then
  cmake -S . -B "$b" -G Ninja -DCMAKE_BUILD_TYPE=${BUILD_TYPE:-Release} \
    -DSKBUILD_PROJECT_NAME=peclet -DSKBUILD_PROJECT_VERSION=0.1.0 \
    -DPython_EXECUTABLE="$PWD/$py" -Dpybind11_DIR="$($py -m pybind11 --cmakedir)" ${CMAKE_ARGS:-} >/dev/null
fi
cmake --build "$b" >"$b/build.log" || { cat "$b/build.log"; exit 1; }
rm -rf "$b/stage"
mkdir -p "$b/stage"
cp -rs "$PWD/python/peclet" "$b/stage/peclet"
cp "$b"/_peclet*.so "$b/stage/peclet/"
echo "$PWD/$b/stage"
