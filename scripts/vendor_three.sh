#!/usr/bin/env bash
# Rebuild gltf_thumbs/gallery/web/vendor/three.bundle.js from the pinned npm `three`
# (tools/package.json; installed by `make setup`) with the pinned esbuild.
#
# Why a bundle: the gallery page must work from file://, where Chromium
# refuses ES modules (CORS, origin 'null'), so three.js and its GLTFLoader are
# bundled into one classic script that sets `window.GT3` (only the classes the
# page uses, tree-shaken and minified). The output is committed (the package
# works without Node); tests/test_viewers.py checks that it is exactly what
# this script makes from the pinned versions. The gallery's default drawing
# worker no longer loads it (web/glview.js, plain WebGL 2); the gallery's
# ?mode=blit, ?mode=scissor and ?renderer=three pages and the viewer tests do.
# Usage: scripts/vendor_three.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-gltf_thumbs/gallery/web/vendor/three.bundle.js}
T=tools/node_modules
if [ ! -f "$T/three/package.json" ] || [ ! -x "$T/.bin/esbuild" ]; then
  echo "vendor_three: run make setup first (npm three, esbuild)" >&2
  exit 3
fi
VERSION=$(node -p "require('./$T/three/package.json').version")
mkdir -p "$(dirname "$OUT")"
ENTRY="$T/.gltf-thumbs-three-entry.js" # inside node_modules, so "three" resolves
trap 'rm -f "$ENTRY"' EXIT
cat >"$ENTRY" <<'JS'
export {
  WebGLRenderer, Scene, PerspectiveCamera, AmbientLight, DirectionalLight, Color, Vector3,
  Matrix3, Matrix4, SRGBColorSpace, NoToneMapping, DoubleSide, Mesh, MeshStandardMaterial,
  BufferGeometry, BufferAttribute, Group, REVISION,
} from "three";
export { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
JS
"$T/.bin/esbuild" "$ENTRY" --bundle --format=iife --global-name=GT3 --minify \
  --legal-comments=none --target=es2020 --log-level=warning \
  --banner:js="/* three.js (npm three@$VERSION, MIT licence: LICENSE.three.txt), bundled by scripts/vendor_three.sh */" \
  --outfile="$OUT"
cp "$T/three/LICENSE" "$(dirname "$OUT")/LICENSE.three.txt"
echo "vendor_three: $OUT ($(wc -c <"$OUT") bytes, three $VERSION)"
