#!/usr/bin/env bash
# Tests of the eadreg command-line tool: exit codes and messages for bad
# command lines (2) and bad or missing files (1), the eval --json schema
# (docs/eval-json.md), register --json, the PNG/SVG of `view`, odometry over a
# missing frame, and output files replaced only when complete.
#
# usage: test_cli.sh EADREG WRITE_FIXTURE_MODEL PYTHON [EADREG_SIM]
# Scans come from eadreg-sim when given, else from a small Python scene.
set -u
eadreg=$1
write_fixture_model=$2
python=$3
sim=${4:-}

work=$(mktemp -d "${TMPDIR:-/tmp}/eadreg_cli_test.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
checks=0

fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}

# expect CODE NEEDLE ARGS...: runs eadreg ARGS, requires exit code CODE and
# NEEDLE (a fixed string) in stderr.
expect() {
  local code=$1 needle=$2
  shift 2
  checks=$((checks + 1))
  # The time limit turns a hang (a FIFO read, say) into a failure.
  timeout 300 "$eadreg" "$@" >"$work/out.txt" 2>"$work/err.txt"
  local rc=$?
  if [ "$rc" -ne "$code" ]; then
    fail "eadreg $* : exit code $rc, expected $code; stderr: $(head -c 400 "$work/err.txt")"
  elif ! grep -qF -- "$needle" "$work/err.txt"; then
    fail "eadreg $* : stderr lacks '$needle'; stderr: $(head -c 400 "$work/err.txt")"
  fi
}

# --- data -------------------------------------------------------------------
"$write_fixture_model" "$work/model.eadw" || { echo "FAIL: write_fixture_model" >&2; exit 1; }
export EADREG_MODEL="$work/model.eadw"  # tests that omit --weights still find a model

root=$work/data
if [ -n "$sim" ]; then
  "$sim" --seed 5 --style suburban --sensor hdl64e --frames 12 --out "$root" --quiet ||
    { echo "FAIL: eadreg-sim" >&2; exit 1; }
else
  # A street of walls and poles over a ground plane, seen from two poses 8 m
  # apart; the pair list holds T_target_source.
  "$python" - "$root" <<'EOF' || { echo "FAIL: python scene" >&2; exit 1; }
import math, os, sys
import numpy as np
root = sys.argv[1]
rng = np.random.default_rng(5)
parts = [np.c_[rng.uniform(-40, 60, 30000), rng.uniform(-25, 25, 30000), np.full(30000, -1.7)]]
for y in (-10.0, 10.0):
    n = 15000
    parts.append(np.c_[rng.uniform(-40, 60, n), np.full(n, y), rng.uniform(-1.7, 4, n)])
for x in range(-35, 60, 9):
    n = 600
    a = rng.uniform(0, 2 * math.pi, n)
    parts.append(np.c_[x + 0.2 * np.cos(a), 6 + 0.2 * np.sin(a), rng.uniform(-1.7, 3, n)])
world = np.vstack(parts)
world += rng.normal(0, 0.02, world.shape)
def pose(x, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4); T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]; T[0, 3] = x
    return T
world_source, world_target = pose(0, 0), pose(8, 0.03)
os.makedirs(f"{root}/sequences/00/velodyne"); os.makedirs(f"{root}/pairs")
for frame, T in ((0, world_source), (10, world_target)):
    local = (np.linalg.inv(T) @ np.c_[world, np.ones(len(world))].T).T[:, :3]
    local = local[np.linalg.norm(local[:, :2], axis=1) < 50]
    np.c_[local, np.zeros(len(local))].astype("<f4").tofile(f"{root}/sequences/00/velodyne/{frame:06d}.bin")
T_target_source = np.linalg.inv(world_target) @ world_source
with open(f"{root}/pairs/00.txt", "w") as f:
    f.write("0 10 " + " ".join(f"{v:.17g}" for v in T_target_source[:3].ravel()) + "\n")
EOF
fi
scans=$root/sequences/00/velodyne
src=$scans/000000.bin
tgt=$scans/000010.bin
pairs=$root/pairs/00.txt
head -n 1 "$pairs" | cut -d' ' -f3- >"$work/gt.txt"  # T_target_source of pair (0, 10), 12 numbers

