#!/usr/bin/env bash
# Builds the release library, compiles the Unity package's C# (plain runtime,
# the MonoBehaviour/Editor code against the UnityEngine/UnityEditor shim in
# tests/csharp/shim, and the NUnit tests) with mcs and runs the tests with
# nunit-console under mono, against the freshly built native library; also
# makes the installable tarball (scripts/package-unity.sh) that
# PackageTarballTests unpacks and checks.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
scripts/setup.sh
out="$root/target/csharp"
rm -rf "$out"
mkdir -p "$out"

NUNIT_DIR=${NUNIT_DIR:-$(dirname "$(find /usr/lib/cli /usr/lib/mono -name nunit.framework.dll 2>/dev/null | head -n1)")}
[ -f "$NUNIT_DIR/nunit.framework.dll" ] || { echo "test-csharp: nunit.framework.dll not found (scripts/setup.sh installs it)" >&2; exit 1; }

echo "== cargo build --release (library and CLI)"
cargo build --release --lib --bin vrparity

MCS="mcs -langversion:7 -unsafe -warnaserror+ -nowarn:1591"
src() { find "$@" -name '*.cs' | sort; }

echo "== mcs: VrParity.dll (plain C#, no UnityEngine)"
# shellcheck disable=SC2046
$MCS -target:library -out:"$out/VrParity.dll" $(src unity/Runtime/Interop unity/Runtime/Api)

echo "== mcs: UnityEngine/UnityEditor shim, components and editor (compile check only)"
compile_if_present() { # dir, then the mcs arguments
  local dir=$1; shift
  if [ -n "$(src "$dir" 2>/dev/null)" ]; then $MCS "$@" $(src "$dir"); else echo "test-csharp: $dir has no C# yet" >&2; fi
}
compile_if_present tests/csharp/shim/UnityEngine -target:library -nowarn:0067,0649 -out:"$out/UnityEngine.dll"
compile_if_present tests/csharp/shim/UnityEditor -target:library -nowarn:0067,0649 -out:"$out/UnityEditor.dll" -r:"$out/UnityEngine.dll"
# UNITY_EDITOR: the editor-only branches of the components are checked too.
unity_refs=(-r:"$out/VrParity.dll" -r:"$out/UnityEngine.dll" -r:"$out/UnityEditor.dll")
compile_if_present unity/Runtime/Components -target:library -define:UNITY_EDITOR -out:"$out/VrParity.Components.dll" "${unity_refs[@]}"
compile_if_present unity/Editor -target:library -define:UNITY_EDITOR -out:"$out/VrParity.Editor.dll" "${unity_refs[@]}" -r:"$out/VrParity.Components.dll"
# The sample: its runtime panel (with the Input System branch) and its editor scripts.
compile_if_present "unity/Samples~" -target:library -define:UNITY_EDITOR -define:VRPARITY_INPUT_SYSTEM -out:"$out/VrParity.Samples.dll" "${unity_refs[@]}" -r:"$out/VrParity.Components.dll"

echo "== mcs: VrParity.Tests.dll"
$MCS -target:library -out:"$out/VrParity.Tests.dll" -r:"$out/VrParity.dll" -r:"$NUNIT_DIR/nunit.framework.dll" \
  -r:System.Core.dll $(src unity/Tests)

echo "== fixtures: synthetic session and its Rust replay"
session="$out/session-still"
target/release/vrparity synth --scenario still --out "$session" --frames 30 >/dev/null
target/release/vrparity replay "$session" --samples 20 --json >"$out/replay-still.json"
target/release/vrparity synth --scenario head-offset --latency-ms 45 --out "$out/session-head-offset" >/dev/null
target/release/vrparity head-offset "$out/session-head-offset" --json >"$out/head-offset.json"
# The drift watch's session: a VR recenter of 3.6 cm / 2° at frame 75 of 150.
target/release/vrparity synth --scenario recenter --at 75 --out "$out/session-recenter" --frames 150 >/dev/null

echo "== the installable package (scripts/package-unity.sh)"
# The same release library, stripped and checked, then packaged.
scripts/build-unity-plugin.sh >/dev/null
tarball=$(scripts/package-unity.sh --skip-build --out "$out/unity-package" | tail -n1 | cut -d' ' -f1)
[ -f "$tarball" ] || { echo "test-csharp: scripts/package-unity.sh wrote no tarball" >&2; exit 1; }

echo "== nunit-console (mono)"
cp "$NUNIT_DIR/nunit.framework.dll" "$out/"
export LD_LIBRARY_PATH="$root/target/release${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export VRPARITY_REQUIRE_FIXTURES=1
export VRPARITY_HEADER="$root/include/vrparity.h"
export VRPARITY_TEST_SESSION="$session"
export VRPARITY_REPLAY_JSON="$out/replay-still.json"
export VRPARITY_HEAD_OFFSET_SESSION="$out/session-head-offset"
export VRPARITY_HEAD_OFFSET_JSON="$out/head-offset.json"
export VRPARITY_UNITY_PACKAGE="$root/unity"
export VRPARITY_UNITY_TARBALL="$tarball"
export VRPARITY_CLI="$root/target/release/vrparity"
set +e
nunit-console -nologo -labels -xml="$out/TestResult.xml" "$out/VrParity.Tests.dll" >"$out/nunit.log" 2>&1
rc=$?
set -e
grep -v '^\*\*\*\*\*' "$out/nunit.log" | sed -n '/^Tests run:/,$p'
# One closing line in the plain "N passed, N failed" form (inconclusive counts as failed).
summary=$(grep -m1 '^Tests run:' "$out/nunit.log" || true)
notrun=$(grep -m1 '^  Not run:' "$out/nunit.log" || true)
num() { echo "$1" | sed -n "s/.*$2: \([0-9]*\).*/\1/p"; }
run=$(num "$summary" "Tests run"); errors=$(num "$summary" "Errors"); failures=$(num "$summary" "Failures")
inconclusive=$(num "$summary" "Inconclusive"); ignored=$(num "$notrun" "Ignored"); notrun_n=$(num "$notrun" "Not run")
if [ -z "$run" ]; then echo "test-csharp: nunit-console printed no summary" >&2; cat "$out/nunit.log" >&2; exit 1; fi
bad=$((errors + failures + inconclusive))
echo "csharp: $((run - bad)) passed, $bad failed, $notrun_n skipped"
[ "$bad" -eq 0 ] && [ "$notrun_n" -eq 0 ] || rc=1
exit $rc
