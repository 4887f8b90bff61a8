#!/usr/bin/env bash
# Create or update millsim's Python environment (the venv the embedded interpreter runs as).
#
#   python/setup.sh            runtime packages (python/requirements.txt): what the millsim
#                              binary needs (the main command does not wait for the package)
#   python/setup.sh --package  also maturin and the Python package millsim built from
#                              python/millsim_py (rebuilt only when its sources changed)
#   python/setup.sh --ray      also Ray (python/requirements-ray.txt) and the package
#   python/setup.sh --test     also Ray, the package and the test-only packages
#                              (python/requirements-test.txt), Debian's chromium and
#                              chromium-driver (as root) and the Foxglove Studio web app
#                              (npm ci from python/viewer/package-lock.json into .viewer/)
#
# The venv is <repo>/.venv, or $MILLSIM_VENV when set (the Rust side reads the same variable).
# It is built from Debian's /usr/bin/python3.11, the interpreter pyo3 links (see
# .cargo/config.toml), so the libpython loaded at run time and the venv's packages match.
# A venv built from any other interpreter is rebuilt. Packages are installed again only when
# a requirements file changed: a stamp holding the hash of the requirements (and of the
# interpreter) is kept inside the venv. Safe to run any number of times, from any directory.
# While pip installs, the crate compiles in the background (what the next command needs:
# `cargo build --release`, or the test build with --test; log in target/setup-build.log).
set -euo pipefail

readonly BASE_PYTHON=/usr/bin/python3.11

die() {
    printf 'python/setup.sh: error: %s\n' "$*" >&2
    exit 1
}
note() {
    printf 'python/setup.sh: %s\n' "$*" >&2
}

with_test=0
with_ray=0
with_package=0
for arg in "$@"; do
    case "$arg" in
        --test) with_test=1 with_ray=1 with_package=1 ;;
        --ray) with_ray=1 with_package=1 ;;
        --package) with_package=1 ;;
        -h | --help)
            sed -n '2,21p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
            exit 0
            ;;
        *) die "unknown argument '$arg' (usage: python/setup.sh [--package] [--ray] [--test])" ;;
    esac
done

python_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_dir="$(cd "$python_dir/.." && pwd)"
venv="${MILLSIM_VENV:-$repo_dir/.venv}"
case "$venv" in
    /*) ;;
    *) venv="$PWD/$venv" ;;
esac
runtime_req="$python_dir/requirements.txt"
test_req="$python_dir/requirements-test.txt"
build_req="$python_dir/requirements-build.txt"
ray_req="$python_dir/requirements-ray.txt"

[ -f "$runtime_req" ] || die "missing $runtime_req"
[ -f "$test_req" ] || die "missing $test_req"
[ -x "$BASE_PYTHON" ] ||
    die "$BASE_PYTHON not found: millsim embeds Debian's CPython 3.11; install it with 'apt-get install python3.11 python3.11-venv'"
"$BASE_PYTHON" -c 'import venv, ensurepip' 2>/dev/null ||
    die "$BASE_PYTHON cannot create venvs (no ensurepip); install it with 'apt-get install python3.11-venv'"
command -v sha256sum >/dev/null || die "sha256sum not found (coreutils)"

# One setup at a time per venv (two test runs may call this concurrently).
if command -v flock >/dev/null; then
    lock="/tmp/millsim-setup-$(printf '%s' "$venv" | sha256sum | cut -c1-16).lock"
    exec 9>"$lock"
    flock 9
fi

base_home="$(dirname "$BASE_PYTHON")"
base_version="$("$BASE_PYTHON" -c 'import sys; print("%d.%d.%d" % sys.version_info[:3])')"

# The venv's pyvenv.cfg names the interpreter it was built from (`home`, `version`).
cfg_value() {
    sed -n "s/^[[:space:]]*$1[[:space:]]*=[[:space:]]*//p" "$venv/pyvenv.cfg" | head -n 1
}

if [ -d "$venv" ] && [ -z "$(ls -A "$venv")" ]; then
    rmdir -- "$venv" # an empty directory: make the venv there
fi
if [ -e "$venv" ]; then
    if [ -f "$venv/pyvenv.cfg" ]; then
        home="$(cfg_value home)"
        version="$(cfg_value version)"
        [ -n "$version" ] || version="$(cfg_value version_info)"
        if [ "$home" != "$base_home" ] || [ "${version%%[!0-9.]*}" != "$base_version" ] ||
            [ ! -x "$venv/bin/python" ]; then
            note "$venv was built from '$home' (Python ${version:-?}), not $BASE_PYTHON ($base_version): rebuilding it"
            rm -rf -- "$venv"
        fi
    else
        die "$venv exists but is not a venv (no pyvenv.cfg); remove it or point MILLSIM_VENV elsewhere"
    fi
fi

