#!/usr/bin/env bash
# Headless OpenGL for MuJoCo's offscreen renderer (vicjax.render) on a Debian/Ubuntu CI machine
# with no GPU and no display: Mesa's EGL with its llvmpipe software rasteriser, which is what
# MUJOCO_GL=egl finds there. (A GPU machine with the NVIDIA driver already has EGL.)
#
#   libegl1          libEGL.so.1, the GLVND EGL dispatcher MuJoCo's EGL context loads
#   libegl-mesa0     Mesa's EGL vendor library (EGL_EXT_platform_device + a software device)
#   libgl1-mesa-dri  the DRI drivers, among them swrast/llvmpipe that does the rendering
#   libopengl0       libOpenGL.so.0, the GLVND desktop-GL dispatcher PyOpenGL's EGL platform loads
#
# Idempotent: installs only the packages dpkg does not list as installed, quietly. Where there is
# no apt-get/dpkg (not Debian), or it cannot install (not root, no passwordless sudo), it says so
# and exits 0 without touching anything: vicjax.render then reports what is missing and the
# rendering test skips. An apt-get that runs and fails exits non-zero, so CI shows it.
set -euo pipefail

PKGS=(libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0)

if ! command -v apt-get >/dev/null 2>&1 || ! command -v dpkg-query >/dev/null 2>&1; then
    echo "install_gl: no apt-get/dpkg on this machine; not installing ${PKGS[*]}" >&2
    exit 0
fi

missing=()
for pkg in "${PKGS[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
    [[ "$status" == "install ok installed" ]] || missing+=("$pkg")
done
if ((${#missing[@]} == 0)); then
    exit 0
fi

sudo=()
if [[ "$(id -u)" -ne 0 ]]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        sudo=(sudo -n)
    else
        echo "install_gl: missing ${missing[*]} but not root (and no passwordless sudo);" \
            "install them with: apt-get install ${missing[*]}" >&2
        exit 0
    fi
fi

echo "install_gl: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt_install() {
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}
# Package lists may be absent (a fresh image) or stale (a removed version): refresh them and
# try once more only when the first attempt fails, so a machine with good lists skips the update.
if ! apt_install 2>/dev/null; then
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    apt_install
fi
