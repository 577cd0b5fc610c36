#!/usr/bin/env bash
# Install the bare-metal Cortex-M toolchain and the emulator the firmware tests use:
# gcc-arm-none-eabi, libnewlib-arm-none-eabi (C library + rdimon semihosting specs) and
# qemu-system-arm, from the Debian registry with apt-get, only when something is absent.
#
#   usage: tools/install_firmware_toolchain.sh
#
# Idempotent and quiet: exits 0 at once when arm-none-eabi-gcc, newlib's rdimon.specs and
# qemu-system-arm are all present. Otherwise runs `apt-get update` then
# `apt-get install -y --no-install-recommends ...` (needs root; ~26 s, ~110 MB). Where apt is
# unavailable (not Debian, or not root) it prints one line saying so and exits 0: the tests
# that need the cross toolchain then skip with that reason.
# Concurrent runs (parallel test sessions) are serialised with flock.
set -euo pipefail

PACKAGES=(gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)

present() {
    command -v arm-none-eabi-gcc >/dev/null 2>&1 \
        && command -v qemu-system-arm >/dev/null 2>&1 \
        && [[ -n "$(arm-none-eabi-gcc -print-file-name=rdimon.specs 2>/dev/null)" ]] \
        && [[ -f "$(arm-none-eabi-gcc -print-file-name=rdimon.specs)" ]]
}

if present; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install_firmware_toolchain.sh: apt-get not available; install ${PACKAGES[*]} by hand" \
         "(firmware cross/QEMU tests will be skipped)"
    exit 0
fi
if [[ "$(id -u)" -ne 0 ]]; then
    echo "install_firmware_toolchain.sh: not root, cannot apt-get install ${PACKAGES[*]}" \
         "(firmware cross/QEMU tests will be skipped)"
    exit 0
fi

lock=/tmp/psmeid-firmware-toolchain.lock
exec 9>"$lock"
flock 9
if present; then
    exit 0
fi
log="$(mktemp /tmp/psmeid-firmware-toolchain.XXXXXX.log)"
echo "installing ${PACKAGES[*]} with apt-get (first time: ~30 s)"
export DEBIAN_FRONTEND=noninteractive
if ! apt-get update -qq >"$log" 2>&1 \
    || ! apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >>"$log" 2>&1; then
    echo "install_firmware_toolchain.sh: apt-get failed; last lines of $log:" >&2
    tail -n 30 "$log" >&2 || true
    exit 1
fi
rm -f "$log"
present || { echo "install_firmware_toolchain.sh: installed, but the toolchain is still incomplete" >&2; exit 1; }
