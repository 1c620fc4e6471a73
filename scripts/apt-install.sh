#!/usr/bin/env bash
# apt-get install PACKAGES without starting any service they ship (a policy-rc.d that refuses,
# only while this runs and only if the machine has none), as root or through sudo.
set -euo pipefail
SUDO=$([ "$(id -u)" = 0 ] || echo sudo)
policy=/usr/sbin/policy-rc.d
made=
if [ ! -e "$policy" ]; then
  printf '#!/bin/sh\nexit 101\n' | $SUDO tee "$policy" >/dev/null
  $SUDO chmod +x "$policy"
  made=1
fi
trap '[ -z "$made" ] || $SUDO rm -f "$policy"' EXIT
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "$@"
