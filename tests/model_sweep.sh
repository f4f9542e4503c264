#!/usr/bin/env bash
# Renders every model file of assimp-testmodels (every file whose extension `meso meshes --formats`
# lists) at 64x64 with default options, each under 60 s: each must render or fail with a clear
# one-line error (exit 1); a crash, an abort or a hang fails the sweep. Prints the counts, and fails
# if fewer than MIN_RENDERED render.
set -u
meso=$1 models=$2 min_rendered=$3
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
exts=$("$meso" meshes --formats) || exit 1
list="$out/list"
: > "$list"
while IFS= read -r -d '' f; do
  name=$(basename "$f" | tr 'A-Z' 'a-z')
  for e in $exts; do
    case "$name" in *."$e") printf '%s\0' "$f" >> "$list"; break ;; esac
  done
done < <(find "$models" -type f -print0 | sort -z)
one() {
  local f=$1 dir=$2 id
  id=$(printf '%s' "$f" | md5sum | cut -c1-12)
  timeout 60 "$MESO" render --mesh "$f" --width 64 --height 64 --max-memory 8192 -o "$dir/$id.png" \
    > "$dir/$id.log" 2>&1
  echo "$? $f"
}
export -f one
export MESO=$meso
xargs -0 -P "$(nproc)" -I{} bash -c 'one "$1" "$2"' _ {} "$out" < "$list" > "$out/results"
total=$(wc -l < "$out/results")
rendered=$(grep -c '^0 ' "$out/results")
failed=$(grep -c '^1 ' "$out/results")
bad=$(grep -v '^[01] ' "$out/results")
echo "model files: $total; rendered: $rendered; failed with an error: $failed"
status=0
if [ -n "$bad" ]; then
  echo "crashed or hung (exit status, file):"
  echo "$bad"
  status=1
fi
# Every failure is one line naming the input.
while read -r rc f; do
  id=$(printf '%s' "$f" | md5sum | cut -c1-12)
  if ! grep -q '^meso: ' "$out/$id.log"; then echo "no error line for $f"; status=1; fi
done < <(grep '^1 ' "$out/results")
if [ "$rendered" -lt "$min_rendered" ]; then echo "fewer than $min_rendered rendered"; status=1; fi
exit $status
