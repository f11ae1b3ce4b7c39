#!/usr/bin/env bash
# Build BehaviorTree.CPP 4.10.0 once into a cache outside the repository, for the tests that load gebt's
# XML in the real library (tests/btcpp/). Idempotent: if the install is there (its stamp names the same
# tarball), it only prints the prefix. Concurrent callers wait on a lock instead of building twice.
#
#   tools/build_btcpp.sh            # prints the install prefix on stdout (the build log goes to stderr)
#
#   tools/build_btcpp.sh --no-install  # never apt-get the build tools; exit 3 naming them when missing (tests)
#
# BTCPP_TARBALL  the source (default: third_party/BehaviorTree.CPP-4.10.0.tar.gz in the repository)
# BTCPP_PREFIX   the install prefix (default ${XDG_CACHE_HOME:-~/.cache}/gebt/btcpp-4.10.0)
set -euo pipefail
version=4.10.0
repo=$(cd "$(dirname "$0")/.." && pwd)
tarball=${BTCPP_TARBALL:-$repo/third_party/BehaviorTree.CPP-$version.tar.gz}
install=1
[[ ${1:-} == --no-install ]] && install=0
prefix=${BTCPP_PREFIX:-${XDG_CACHE_HOME:-$HOME/.cache}/gebt/btcpp-$version}
stamp=$prefix/.gebt-built

if [[ ! -f $tarball ]]; then
    echo "error: BehaviorTree.CPP source not found: $tarball (set BTCPP_TARBALL)" >&2
    exit 1
fi
sum=$(sha256sum "$tarball" | cut -d' ' -f1)
built() { [[ -f $stamp && $(cat "$stamp") == "$sum" ]]; }

if ! built; then
    mkdir -p "$(dirname "$prefix")"
    exec 9>"$prefix.lock"
    flock 9
    if ! built; then  # another caller may have built it while this one waited for the lock
        work=$(mktemp -d "$(dirname "$prefix")/build.XXXXXX")
        trap 'rm -rf "$work"' EXIT
        tools=()
        for tool in cmake make g++; do command -v "$tool" >/dev/null || tools+=("$tool"); done
        if ((${#tools[@]})); then  # Debian's packages of the same names; as root (CI), install them
            if ((install)) && [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
                apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${tools[@]}" >&2
            else
                echo "error: building BehaviorTree.CPP needs ${tools[*]}: install ${tools[*]} (Debian: apt-get install ${tools[*]})" >&2
                exit 3
            fi
        fi
        echo "building BehaviorTree.CPP $version into $prefix (a few minutes, once)" >&2
        tar xzf "$tarball" -C "$work"
        cmake -S "$work/BehaviorTree.CPP-$version" -B "$work/build" -DCMAKE_BUILD_TYPE=Release \
            -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_INSTALL_LIBDIR=lib \
            -DBTCPP_GROOT_INTERFACE=OFF -DBTCPP_SQLITE_LOGGING=OFF -DBTCPP_BUILD_TOOLS=OFF \
            -DBTCPP_EXAMPLES=OFF -DBUILD_TESTING=OFF >&2
        cmake --build "$work/build" -j "$(nproc)" >&2
        rm -rf "$prefix"
        cmake --install "$work/build" >&2
        echo "$sum" > "$stamp"  # written last: a half-done install never looks built
    fi
fi
echo "$prefix"
