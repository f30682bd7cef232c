#!/usr/bin/env bash
# Builds the device bundle: one folder that a machine with a real GPU can run although it has no
# Rust toolchain and no network, small enough to carry (at most 60 MiB).
#
#   experiments/device/bundle.sh [FOLDER]      # default: target/device-bundle
#
# The folder holds the engine-only `beliefsteer` command (built without the `records` feature,
# so without polars and plotters; stripped), the shared libraries it links that a bare machine
# may lack (OpenBLAS, the Fortran runtime and what they pull in; glibc and libgcc_s are left to
# the machine), the Vulkan loader (wgpu opens it at run time), and check.sh. Run it there as
#
#   FOLDER/check.sh OUTPUT_FOLDER
#
# (see check.sh). The built-in scenarios, planner defaults and mode library are compiled into
# the binary, so no other file of the repository is needed.
set -euo pipefail
cd "$(dirname "$0")/../.."
DEST="${1:-target/device-bundle}"
TARGET="${CARGO_TARGET_DIR:-$PWD/target}"

cargo build --release --locked -p beliefsteer-cli --no-default-features --bin beliefsteer
rm -rf "$DEST"
mkdir -p "$DEST/lib"
cp "$TARGET/release/beliefsteer" "$DEST/beliefsteer"
strip "$DEST/beliefsteer"

# Every shared library the binary links (transitively, as ldd resolves them), except the C
# library's own and libgcc_s, which every Linux machine that runs a Rust binary has.
ldd "$DEST/beliefsteer" | awk '/=> \// { print $3 }' | while read -r lib; do
    case "$(basename "$lib")" in
        libc.so.* | libm.so.* | libpthread.so.* | libdl.so.* | librt.so.* | ld-linux*.so.* | libgcc_s.so.*) ;;
        *) cp -L "$lib" "$DEST/lib/" ;;
    esac
done
# wgpu loads the Vulkan loader with dlopen, so ldd does not list it.
vulkan="$(ldconfig -p | awk '/libvulkan\.so\.1 / { print $NF; exit }')"
if [ -z "$vulkan" ]; then
    echo "bundle.sh: no libvulkan.so.1 here (apt-get install libvulkan1)" >&2
    exit 1
fi
cp -L "$vulkan" "$DEST/lib/"
cp experiments/device/check.sh "$DEST/check.sh"
chmod +x "$DEST/check.sh"
git rev-parse HEAD > "$DEST/COMMIT" 2>/dev/null || echo unknown > "$DEST/COMMIT"

size_kib="$(du -sk "$DEST" | cut -f1)"
ls -l "$DEST" "$DEST/lib"
echo "bundle: $DEST, $((size_kib / 1024)) MiB"
if [ "$size_kib" -gt $((60 * 1024)) ]; then
    echo "bundle.sh: the bundle is over 60 MiB" >&2
    exit 1
fi
