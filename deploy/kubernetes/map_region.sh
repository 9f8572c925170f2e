#!/usr/bin/env bash
# Maps a region on Kubernetes: the Indexed Job of deploy/kubernetes/map-region.yaml for each
# pass (grey, sums, crowns), each started when the one before has completed, then the merge.
#
#   deploy/kubernetes/map_region.sh TILES MANIFEST OUT REGION [IMAGE] [PARALLELISM]
#
# TILES is the manifest's tile count (`canopus map --manifest MANIFEST --count -o OUT`);
# MANIFEST, OUT and REGION are paths inside the pods (on the `canopus-data` volume, mounted at
# /data). IMAGE defaults to canopus:latest, PARALLELISM (pods at once) to 16. `kubectl` must
# point at the cluster; RENDER_ONLY=1 prints the manifests instead of applying them.
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 TILES MANIFEST OUT REGION [IMAGE] [PARALLELISM]" >&2
  exit 2
fi
tiles=$1; manifest=$2; out=$3; region=$4; image=${5:-canopus:latest}; par=${6:-16}
template="$(dirname "$0")/map-region.yaml"
# The document of kind `what` (0: the pass job, 1: the merge job) with the fields filled in.
render() {
  awk -v want="$1" 'BEGIN { doc = 0 } /^---$/ { doc++; next } doc == want' "$template" |
    sed -e "s|@PASS@|$2|g" -e "s|@TILES@|$tiles|g" -e "s|@PARALLELISM@|$par|g" -e "s|@IMAGE@|$image|g" \
      -e "s|@MANIFEST@|$manifest|g" -e "s|@OUT@|$out|g" -e "s|@REGION@|$region|g"
}
for pass in grey sums crowns; do
  if [ "${RENDER_ONLY:-}" = 1 ]; then
    render 0 "$pass"
    echo ---
    continue
  fi
  render 0 "$pass" | kubectl apply -f -
  kubectl wait --for=condition=complete --timeout=24h "job/canopus-$pass"
done
if [ "${RENDER_ONLY:-}" = 1 ]; then
  render 1 merge
  exit 0
fi
render 1 merge | kubectl apply -f -
kubectl wait --for=condition=complete --timeout=1h job/canopus-merge
