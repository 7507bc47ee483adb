#!/usr/bin/env bash
# Builds the .deb (scripts/package.sh), unpacks it into a scratch directory
# with `dpkg -x` and uses it from there: a find_package() consumer built
# against it, `eadreg register` on two scans simulated by its `eadreg-sim`
# (model from EADREG_MODEL, as an unpacked package needs), and its Python
# module. Usage: bash scripts/test-package.sh [BUILD_DIR]   (default build/pkg)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(realpath -m "${1:-$root/build/pkg}")"
deb="$(bash "$root/scripts/package.sh" "$build" | tail -n 1)"
unpacked="$build/unpacked"
work="$build/check"
rm -rf "$unpacked" "$work"
mkdir -p "$work"
dpkg -x "$deb" "$unpacked"
usr="$unpacked/usr"
for f in include/eadreg/eadreg.hpp share/eadreg/cmake/eadregConfig.cmake bin/eadreg bin/eadreg-sim \
         share/eadreg/eadreg.eadw share/eadreg/eadreg-fpfh.eadw; do
  [ -e "$usr/$f" ] || { echo "test-package: $deb lacks /usr/$f"; exit 1; }
done
module="$(find "$usr/lib" -name 'eadreg*.so' | head -n 1)"
[ -n "$module" ] || { echo "test-package: $deb lacks the Python module"; exit 1; }

cmake -S "$root/tests/consumers/find_package" -B "$work/find_package" -DCMAKE_PREFIX_PATH="$usr" > "$work/fp.log"
cmake --build "$work/find_package" > "$work/fp-build.log" || { cat "$work/fp-build.log"; exit 1; }
"$work/find_package/consumer"

"$usr/bin/eadreg-sim" --seed 5 --style suburban --sensor hdl64e --frames 11 --out "$work/sim" --quiet
scans="$work/sim/sequences/00/velodyne"
export EADREG_MODEL="$usr/share/eadreg/eadreg.eadw"
"$usr/bin/eadreg" register "$scans/000000.bin" "$scans/000010.bin" --json > "$work/register.json"
grep -q '"status": *"ok"' "$work/register.json" || { cat "$work/register.json"; exit 1; }
echo "test-package: eadreg register: ok"

PYTHONPATH="$(dirname "$module")" /usr/bin/python3 -c "
import eadreg, sys
d = sys.argv[1] + '/'
r = eadreg.align(eadreg.read_points(d + '000000.bin'), eadreg.read_points(d + '000010.bin'),
                 model=eadreg.Model.load(sys.argv[2]))
assert eadreg.__file__.startswith(sys.argv[3]), eadreg.__file__
assert r.status.name == 'ok', r.message
print('test-package: python module', eadreg.__version__, 'from the package: ok')" "$scans" "$EADREG_MODEL" "$unpacked"
echo "test-package: $(basename "$deb"): ok"
