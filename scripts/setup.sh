#!/usr/bin/env bash
# Install everything `make demo` and `make test` need, from nothing:
# Debian's OSMesa (for headless pyrender), a virtual environment with the
# package and its test tools, PyOpenGL 3.1.10 over pyrender's stale pin, and
# the npm tools (Khronos glTF-Validator) under tools/node_modules.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PY=${PYTHON:-python3}
EXTRAS=${EXTRAS:-test}  # `make bench-quality` adds "bench"; any pip install of the package
                        # pulls pyrender's PyOpenGL 3.1.0 back, so every one goes through here

need_apt=()
ldconfig -p | grep -q 'libOSMesa.so' || need_apt+=(libosmesa6)
ldconfig -p | grep -q 'libEGL_mesa' || need_apt+=(libegl-mesa0 libegl1)
ldconfig -p | grep -q 'libGL.so.1' || need_apt+=(libgl1)
command -v node >/dev/null || need_apt+=(nodejs npm)
[ -x /usr/bin/chromium ] || need_apt+=(chromium)  # three.js tests and the gallery (Playwright drives it)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing system packages: ${need_apt[*]}"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q -e ".[$EXTRAS]"
# pyrender pins PyOpenGL==3.1.0, whose OSMesa binding is broken; 3.1.10 works.
"$VENV/bin/pip" install -q "PyOpenGL==3.1.10" 2>&1 | grep -v "dependency conflicts\|requires PyOpenGL==3.1.0\|dependency resolver" || true

if [ ! -f tools/node_modules/gltf-validator/package.json ] || [ ! -f tools/node_modules/three/package.json ] || [ tools/package.json -nt tools/node_modules/.installed ]; then
  echo "setup: installing npm tools"
  (cd tools && npm install --no-audit --no-fund --loglevel=error >/dev/null && touch node_modules/.installed)
fi
echo "setup: done"
