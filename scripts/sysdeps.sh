#!/usr/bin/env bash
# Install the system libraries mdot-live needs when they are missing.
# As root: apt-get installs them. Otherwise: say exactly what to install.
set -euo pipefail
missing=()
ldconfig -p 2>/dev/null | grep -q 'libportaudio\.so' || missing+=(libportaudio2)
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  echo "installing system packages: ${missing[*]}"
  apt-get update -qq >/dev/null || true
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
else
  echo "mdot-live needs these system packages: ${missing[*]}" >&2
  echo "install them with: sudo apt-get install -y ${missing[*]}" >&2
  echo "(continuing: only the microphone and speaker paths need them)" >&2
fi
