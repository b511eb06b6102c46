#!/usr/bin/env bash
# Rebuilds the dashboard's vendored plotting library (web/vendor/) from the
# npm registry at the versions of web/package-lock.json. The server compiles
# web/ into its binary (src/service/api/dashboard.rs): run this, then
# `cargo build --release`. Nothing is fetched at run time.
set -euo pipefail
cd "$(dirname "$0")/../web"
npm ci --no-audit --no-fund --loglevel=error
mkdir -p vendor
cp node_modules/d3/dist/d3.min.js vendor/d3.min.js
cp node_modules/@observablehq/plot/dist/plot.umd.min.js vendor/plot.umd.min.js
cp node_modules/d3/LICENSE vendor/d3.LICENSE
cp node_modules/@observablehq/plot/LICENSE vendor/plot.LICENSE
version() { node -p "JSON.parse(require('fs').readFileSync('node_modules/$1/package.json')).version"; }
echo "web/vendor: d3 $(version d3), @observablehq/plot $(version @observablehq/plot)"
