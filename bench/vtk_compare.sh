#!/usr/bin/env bash
# meso against VTK 9's projected-tetrahedra mapper on the same shell, view and image size, alternated
# in one run (issue 13's peer comparison). Not part of CI: it installs Debian's python3-vtk9 and xvfb
# where missing (as root, like the README's commands), builds meso (make build), then for each round
# times VTK (bench/vtk_projected_tets.py under xvfb-run) and meso (`meso bench`, sort + render).
#
# Usage: bench/vtk_compare.sh [SCENE.json] [ROUNDS] [FRAMES]
#   SCENE   a scene file (default bench/scenes/vase-fur.json: the vase shell, 25 920 tets, fur)
#   ROUNDS  alternations of the two (default 3); FRAMES  timed frames each (default 10)
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-bench/scenes/vase-fur.json}
rounds=${2:-3}
frames=${3:-10}
[ -f "$scene" ] || { echo "vtk_compare.sh: $scene: no such scene file" >&2; exit 2; }

need=()
/usr/bin/python3 -c 'import vtk' 2>/dev/null || need+=(python3-vtk9)
command -v xvfb-run >/dev/null || need+=(xvfb xauth)
if ((${#need[@]})); then
  apt-get update -q >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${need[@]}" >/dev/null
fi
make -s build >/dev/null

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
build/meso shell "$scene" -o "$tmp/shell.vtu" >/dev/null
# The scene's camera as meso frames it (a small square render: the same view as at 512x512).
cam=$(build/meso render "$scene" --width 64 --height 64 -v -o "$tmp/probe.png" 2>&1 | sed -n 's/^meso: camera: //p')
read -r _ eye _ target _ up _ fov <<<"$cam"
echo "scene $scene; camera --eye $eye --target $target --up $up --fov $fov; 512x512, $frames frames a round"

vtk_ms=() meso_ms=()
for r in $(seq "$rounds"); do
  line=$(xvfb-run -a -s "-screen 0 1024x768x24" /usr/bin/python3 bench/vtk_projected_tets.py "$tmp/shell.vtu" \
    --eye "$eye" --target "$target" --up "$up" --fov "$fov" --frames "$frames" --mappers projected)
  echo "round $r: $line"
  vtk_ms+=("$(sed -n 's/^vtk projected: \([0-9.]*\) ms median.*/\1/p' <<<"$line")")
  json="$tmp/bench.json"
  build/meso bench --scenes "$scene" --repeat "$frames" --no-reference --json "$json" >/dev/null
  ms=$(/usr/bin/python3 -c 'import json, sys
r = json.load(open(sys.argv[1]))[0]
print("%.1f %.1f %.1f" % (r["sort_ms"] + r["render_ms"], r["sort_ms"], r["render_ms"]))' "$json")
  read -r total sort render <<<"$ms"
  echo "round $r: meso: $total ms median (sort $sort + render $render)"
  meso_ms+=("$total")
done
/usr/bin/python3 - "${vtk_ms[*]}" "${meso_ms[*]}" <<'EOF'
import statistics, sys
vtk = [float(x) for x in sys.argv[1].split()]
meso = [float(x) for x in sys.argv[2].split()]
v, m = statistics.median(vtk), statistics.median(meso)
print(f"median of rounds: VTK projected tetrahedra {v:.1f} ms, meso {m:.1f} ms: meso {v / m:.2f}x VTK's speed")
EOF