# --- bad command lines: exit 2 ----------------------------------------------
expect 2 "no command given"
expect 2 "unknown command 'frobnicate'" frobnicate
expect 2 "unknown option --bogus" register "$src" "$tgt" --bogus
expect 2 "option --threads needs a value" register "$src" "$tgt" --threads
expect 2 "--threads: expected an integer, found 'two'" register "$src" "$tgt" --threads two
expect 2 "--threads: expected a value in [1, 256], found 0" register "$src" "$tgt" --threads 0
expect 2 "--K: expected an integer, found '8x'" register "$src" "$tgt" --K 8x
expect 2 "register needs exactly two scans" register "$src"
expect 2 "--levels: expected an integer, found 'lots'" register "$src" "$tgt" --levels lots
expect 2 "--levels: expected 2 or more integers in [1, 1000000] separated by commas, found '256,,1024' (an empty item)" eval --pairs "$pairs" --scans "$scans" --levels 256,,1024
expect 2 "--levels: expected at least 2 values, found '256'" eval --pairs "$pairs" --scans "$scans" --levels 256
expect 2 "--preset: expected 'kitti' (default), 'paper' or 'odometry', found 'fast'" register "$src" "$tgt" --preset fast
expect 2 "give the pairs with --kitti ROOT" eval
expect 2 "use either --kitti/--seq or --pairs/--scans, not both" eval --kitti "$root" --pairs "$pairs"
expect 2 "missing required option --scans" eval --pairs "$pairs"
expect 2 "--limit: expected a value in [0, 1073741824], found -1" eval --pairs "$pairs" --scans "$scans" --limit -1
expect 2 "eval takes no positional argument" eval stray --pairs "$pairs" --scans "$scans"
expect 2 "--vertical-angle-correction: expected a number in" eval --pairs "$pairs" --scans "$scans" --vertical-angle-correction 45
expect 2 "--icp-target-points: expected an integer" register "$src" "$tgt" --icp-target-points many
expect 2 "missing required option --out" view "$src" "$tgt" --T "$work/gt.txt"
expect 2 "--out: expected a file name ending in .png or .svg" view "$src" "$tgt" --T "$work/gt.txt" --out "$work/v.jpg"
expect 2 "view needs exactly two scans" view "$src" --out "$work/v.png"
expect 2 "--correspondences: expected an integer" view "$src" "$tgt" --T "$work/gt.txt" --out "$work/v.png" --correspondences many
expect 2 "--correct-within: expected a number" view "$src" "$tgt" --T "$work/gt.txt" --out "$work/v.png" --correct-within -1

# --- missing and bad files: exit 1 ------------------------------------------
head -c 1000 "$src" >"$work/truncated.bin"
printf 'this is not a ply file\n' >"$work/garbage.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5\n' \
  >"$work/short.ply"
# One flipped byte in the tensor data near the end: only the checksum sees it.
"$python" -c 'import sys; b = bytearray(open(sys.argv[1], "rb").read()); b[-40] ^= 0xFF; open(sys.argv[2], "wb").write(b)' \
  "$work/model.eadw" "$work/corrupt.eadw"
head -c 100 "$work/model.eadw" >"$work/truncated.eadw"
printf '1 0 0 0\n0 1 0 0\n0 0 1\n' >"$work/eleven.txt"
printf '2 0 0 0 0 1 0 0 0 0 1 0\n' >"$work/not_rigid.txt"

expect 1 "missing.bin: cannot open" register "$work/missing.bin" "$tgt"
expect 1 "truncated.bin: size 1000 bytes is not a multiple of 16" register "$work/truncated.bin" "$tgt"
expect 1 "garbage.ply: line 1: expected the magic 'ply'" register "$src" "$work/garbage.ply"
expect 1 "short.ply" register "$work/short.ply" "$tgt"
expect 1 "corrupt.eadw: checksum" register "$src" "$tgt" --weights "$work/corrupt.eadw"
expect 1 "truncated.eadw" register "$src" "$tgt" --weights "$work/truncated.eadw"
expect 1 "nothere.eadw: cannot open" register "$src" "$tgt" --weights "$work/nothere.eadw"
expect 1 "missing_pairs.txt" eval --pairs "$work/missing_pairs.txt" --scans "$scans"
expect 1 "no scan for frame" eval --pairs "$pairs" --scans "$work"
expect 1 "missing.bin: cannot open" view "$work/missing.bin" "$tgt" --T "$work/gt.txt" --out "$work/v.png"
expect 1 "eleven.txt: expected 12 (3x4) or 16 (4x4) numbers" view "$src" "$tgt" --T "$work/eleven.txt" --out "$work/v.png"
expect 1 "garbage.ply: number 1: expected a finite number" view "$src" "$tgt" --T "$work/garbage.ply" --out "$work/v.png"
expect 1 "not_rigid.txt: the top-left 3x3 block is not a rotation" view "$src" "$tgt" --gt "$work/not_rigid.txt" --T "$work/gt.txt" --out "$work/v.png"
expect 1 "cannot open for writing" view "$src" "$tgt" --T "$work/gt.txt" --out "$work/no/such/dir/v.png"

