#!/usr/bin/env bash
# Build libsg_shim.so on a rig where the SenseGlove SDK (Adjuvo/SenseGlove-API) is checked out.
#
#   SENSEGLOVE_API=~/SenseGlove-API ./build.sh            # writes ./libsg_shim.so
#   SENSEGLOVE_API=~/SenseGlove-API UBUNTU=v22 ARCH=x86-64 OUT=/opt/teleimpedance/lib ./build.sh
#
# libsgcore.so is built against libc++ (std::__1), so the shim must be compiled with clang++ -stdlib=libc++
# (apt-get install clang libc++-dev libc++abi-dev). The SDK's shared libraries are linked with an rpath, so
# point the driver's `library` setting at the result and keep the SDK folder where it was at build time.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
api="${SENSEGLOVE_API:?set SENSEGLOVE_API to the SenseGlove-API checkout (the folder with include/ and lib/)}"
ubuntu="${UBUNTU:-v22}"     # v20 | v21 | v22: the SDK ships one build per Ubuntu release
arch="${ARCH:-$(uname -m | sed 's/x86_64/x86-64/')}"   # x86-64 | aarch64
libdir="${api}/lib/linux/${ubuntu}/${arch}/release"
out="${OUT:-${here}}"
cxx="${CXX:-clang++}"

for f in "${api}/include/SenseGlove/Core/HandLayer.hpp" "${libdir}/libsgcore.so" "${libdir}/libsgconnect.so"; do
    [[ -e "$f" ]] || { echo "build.sh: missing $f (check SENSEGLOVE_API, UBUNTU and ARCH)" >&2; exit 1; }
done
command -v "$cxx" >/dev/null || { echo "build.sh: $cxx not found: apt-get install clang libc++-dev libc++abi-dev" >&2; exit 1; }

mkdir -p "$out"
"$cxx" -std=c++17 -O2 -fPIC -shared -stdlib=libc++ -fvisibility=hidden \
    -DSGCONNECT_SHARED=1 \
    -I"${api}/include" \
    "${here}/sg_shim.cpp" \
    -L"${libdir}" -lsgcore -lsgconnect -Wl,-rpath,"${libdir}" \
    -o "${out}/libsg_shim.so"

# The ABI check the driver does at configure(): sg_abi_version() must match SG_SHIM_ABI_VERSION.
nm -D --defined-only "${out}/libsg_shim.so" | grep -q ' sg_abi_version$' \
    || { echo "build.sh: sg_abi_version not exported" >&2; exit 1; }
echo "built ${out}/libsg_shim.so (set library = \"${out}/libsg_shim.so\" in the glove section of the rig file)"
