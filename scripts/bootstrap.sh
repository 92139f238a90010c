#!/usr/bin/env bash
# Set causalnav up on a fresh machine: system libraries for headless MuJoCo rendering,
# a virtual environment in .venv, and the package (with the test extra when --test).
# Used by the README's two commands and by .ci/run, so all three install the same way.
set -euo pipefail
cd "$(dirname "$0")/.."

extra=""
[ "${1:-}" = "--test" ] && extra="[test]"

# constraints.txt: the tested versions (the README's numbers were measured with them);
# CAUSALNAV_LATEST=1 takes the newest releases that pyproject.toml's lower bounds admit.
constraints=(-c constraints.txt)
case "${CAUSALNAV_LATEST:-0}" in
  0) ;;
  1) constraints=()
     echo "bootstrap: CAUSALNAV_LATEST=1: installing without constraints.txt" >&2 ;;
  *) echo "bootstrap: CAUSALNAV_LATEST=${CAUSALNAV_LATEST} is neither 1 (newest releases) nor 0 (the tested versions, the default)" >&2
     exit 2 ;;
esac

# Headless rendering: EGL (libegl1 + Mesa's EGL driver) and OSMesa (libosmesa6).
# MuJoCo's wheels bundle everything else. With --test also Debian's Chromium, which the
# browser test (tests/test_browser.py) drives through playwright: playwright's own browser
# download is not used (and cannot work offline).
pkgs=(libegl1 libegl-mesa0 libgl1 libosmesa6 libglib2.0-0)
[ -n "$extra" ] && pkgs+=(chromium)
need=()
for pkg in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "bootstrap: installing ${need[*]}" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  elif command -v sudo >/dev/null && command -v apt-get >/dev/null; then
    echo "bootstrap: installing ${need[*]} with sudo" >&2
    sudo apt-get update -qq
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  else
    echo "bootstrap: missing system packages: ${need[*]}; install them with your package manager (rendering and browser tests will fail without them)" >&2
  fi
fi

python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".${extra}" "${constraints[@]}"
# An editable install does not carry the wheel's causalnav_gymnasium.pth (it registers the
# environments when Gymnasium is imported, since Gymnasium 1.x has no plugin entry points).
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
cp causalnav_gymnasium.pth "$site/"
echo "bootstrap: ready; the environment is .venv" >&2