if [ ! -e "$venv" ]; then
    note "creating $venv from $BASE_PYTHON ($base_version)"
    "$BASE_PYTHON" -m venv "$venv" || die "'$BASE_PYTHON -m venv $venv' failed"
fi

venv_python="$venv/bin/python"
interp_id="$base_home $base_version"

stamp_of() {
    (printf '%s\n' "$interp_id"; cat "$@") | sha256sum | cut -d' ' -f1
}
# stamp_current NAME HASHED_FILES...: whether the packages of NAME are installed from these.
stamp_current() {
    local stamp="$venv/.millsim-$1.stamp"
    shift
    [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$(stamp_of "$@")" ]
}

# While pip downloads (network-bound, 1-2 min on a fresh venv), the crate compiles in the
# background (CPU-bound): what the next command needs, `cargo build --release` for the main
# command and the package, the test build for --test. Only when pip has something to do and
# cargo is there; the next cargo command finds it built (the package's maturin build reuses
# it: docs/python.md). Its output goes to a log, shown if it fails.
target_dir="${CARGO_TARGET_DIR:-$repo_dir/target}"
case "$target_dir" in
    /*) ;;
    *) target_dir="$repo_dir/$target_dir" ;;
esac
build_log="$target_dir/setup-build.log"
build_pid=""
start_background_build() {
    command -v cargo >/dev/null || return 0
    local args=(build --release)
    [ "$with_test" = 1 ] && args=(test --release --no-run)
    mkdir -p "$target_dir"
    note "compiling the crate while pip installs: cargo ${args[*]} (log: $build_log)"
    (cd "$repo_dir" && exec cargo "${args[@]}" >"$build_log" 2>&1) &
    build_pid=$!
}
wait_background_build() {
    [ -n "$build_pid" ] || return 0
    local pid="$build_pid"
    build_pid=""
    if ! wait "$pid"; then
        cat "$build_log" >&2
        die "the background cargo build failed (its output above, also in $build_log)"
    fi
}
pip_pending=0
stamp_current runtime "$runtime_req" || pip_pending=1
[ "$with_ray" = 1 ] && ! stamp_current ray "$runtime_req" "$ray_req" && pip_pending=1
[ "$with_test" = 1 ] && ! stamp_current test "$runtime_req" "$test_req" && pip_pending=1
[ "$pip_pending" = 1 ] && start_background_build
# A failed pip (die) must not leave the build running unseen.
trap '[ -n "$build_pid" ] && kill "$build_pid" 2>/dev/null' EXIT

# install NAME REQUIREMENTS_FILE HASHED_FILES...: pip-install unless the stamp matches.
install() {
    local name="$1" req="$2"
    shift 2
    local stamp="$venv/.millsim-$name.stamp"
    if stamp_current "$name" "$@"; then
        return 0
    fi
    local want
    want="$(stamp_of "$@")"
    note "installing $name packages from ${req#"$repo_dir"/}"
    rm -f "$stamp"
    "$venv_python" -m pip install --disable-pip-version-check --quiet -r "$req" ||
        die "pip could not install ${req#"$repo_dir"/} into $venv (PyPI unreachable, or a pin has no wheel for this machine?); fix it and run python/setup.sh again"
    "$venv_python" -m pip check --disable-pip-version-check >/dev/null ||
        die "'$venv_python -m pip check' reports broken requirements after installing ${req#"$repo_dir"/}"
    printf '%s\n' "$want" >"$stamp"
}

# Whether this shell may install Debian packages.
can_apt() {
    [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null
}
# apt_install [OPTIONS] PACKAGES...: quietly, refreshing the package lists once if that fails.
apt_install() {
    { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null 2>&1 ||
        { apt-get update -qq >/dev/null 2>&1 &&
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null 2>&1; }; }
}

# The Foxglove Studio web app for the browser test: @foxglove/studio-base (its prebuilt bundle,
# MPL-2.0) and React 17, exactly as python/viewer/package-lock.json pins them, installed with
# `npm ci` into <repo>/.viewer (git ignores it; python/viewer/serve.py serves it from there).
# --ignore-scripts: the bundle is prebuilt, nothing of it is to run at install time. Redone
# only when package.json or the lock changed (a stamp of their hash) or the bundle is gone.
# About 10 s and 182 MB. Without npm the browser test is skipped and says why.
install_viewer() {
    local viewer="$repo_dir/.viewer" pins=("$python_dir/viewer/package.json" "$python_dir/viewer/package-lock.json")
    local stamp="$viewer/.millsim-npm.stamp" want
    want="$(cat "${pins[@]}" | sha256sum | cut -d' ' -f1)"
    if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] &&
        [ -f "$viewer/node_modules/@foxglove/studio-base/assets/index.js" ]; then
        return 0
    fi
    if ! command -v npm >/dev/null; then
        note "npm not found (Debian: apt-get install npm): the browser test will be skipped"
        return 0
    fi
    note "installing the Foxglove Studio web app into .viewer/ (npm ci from python/viewer/package-lock.json)"
    mkdir -p "$viewer"
    rm -f "$stamp"
    cp "${pins[@]}" "$viewer/"
    (cd "$viewer" && exec npm ci --ignore-scripts --no-audit --no-fund --loglevel=error) >&2 ||
        die "npm ci could not install python/viewer/package-lock.json into $viewer (npm registry unreachable?); fix it and run python/setup.sh again"
    printf '%s\n' "$want" >"$stamp"
}

install runtime "$runtime_req" "$runtime_req"
"$venv_python" -c 'import mujoco, numpy' ||
    die "'import mujoco, numpy' fails in $venv; remove $venv and run python/setup.sh again"
if [ "$with_ray" = 1 ]; then
    install ray "$ray_req" "$runtime_req" "$ray_req"
fi
if [ "$with_test" = 1 ]; then
    install test "$test_req" "$runtime_req" "$test_req"
    # urdfdom's check_urdf (Debian liburdfdom-tools) validates the emitted URDF in the tests:
    # installed from Debian when missing and this shell may (root, apt-get present); otherwise
    # that one test is skipped and says why.
    if ! command -v check_urdf >/dev/null; then
        if can_apt; then
            note "installing liburdfdom-tools (check_urdf) from Debian"
            apt_install liburdfdom-tools ||
                note "could not install liburdfdom-tools: the check_urdf test will be skipped"
        else
            note "check_urdf not found (Debian: apt-get install liburdfdom-tools): its test will be skipped"
        fi
    fi
    # The browser test (python/tests/test_viewer_browser.py) plays a log in the Foxglove Studio
    # web app in Debian's headless Chromium, driven through Debian's chromedriver (the pinned
    # selenium above needs no browser download of its own). The same rule as check_urdf: from
    # Debian when missing and possible, else that test is skipped and says why. Without the
    # recommended packages (desktop services, printing, sound: none of them used headless).
    if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
        if can_apt; then
            note "installing chromium and chromium-driver from Debian (about 30 s, 430 MB)"
            apt_install --no-install-recommends chromium chromium-driver ||
                note "could not install chromium and chromium-driver: the browser test will be skipped"
        else
            note "chromium or chromedriver not found (Debian: apt-get install chromium chromium-driver): the browser test will be skipped"
        fi
    fi
    install_viewer
fi

wait_background_build
[ "$with_package" = 1 ] || exit 0

# The Python package: the extension module built by maturin from python/millsim_py (cargo
# rebuilds only what changed) and installed over the previous build. PYO3_PYTHON is the
# interpreter the binary's build uses too (.cargo/config.toml), so that the two builds share
# pyo3's build configuration instead of rebuilding each other's. Skipped when the installed
# package was built from these very sources (a stamp of their hash, kept in the venv; `find
# -L` follows the links of the package's data folder into models/, python/, include/ and
# examples/, which the wheel carries).
install build "$build_req" "$build_req"
package_stamp="$venv/.millsim-package.stamp"
package_sources="$(cd "$repo_dir" && find -L Cargo.toml Cargo.lock build.rs src proto python/millsim_py \
    -type f ! -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ -f "$package_stamp" ] && [ "$(cat "$package_stamp")" = "$package_sources" ] &&
    "$venv_python" -c 'import millsim' 2>/dev/null; then
    exit 0
fi
rm -f "$package_stamp"
command -v cargo >/dev/null || die "cargo not found: the Python package millsim is built from the Rust crate (install Rust)"
wheels="$repo_dir/target/wheels"
rm -f "$wheels"/millsim-*.whl
# From the repository, so that cargo reads .cargo/config.toml (found from the current
# directory, not from --manifest-path): its pyo3 settings are what lets this build reuse the
# crate `cargo build --release` compiled, and keep libpython out of the module.
(cd "$repo_dir" && PYO3_PYTHON="$BASE_PYTHON" exec "$venv/bin/maturin" build --release --quiet \
    --manifest-path "$python_dir/millsim_py/Cargo.toml" --interpreter "$BASE_PYTHON" \
    --out "$wheels") >&2 ||
    die "maturin could not build python/millsim_py (see the cargo output above)"
wheel="$(ls "$wheels"/millsim-*.whl 2>/dev/null | head -n 1)"
[ -n "$wheel" ] || die "maturin wrote no wheel into $wheels"
"$venv_python" -m pip install --disable-pip-version-check --quiet --no-deps --force-reinstall "$wheel" ||
    die "pip could not install $wheel into $venv"
"$venv_python" -c 'import millsim' || die "'import millsim' fails in $venv after installing $wheel"
printf '%s\n' "$package_sources" >"$package_stamp"