# --- files, options and the CLI: rows 1-10 of docs/robustness.md -----------
# 2: levels checked before any work.
expect 2 "levels: level 1 (fine) has 16385 superpoints, more than the 16384 points" register "$src" "$tgt" --levels 1024,16385 --threads 2
expect 2 "levels: level 0 (coarse) has 2 superpoints, fewer than the 8 candidates (K)" register "$src" "$tgt" --levels 2,2
# 3: a short ASCII row is an error naming its line.
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5\n6 7 8\n9 10 11\n' \
  >"$work/shifted.ply"
expect 1 "shifted.ply: line 9: element 'vertex' row 1, property 'z'" register "$work/shifted.ply" "$tgt"
# 6, 7: only regular files are read; no std::ios_base::failure escapes.
ln -s /dev/zero "$work/zero.bin"
mkfifo "$work/fifo.pcd"
expect 1 "zero.bin: is a character device" register "$work/zero.bin" "$tgt"
expect 1 "fifo.pcd: is a FIFO (named pipe)" register "$src" "$work/fifo.pcd"
expect 1 "zero.bin: is a character device, expected a regular file" register "$src" "$tgt" --weights "$work/zero.bin"
expect 1 "$work: is a directory, expected a regular file" register "$src" "$tgt" --weights "$work"
# 9: clear messages; options checked before the scans and the model are read.
expect 1 "$work: is a directory, expected a point cloud file" register "$work" "$tgt"
: >"$work/noext"
expect 1 "noext: the file name has no extension" register "$work/noext" "$tgt"
EADREG_MODEL= expect 2 "EADREG_MODEL is set but empty" register "$src" "$tgt"
expect 2 "unknown option -K (options start with two dashes: --K)" register -K 8 "$src" "$tgt"
expect 2 "'$work/x.json' follows --json, which takes no value here" register "$src" "$tgt" --json "$work/x.json"
expect 2 "--K: expected a value in [0, 64], found 999" register "$work/missing.bin" "$work/missing2.bin" --K 999
# Every option is also --MEMBER.PATH (the option table); an alias and its name together are refused.
expect 2 "--coarse.k: expected a value in [0, 64], found 999" register "$work/missing.bin" "$work/missing2.bin" --coarse.k 999
expect 2 "--dense.enabled: expected true or false, found 'off'" register "$src" "$tgt" --dense.enabled off
expect 2 "set the same option (coarse.k)" register "$src" "$tgt" --K 8 --coarse.k 8
expect 2 "levels: level 0 (coarse) has 2 superpoints" register "$work/missing.bin" "$work/missing2.bin" --levels 2,2
expect 1 "warning: --radius 100 m: FPFH gathers every point within the radius" register "$work/missing.bin" "$tgt" --radius 100
for cmd in "" register eval dump view; do
  checks=$((checks + 1))
  # shellcheck disable=SC2086
  "$eadreg" $cmd --help >"$work/help.txt" 2>"$work/help.err"
  rc=$?
  if [ "$rc" -ne 0 ]; then
    fail "eadreg $cmd --help: exit code $rc, expected 0; stderr: $(head -c 300 "$work/help.err")"
  elif ! grep -qF "eadreg ${cmd:-register}" "$work/help.txt"; then
    fail "eadreg $cmd --help: no usage on stdout"
  fi
done
checks=$((checks + 1))
"$eadreg" eval --help | grep -qF -- "--limit N (0: all pairs)" || fail "eval --help does not document --limit 0"
checks=$((checks + 1))
"$eadreg" register --help | grep -qF -- "--fine.enabled (--only-coarse = false): the fine stage" ||
  fail "register --help does not list the options of the table"
# 5: write errors are reported with the OS's reason; outputs are opened first.
checks=$((checks + 1))
"$eadreg" register "$src" "$tgt" --only-coarse >/dev/full 2>"$work/full.err"
rc=$?
if [ "$rc" -ne 1 ] || ! grep -qF "cannot write to standard output: No space left on device" "$work/full.err"; then
  fail "register >/dev/full: exit $rc; stderr: $(head -c 300 "$work/full.err")"
fi
expect 1 "/dev/full: write failed: No space left on device" eval --pairs "$pairs" --scans "$scans" --limit 1 --only-coarse --json /dev/full
expect 1 "$work/no/dir/e.json: cannot open for writing: No such file or directory" eval --pairs "$work/missing_pairs.txt" --scans "$scans" --json "$work/no/dir/e.json"
checks=$((checks + 1))
# stderr goes through a pipe: the limit would stop a file just the same.
fsize_err=$( (ulimit -f 0; "$eadreg" eval --pairs "$pairs" --scans "$scans" --limit 1 --only-coarse --json "$work/big.json" 2>&1 >/dev/null; echo "exit $?") )
case $fsize_err in
  *"big.json: write failed: File too large"*"exit 1") ;;
  *) fail "eval --json under ulimit -f 0: $(echo "$fsize_err" | tail -c 300)" ;;
