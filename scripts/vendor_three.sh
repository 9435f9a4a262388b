#!/usr/bin/env bash
# Rebuild o3dface/view/static/three.min.js: three.js (pinned) with its GLTFLoader and
# OrbitControls, bundled by esbuild (pinned) into one minified classic script that defines
# window.O3DTHREE = {THREE, GLTFLoader, OrbitControls} (a classic script, not an ES module, so
# the single-file viewer can inline it: a page opened from disk cannot import modules).
# Needs Node + npm and the npm registry; run from anywhere. Licence: three.js is MIT
# (copied to o3dface/view/static/LICENSE-three.txt; see NOTICE).
set -euo pipefail
THREE_VERSION=0.170.0
ESBUILD_VERSION=0.24.0
here="$(cd "$(dirname "$0")/.." && pwd)"
out="$here/o3dface/view/static"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
npm init -y >/dev/null
npm install --no-audit --no-fund --save-exact "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION" >/dev/null
cat > entry.js <<'JS'
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
window.O3DTHREE = { THREE, GLTFLoader, OrbitControls };
JS
npx esbuild entry.js --bundle --minify --format=iife --legal-comments=none --target=es2020 \
    --banner:js="/* three.js r${THREE_VERSION#0.} (MIT, https://github.com/mrdoob/three.js) + GLTFLoader + OrbitControls; built by scripts/vendor_three.sh */" \
    --outfile="$out/three.min.js"
cp node_modules/three/LICENSE "$out/LICENSE-three.txt"
ls -l "$out/three.min.js"
