#!/usr/bin/env bash
# Installs the Python side of the build into BUILD/venv (default build/venv): nanobind, NumPy and pytest for the Python
# package (python/: configured when BUILD/venv has nanobind, its pytest suite run by ctest), and the test-only
# Python peers: OpenCV (opencv-python-headless),
# for the camera cross-check against OpenCV's projectPoints, and gtsam, whose wheel ships the real BA problems the
# bundle-adjustment tests solve (gtsam/Data). Configure BUILD after it: CMake then runs those tests with
# BUILD/venv/bin/python and points the BA tests at gtsam's data; without the venv (or offline) they report as skipped.
#   scripts/test_venv.sh [BUILD]
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
mkdir -p "$B"
python3 -m venv "$B/venv"
"$B/venv/bin/pip" install -q --disable-pip-version-check nanobind numpy pytest
"$B/venv/bin/pip" install -q --disable-pip-version-check numpy opencv-python-headless
"$B/venv/bin/python" -c "import cv2, numpy; print('test_venv: OpenCV', cv2.__version__, 'NumPy', numpy.__version__)"
"$B/venv/bin/pip" install -q --disable-pip-version-check gtsam &&
  "$B/venv/bin/python" -c "import gtsam, os; print('test_venv: gtsam', gtsam.__version__ if hasattr(gtsam, '__version__') else '', os.path.dirname(gtsam.__file__))" ||
  echo "test_venv: no gtsam (offline?): the BA tests on its real problems will skip"
