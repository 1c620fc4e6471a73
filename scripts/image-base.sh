#!/usr/bin/env bash
# A Debian bookworm base image without an image registry: mmdebstrap builds a minbase rootfs
# from Debian's packages (with Python and the Mesa offscreen GL libraries the worker needs, at
# the versions docker/Dockerfile pins), and the container engine imports it as an image.
#   scripts/image-base.sh [TAG]     (default localhost/legoeca-base:bookworm)
# ENGINE (podman or docker), MIRROR (default the host's first Debian mirror) may be set.
set -euo pipefail
cd "$(dirname "$0")/.."

TAG=${1:-localhost/legoeca-base:bookworm}
ENGINE=${ENGINE:-$(command -v podman >/dev/null && echo podman || echo docker)}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
SECURITY=${SECURITY_MIRROR:-http://deb.debian.org/debian-security}
command -v mmdebstrap >/dev/null || { echo "image-base: mmdebstrap not found (make image-deps)" >&2; exit 3; }

# the Mesa packages with their pins, as the Dockerfile's MESA_PACKAGES argument lists them
mesa=$(sed -n 's/^ARG MESA_PACKAGES="\(.*\)"$/\1/p' docker/Dockerfile)
[ -n "$mesa" ] || { echo "image-base: no ARG MESA_PACKAGES in docker/Dockerfile" >&2; exit 1; }
include="python3,python3-venv,ca-certificates,$(echo "$mesa" | tr ' ' ',')"

mkdir -p .image
tar=.image/base-bookworm.tar
t0=$(date +%s)
mmdebstrap --variant=minbase --quiet --include="$include" \
  --aptopt='Acquire::Retries "3"' \
  --customize-hook='rm -rf "$1"/var/lib/apt/lists/* "$1"/var/cache/apt/*.bin' \
  bookworm "$tar" \
  "deb $MIRROR bookworm main" "deb $MIRROR bookworm-updates main" \
  "deb $SECURITY bookworm-security main"
t1=$(date +%s)
"$ENGINE" import --change 'CMD ["/bin/bash"]' "$tar" "$TAG" >/dev/null
t2=$(date +%s)
echo "image-base: $TAG from mmdebstrap: rootfs $(du -h "$tar" | cut -f1) in $((t1 - t0)) s, import in $((t2 - t1)) s"
rm -f "$tar"
