#!/usr/bin/env bash
# The system libraries the workspace links: OpenBLAS and the GNU Fortran runtime, for the
# SDP cone of Clarabel (pgo-core's test oracle for the SE-Sync certificate).
#
# Idempotent: it first tries to link a program against them and installs the Debian packages
# (libopenblas-dev, libgfortran-<gcc major>-dev) only when that fails. Runs as the first step
# of `cargo xtask ci`; run it by hand on a new machine before `cargo test`.
set -euo pipefail

links() {
  local dir
  dir=$(mktemp -d)
  printf 'int main(void){return 0;}\n' > "$dir/t.c"
  if cc "$dir/t.c" -o "$dir/t" -lopenblas -lgfortran >/dev/null 2>&1; then
    rm -rf "$dir"
    return 0
  fi
  rm -rf "$dir"
  return 1
}

if links; then
  echo "system deps: OpenBLAS and libgfortran link"
  exit 0
fi

gcc_major=$(cc -dumpversion | cut -d. -f1)
packages=(libopenblas-dev "libgfortran-${gcc_major}-dev")
if [ "$(id -u)" -eq 0 ]; then
  sudo=()
elif command -v sudo >/dev/null 2>&1; then
  sudo=(sudo)
else
  echo "system deps: need ${packages[*]} (apt) but am not root and have no sudo" >&2
  exit 1
fi
echo "system deps: installing ${packages[*]}"
export DEBIAN_FRONTEND=noninteractive
if ! "${sudo[@]}" apt-get install -y --no-install-recommends "${packages[@]}"; then
  "${sudo[@]}" apt-get update
  "${sudo[@]}" apt-get install -y --no-install-recommends "${packages[@]}"
fi
links || { echo "system deps: installed ${packages[*]} but still cannot link -lopenblas -lgfortran" >&2; exit 1; }
echo "system deps: installed"