esac
# 8: an organized PCD padded with NaN (PCL's is_dense false) is usable; the drops are counted.
checks=$((checks + 1))
nan_points=$("$python" - "$src" "$work/organized.pcd" <<'EOF'
import sys
import numpy as np
xyz = np.fromfile(sys.argv[1], dtype="<f4").reshape(-1, 4)[:, :3]
rows = 2
cols = (len(xyz) + 201) // rows
grid = np.full((rows * cols, 3), np.nan, dtype="<f4")
grid[:len(xyz)] = xyz
grid = grid[np.random.default_rng(1).permutation(len(grid))]
header = (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {cols}\nHEIGHT {rows}\n"
          f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {rows * cols}\nDATA binary\n")
with open(sys.argv[2], "wb") as f:
    f.write(header.encode() + grid.tobytes())
print(rows * cols - len(xyz))
EOF
)
"$eadreg" register "$work/organized.pcd" "$tgt" --only-coarse --json >"$work/organized.json" 2>"$work/organized.err"
rc=$?
"$python" - "$work/organized.json" "$rc" "$nan_points" <<'EOF' || fail "register organized.pcd (above); stderr: $(head -c 300 "$work/organized.err")"
import json, sys
doc = json.load(open(sys.argv[1]))
rc, dropped = int(sys.argv[2]), int(sys.argv[3])
assert dropped > 200, dropped
assert doc["source_dropped_non_finite"] == dropped, (doc["source_dropped_non_finite"], dropped)
assert doc["target_dropped_non_finite"] == 0
assert (rc == 0) == (doc["status"] == "ok"), (rc, doc["status"])
EOF
grep -qF "points with NaN/Inf coordinates dropped" "$work/organized.err" || fail "register organized.pcd: no count on stderr"
# 10: an unreadable or missing scan is recorded for its pair, the other pairs
# are kept, and eval exits 1 at the end.
mkdir -p "$work/partial"
cp "$src" "$tgt" "$work/partial/"
head -c 1000 "$src" >"$work/partial/000005.bin"
{ echo "5 10 $(cat "$work/gt.txt")"; echo "77 10 $(cat "$work/gt.txt")"; head -n 1 "$pairs"; } >"$work/partial_pairs.txt"
checks=$((checks + 1))
"$eadreg" eval --pairs "$work/partial_pairs.txt" --scans "$work/partial" --only-coarse --json "$work/partial.json" \
  >"$work/partial.out" 2>"$work/partial.err"
rc=$?
[ "$rc" -eq 1 ] || fail "eval with unreadable scans: exit $rc, expected 1; stderr: $(tail -c 300 "$work/partial.err")"
grep -qF "errors: 2 of 3 pairs could not be registered" "$work/partial.out" || fail "eval: the table lacks the error count"
grep -qF "000005.bin: size 1000 bytes is not a multiple of 16" "$work/partial.out" || fail "eval: the table lacks the pair's error"
"$python" - "$work/partial.json" <<'EOF' || fail "eval --json with unreadable scans (above)"
import json, sys
doc = json.load(open(sys.argv[1]))
assert doc["pairs"] == 3 and doc["errors"] == 2, (doc["pairs"], doc["errors"])
p = doc["per_pair"]
assert [(e["src"], e["dst"]) for e in p] == [(5, 10), (77, 10), (0, 10)]
assert p[0]["status"] == "error" and "not a multiple of 16" in p[0]["error"] and p[0]["success"] is False
assert p[1]["status"] == "error" and "no scan for frame 77" in p[1]["error"]
assert p[2]["status"] != "error" and isinstance(p[2]["rte_m"], (int, float)) and "error" not in p[2]
assert abs(doc["recall"] - doc["succeeded"] / 3) < 1e-12
EOF

# --- odometry gaps, atomic outputs, standard output, messages: rows 13-17 ---
# 17: a file in the path of dump --out, the OS's reason for view --out, empty
# list items, and options given twice are clear errors.
: >"$work/plain_file"
expect 1 "$work/plain_file/d: cannot create the directory: $work/plain_file: is not a directory" \
  dump --pairs "$pairs" --scans "$scans" --out "$work/plain_file/d"
expect 1 "$work/missing_dir/x.png: cannot open for writing: No such file or directory" \
  view "$src" "$tgt" --T "$work/gt.txt" --out "$work/missing_dir/x.png"
expect 2 "--levels: expected 2 or more integers in [1, 1000000] separated by commas, found '1024,1024,' (an empty item)" register "$src" "$tgt" --levels 1024,1024,
expect 2 "--levels: expected counts like 256,512,1024, found ',1024,1024' (an empty item)" dump --pairs "$pairs" --scans "$scans" --out "$work/d" --levels ,1024,1024
expect 2 "option --K is given twice; give each option once" register "$src" "$tgt" --K 8 --K 9
expect 2 "option --only-coarse is given twice; give each option once" eval --pairs "$pairs" --scans "$scans" --only-coarse --only-coarse
# 14: outputs are written to a temporary file beside them and renamed when
# complete: a run that fails or is killed half-way leaves the previous file.
expect 1 "an output file name is empty" eval --pairs "$pairs" --scans "$scans" --json ""
echo '{"previous": true}' >"$work/kept.json"
chmod 640 "$work/kept.json"
expect 1 "missing_pairs.txt" eval --pairs "$work/missing_pairs.txt" --scans "$scans" --json "$work/kept.json"
checks=$((checks + 1))
[ "$(cat "$work/kept.json")" = '{"previous": true}' ] || fail "eval --json: a failed run changed the previous file"
# kill_after_progress OUTPUT ARGS...: starts eadreg ARGS, kills it (SIGKILL)
# after its first progress line, then requires OUTPUT unchanged.
kill_after_progress() {
  local output=$1 before
  shift
  before=$(cat "$output")
  checks=$((checks + 1))
  "$eadreg" "$@" >/dev/null 2>"$work/kill.err" &
  local pid=$! waited=0
  until grep -qF "pairs/s" "$work/kill.err" 2>/dev/null || [ "$waited" -ge 600 ]; do
    sleep 0.1
    waited=$((waited + 1))
  done
  kill -KILL "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  if [ "$waited" -ge 600 ]; then
    fail "eadreg $*: no progress line in 60 s: $(tail -c 300 "$work/kill.err")"
  elif [ "$(cat "$output")" != "$before" ]; then
    fail "eadreg $* killed after its first progress line: $output changed"
  fi
}
# Distinct pairs (a pair list holds each once), several seconds of work.
for s in 0 1 2 3 4 5 6 7 8 9 10 11; do
  for t in 0 10 11; do
    [ "$s" != "$t" ] && [ -f "$scans/$(printf %06d "$s").bin" ] && [ -f "$scans/$(printf %06d "$t").bin" ] &&
      echo "$s $t $(cat "$work/gt.txt")"
  done
done >"$work/many_pairs.txt"
echo '{"previous": true}' >"$work/kept.json"
kill_after_progress "$work/kept.json" eval --pairs "$work/many_pairs.txt" --scans "$scans" --json "$work/kept.json"
rm -f "$work"/.kept.json.*  # what SIGKILL leaves behind
"$eadreg" eval --pairs "$pairs" --scans "$scans" --limit 1 --only-coarse --json "$work/kept.json" >/dev/null 2>&1
checks=$((checks + 1))
"$python" -c 'import json, sys; assert json.load(open(sys.argv[1]))["pairs"] == 1' "$work/kept.json" ||
  fail "eval --json: the completed run did not replace the previous file"
[ "$(stat -c %a "$work/kept.json")" = 640 ] || fail "eval --json: the replaced file lost its mode 640"
if ls -A "$work" | grep -q '^\.'; then fail "temporary files left in $work: $(ls -A "$work" | grep '^\.')"; fi
if [ -n "$sim" ]; then
  "$sim" --seed 6 --style suburban --sensor vlp16 --frames 21 --out "$work/odo" --quiet || fail "eadreg-sim (odometry scans)"
  mkdir -p "$work/gap" "$work/odo_out"
  cp "$work/odo/sequences/00/velodyne/"*.bin "$work/gap/"
  rm "$work/gap/000010.bin"
  # 13: frames 0..20 with frame 10 missing: the range ends at the folder's last
  # scan, frame 10 is a 'nan' line (line k is frame k), the run goes on.
  checks=$((checks + 1))
  "$eadreg" odometry --scans "$work/gap" --out "$work/odo_out/poses.txt" --json "$work/odo_out/odometry.json" \
    >"$work/gap.out" 2>"$work/gap.err"
  rc=$?
  [ "$rc" -eq 0 ] || fail "odometry with frame 10 missing: exit $rc; stderr: $(tail -c 300 "$work/gap.err")"
  grep -qF "eadreg: frame 10: $work/gap/000010.{bin,ply,pcd}: no scan for frame 10; a gap ('nan' line)" "$work/gap.err" ||
    fail "odometry: no message on stderr for the missing frame 10"
  grep -qF "frames 0..20: 20 registered scans (prior constant-velocity), 0 failed, 1 missing" "$work/gap.out" ||
    fail "odometry: the summary does not count the missing frame: $(head -n 1 "$work/gap.out")"
  grep -qF "missing or unreadable scans (no pose, 'nan' in $work/odo_out/poses.txt): 10" "$work/gap.out" ||
    fail "odometry: the summary does not list frame 10 as missing"
  "$python" - "$work/odo_out/poses.txt" "$work/odo_out/odometry.json" <<'PY' || fail "odometry with frame 10 missing (above)"
import json, math, sys
lines = [l.split() for l in open(sys.argv[1])]
assert len(lines) == 21, f"{len(lines)} pose lines for frames 0..20"
assert all(len(l) == 12 for l in lines)
gaps = [k for k, l in enumerate(lines) if all(v == "nan" for v in l)]
assert gaps == [10], f"nan lines at {gaps}, expected line 10 (frame 10)"
assert all(math.isfinite(float(v)) for k, l in enumerate(lines) if k != 10 for v in l)
doc = json.load(open(sys.argv[2]))
assert (doc["first"], doc["last"], doc["processed"]) == (0, 20, 20), (doc["first"], doc["last"], doc["processed"])
assert doc["missing"] == 1 and doc["missing_frames"] == [10], (doc["missing"], doc["missing_frames"])
frames = doc["frames"]
assert frames[10]["status"] == "missing" and frames[10]["has_pose"] is False and "no scan for frame 10" in frames[10]["error"]
# After the gap: registered to the last frame with a pose, without a prior.
assert frames[11]["reference"] == 9 and frames[11]["guessed"] is False and frames[11]["path"] == "global", frames[11]
PY
  checks=$((checks + 1))
  [ "$(ls -A "$work/odo_out" | tr '\n' ' ')" = "odometry.json poses.txt " ] ||
    fail "odometry: temporary files left beside the outputs: $(ls -A "$work/odo_out")"
  # 3: an unreadable frame inside --last is a gap too; exit 0.
  head -c 1000 "$src" >"$work/gap/000010.bin"
  expect 0 "frame 10: $work/gap/000010.bin: size 1000 bytes is not a multiple of 16" \
    odometry --scans "$work/gap" --last 20 --out "$work/odo_out/poses.txt"
  checks=$((checks + 1))
  [ "$(grep -c nan "$work/odo_out/poses.txt")" -eq 1 ] || fail "odometry --last 20, frame 10 unreadable: not one nan line"
  # 14: odometry killed half-way leaves --out and --json as they were.
  echo "previous poses" >"$work/odo_out/poses.txt"
  kill_after_progress "$work/odo_out/poses.txt" odometry --scans "$work/odo/sequences/00/velodyne" --prior none \
    --out "$work/odo_out/poses.txt" --json "$work/odo_out/odometry.json"
  checks=$((checks + 1))
  "$python" -c 'import json, sys; assert json.load(open(sys.argv[1]))["missing_frames"] == [10]' "$work/odo_out/odometry.json" ||
    fail "odometry killed half-way: --json changed"
  # 15: standard output errors are reported as register and eval report them.
  checks=$((checks + 1))
  "$eadreg" odometry --scans "$work/gap" --last 3 --out "$work/odo_out/short.txt" >/dev/full 2>"$work/full.err"
  rc=$?
  if [ "$rc" -ne 1 ] || ! grep -qF "cannot write to standard output: No space left on device" "$work/full.err"; then
    fail "odometry >/dev/full: exit $rc; stderr: $(tail -c 300 "$work/full.err")"
  fi
  checks=$((checks + 1))
  "$eadreg" odometry --scans "$work/gap" --last 3 --out "$work/odo_out/short.txt" >&- 2>"$work/closed.err"
  rc=$?
  if [ "$rc" -ne 1 ] || ! grep -qF "cannot write to standard output: Bad file descriptor" "$work/closed.err"; then
    fail "odometry >&-: exit $rc; stderr: $(tail -c 300 "$work/closed.err")"
  fi
  # The summary must not land in an output file that took standard output's number.
  [ "$(awk 'NF == 12' "$work/odo_out/short.txt" | wc -l)" -eq 4 ] && [ "$(wc -l <"$work/odo_out/short.txt")" -eq 4 ] ||
    fail "odometry >&-: $work/odo_out/short.txt is not 4 pose lines: $(head -c 300 "$work/odo_out/short.txt")"
fi

# --- eval --json: the documented schema -------------------------------------
checks=$((checks + 1))
"$eadreg" eval --pairs "$pairs" --scans "$scans" --limit 1 --json "$work/eval.json" >"$work/eval.out" 2>"$work/eval.err"
rc=$?
if [ "$rc" -eq 0 ]; then
  "$python" - "$work/eval.json" <<'EOF' || fail "eval --json: schema check (above)"
import json, math, sys
with open(sys.argv[1]) as f:
    doc = json.load(f)
def need(ok, what):
    if not ok:
        sys.exit("eval --json: " + what)
number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
integer = lambda v: isinstance(v, int) and not isinstance(v, bool)
need(isinstance(doc, dict), "top level is not an object")
for key, check in [("pairs", integer), ("succeeded", integer), ("recall", number),
                   ("time_median_ms", number), ("time_mean_ms", number)]:
    need(key in doc, f"missing key {key}")
    need(check(doc[key]), f"{key} has the wrong type: {doc[key]!r}")
# Error statistics are over successful pairs: null exactly when none succeeded.
for key in ("rte_mean_m", "rte_std_m", "rre_mean_deg", "rre_std_deg"):
    need(key in doc, f"missing key {key}")
    if doc["succeeded"] == 0:
        need(doc[key] is None, f"{key} must be null when no pair succeeded, found {doc[key]!r}")
    else:
        need(number(doc[key]) and doc[key] >= 0, f"{key} must be a number >= 0, found {doc[key]!r}")
need(0 <= doc["recall"] <= 1 and 0 <= doc["succeeded"] <= doc["pairs"], "recall/succeeded out of range")
need(isinstance(doc.get("stage_median_ms"), dict) and doc["stage_median_ms"], "stage_median_ms is not a non-empty object")
need(all(number(v) and v >= 0 for v in doc["stage_median_ms"].values()), "stage_median_ms values must be numbers >= 0")
need(isinstance(doc.get("per_pair"), list), "per_pair is not an array")
pairs = doc["per_pair"]
need(doc["pairs"] == len(pairs) == 1, f"pairs = {doc['pairs']}, per_pair has {len(pairs)} entries, --limit 1 asked for 1")
for p in pairs:
    need(isinstance(p, dict), "per_pair entry is not an object")
    for key, check in [("src", integer), ("dst", integer), ("rte_m", number), ("rre_deg", number), ("ms", number),
                       ("status", lambda v: isinstance(v, str)), ("success", lambda v: isinstance(v, bool))]:
        need(key in p, f"per_pair entry lacks {key}")
        need(check(p[key]), f"per_pair {key} has the wrong type: {p[key]!r}")
    need(p["status"] in ("ok", "too_few_points", "degenerate", "low_confidence"), f"unknown status {p['status']}")
    need(p["rte_m"] >= 0 and p["rre_deg"] >= 0 and p["ms"] > 0, "per_pair errors/time out of range")
need((pairs[0]["src"], pairs[0]["dst"]) == (0, 10), f"first pair is {pairs[0]['src']}, {pairs[0]['dst']}, expected 0, 10")
# Summary and per-pair rows agree (success: RTE < 2 m and RRE < 5 deg).
good = [p for p in pairs if p["rte_m"] < 2 and p["rre_deg"] < 5]
need(all(p["success"] == (p in good) for p in pairs), "per_pair success disagrees with RTE < 2 m and RRE < 5 deg")
need(doc["succeeded"] == len(good), f"succeeded = {doc['succeeded']}, per_pair shows {len(good)}")
need(math.isclose(doc["recall"], len(good) / len(pairs)), "recall != succeeded / pairs")
if good:
    need(math.isclose(doc["rte_mean_m"], sum(p["rte_m"] for p in good) / len(good), rel_tol=1e-9), "rte_mean_m")
need(math.isclose(doc["time_median_ms"], pairs[0]["ms"], rel_tol=1e-9), "time_median_ms of one pair != its ms")
EOF
  grep -q "RTE (m)" "$work/eval.out" || fail "eval: no table header on stdout"
else
  fail "eval --json exited with $rc: $(tail -c 400 "$work/eval.err")"
fi
if [ -n "$sim" ]; then
  # The KITTI layout form: frames 0..11 at interval 10 give pairs (0,10), (1,11).
  checks=$((checks + 1))
  "$eadreg" eval --kitti "$root" --seq 00 --limit 2 --only-coarse --json "$work/eval2.json" >/dev/null 2>"$work/eval2.err"
  rc=$?
  if [ "$rc" -eq 0 ]; then
    "$python" -c 'import json,sys; d=json.load(open(sys.argv[1])); assert d["pairs"]==2 and [(p["src"],p["dst"]) for p in d["per_pair"]]==[(0,10),(1,11)], d' \
      "$work/eval2.json" || fail "eval --kitti: wrong pairs in JSON"
  else
    fail "eval --kitti exited with $rc: $(tail -c 400 "$work/eval2.err")"
  fi
fi

# --- register --json: one parseable object ----------------------------------
checks=$((checks + 1))
"$eadreg" register "$src" "$tgt" --json >"$work/register.json" 2>"$work/register.err"
rc=$?
"$python" - "$work/register.json" "$rc" <<'EOF' || fail "register --json (above); stderr: $(head -c 300 "$work/register.err")"
import json, sys
with open(sys.argv[1]) as f:
    doc = json.loads(f.read())
rc = int(sys.argv[2])
assert isinstance(doc, dict), "not an object"
for key in ("status", "message", "T_target_source", "coarse_confidence", "fine_confidence", "inlier_ratio", "total_ms", "stage_ms"):
    assert key in doc, f"missing {key}"
T = doc["T_target_source"]
assert isinstance(T, list) and len(T) == 16 and all(isinstance(v, (int, float)) for v in T), "T_target_source: 16 numbers"
assert T[12:] == [0, 0, 0, 1], f"bottom row {T[12:]}"
assert isinstance(doc["stage_ms"], dict) and doc["stage_ms"], "stage_ms"
# Exit code 0 exactly when the status is ok.
assert (rc == 0) == (doc["status"] == "ok") and rc in (0, 1), f"exit code {rc} with status {doc['status']}"
EOF

# --- threads: the CLI is built with OpenMP; any count gives one thread's answer
checks=$((checks + 1))
"$eadreg" register "$src" "$tgt" --json --threads 3 >"$work/register3.json" 2>"$work/register3.err"
"$python" - "$work/register.json" "$work/register3.json" <<'EOF' || fail "register --threads 3 differs from one thread (above)"
import json, sys
one, three = (json.load(open(path)) for path in sys.argv[1:3])
for doc in (one, three):
    doc.pop("total_ms"), doc.pop("stage_ms")
assert one == three, {k: (one[k], three.get(k)) for k in one if one[k] != three.get(k)}
EOF

# --- view: PNG and SVG ------------------------------------------------------
check_png() {
  "$python" - "$1" <<'EOF'
import struct, sys, zlib
data = open(sys.argv[1], "rb").read()
assert data[:8] == b"\x89PNG\r\n\x1a\n", "bad PNG signature"
pos, chunks = 8, []
while pos < len(data):
    length, kind = struct.unpack(">I4s", data[pos:pos + 8])
    body = data[pos + 8:pos + 8 + length]
    crc, = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
    assert zlib.crc32(kind + body) == crc, f"CRC of chunk {kind}"
    chunks.append((kind, body))
    pos += 12 + length
assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND", "IHDR first, IEND last"
width, height, depth, colour = struct.unpack(">IIBB", chunks[0][1][:10])
assert (width, height) == (1600, 880), f"size {width}x{height}"
assert (depth, colour) == (8, 2), "8-bit RGB"
pixels = zlib.decompress(b"".join(b for k, b in chunks if k == b"IDAT"))
assert len(pixels) == height * (1 + 3 * width), "IDAT holds one filtered row per line"
EOF
}
checks=$((checks + 1))
"$eadreg" view "$src" "$tgt" --T "$work/gt.txt" --gt "$work/gt.txt" --out "$work/view.png" >/dev/null 2>"$work/view.err"
rc=$?
if [ "$rc" -eq 0 ]; then
  check_png "$work/view.png" || fail "view: invalid PNG (above)"
else
  fail "view --T --gt PNG exited with $rc: $(tail -c 400 "$work/view.err")"
fi
checks=$((checks + 1))
# Without --T the pair is registered with the model ($EADREG_MODEL).
"$eadreg" view "$src" "$tgt" --out "$work/view.svg" >/dev/null 2>"$work/view_svg.err"
rc=$?
if [ "$rc" -eq 0 ]; then
  "$python" - "$work/view.svg" <<'EOF' || fail "view: invalid SVG (above)"
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
ns = "{http://www.w3.org/2000/svg}"
assert root.tag == ns + "svg", root.tag
assert (root.get("width"), root.get("height")) == ("1600", "880")
texts = " ".join(t.text or "" for t in root.iter(ns + "text"))
assert "registered: status" in texts, "title lacks the registration status"
assert "no --gt" in texts, "legend must say that correspondences are not coloured"
assert len(list(root.iter(ns + "path"))) >= 4, "expected dot paths for both clouds in both panels"
EOF
else
  fail "view SVG exited with $rc: $(tail -c 400 "$work/view_svg.err")"
fi

echo "cli tests: $checks checks, $failures failed"
[ "$failures" -eq 0 ]
